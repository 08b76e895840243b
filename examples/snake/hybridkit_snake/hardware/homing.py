"""Homing: drive the yaw joints to the scenario's initial shape before the run starts.

A robot lying straight (every servo at its centre) is singular in every mode of eq. (4):
all wheel axles are parallel. Started from there, the run stops at ``t = 0`` with no
feasible mode. [`home`][hybridkit_snake.hardware.homing.home] first refuses a shape the
joints cannot reach (beyond ``[hardware] yaw_limit``), naming the joint and the angle,
before any servo moves; then, torque on, it moves every yaw goal towards the shape at
most ``speed`` rad/s with the initial mode's wheels down (Table 1), reading the joints
each cycle. It returns once the goals have reached the shape and every joint is within
``tolerance`` of it (a run that starts while the joints still move towards their goals
starts from another shape than its scenario's), and fails if that takes more cycles
than the slowest joint needs at ``speed`` plus ``settle_s`` (counted in control
periods: the goals advance per cycle, so the allowance does too, and a loop whose
cycles run late homes later but is not failed for it).

[`SnakeServoActuators`][hybridkit_snake.hardware.actuators.SnakeServoActuators] homes in
its ``start``, so homing runs inside
[`hybridkit.run_realtime`][hybridkit.running.realtime.run_realtime]: a signal, a fault
or a joint that does not arrive ends it with torque off and the outputs written, like
any other ending.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hybridkit import FloatArray, Mode, positive_float
from hybridkit.errors import HardwareError
from hybridkit_snake.scenario import HardwareSection


@dataclass(frozen=True)
class HomingSettings:
    """How homing moves: ``speed`` [rad/s], ``tolerance`` [rad], ``settle_s`` [s]."""

    speed: float = 0.3
    tolerance: float = math.radians(0.5)
    settle_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("speed", "tolerance", "settle_s"):
            positive_float(name, getattr(self, name))


@dataclass(frozen=True)
class HomingReport:
    """How homing went: the time it took [s] and the largest joint error left [rad]."""

    duration_s: float
    largest_error: float
    cycles: int


def check_reachable(shape: FloatArray, hardware: HardwareSection) -> None:
    """Refuse a shape beyond the yaw limit, naming the joint and the angle."""
    for joint, angle in enumerate(shape, start=1):
        if not abs(angle) <= hardware.yaw_limit:
            raise HardwareError(
                f"homing: the start shape puts yaw joint {joint} (phi_{joint}) at "
                f"{math.degrees(angle):.1f} deg, beyond yaw_limit = "
                f"{math.degrees(hardware.yaw_limit):.1f} deg: it cannot be reached; "
                "no servo was moved"
            )


def home(
    read: Callable[[], FloatArray],
    command: Callable[[FloatArray, Mode, float], FloatArray],
    shape: FloatArray,
    mode: Mode,
    period: float,
    settings: HomingSettings,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> HomingReport:
    """Drive the yaw joints to ``shape`` through ``read`` and ``command`` (an
    [`Actuators`][hybridkit.running.realtime.Actuators]' methods, torque already on);
    see the module doc.

    The caller stops the robot if this raises (``run_realtime`` does, whatever ends it).

    Raises:
        HardwareError: for joints that did not arrive in time; or from the bus.
    """
    shape = np.asarray(shape, dtype=float)
    started = clock()
    phi = read()
    goals = phi.copy()
    allowed = float(np.max(np.abs(shape - phi))) / settings.speed + settings.settle_s
    allowed_cycles = math.ceil(allowed / period)
    cycles = 0
    arrived = bool(np.array_equal(goals, shape))
    while True:
        error = np.abs(shape - phi)
        if arrived and float(error.max()) <= settings.tolerance:
            return HomingReport(clock() - started, float(error.max()), cycles)
        if cycles >= allowed_cycles:
            worst = int(np.argmax(error))
            raise HardwareError(
                f"homing: yaw joint {worst + 1} (phi_{worst + 1}) is at "
                f"{math.degrees(phi[worst]):.1f} deg after {cycles} cycles "
                f"({allowed:.1f} s of {1e3 * period:g} ms periods allowed; "
                f"{clock() - started:.1f} s passed), "
                f"{math.degrees(error[worst]):.1f} deg from its start angle "
                f"{math.degrees(shape[worst]):.1f} deg (tolerance "
                f"{math.degrees(settings.tolerance):.1f} deg)"
            )
        step = settings.speed * period
        goals = goals + np.clip(shape - goals, -step, step)
        arrived = bool(np.array_equal(goals, shape))
        command(goals, mode, period)
        cycles += 1
        sleep(period)
        phi = read()
