r"""Where a robot's controlled coordinates $w$ come from on hardware.

Eq. (5) needs $w$ (the snake's head pose) at every control cycle. A
[`PoseSource`][hybridkit.running.pose_sources.PoseSource] gives it from the measured
joint angles $\phi$, the mode in force and the time:

- [`OdometryPoseSource`][hybridkit.running.pose_sources.OdometryPoseSource] integrates
  eq. (2), $\tilde A \dot w = \tilde B \dot\phi$, over the measured joint increments
  (the default without an external pose; it drifts with wheel slip, as odometry does);
  [`odometry_increment`][hybridkit.running.pose_sources.odometry_increment] is that
  step, for any set of grounded rows (an emulated body uses it too);
- [`SimulatedPoseSource`][hybridkit.running.pose_sources.SimulatedPoseSource] reads a
  simulated body (tests, an emulator).

A robot package adds its own (an external tracker). Every source is read through
[`checked_pose`][hybridkit.running.pose_sources.checked_pose]: a non-finite pose, or one
older than ``max_age``, raises [`PoseError`][hybridkit.errors.PoseError], which stops
the robot.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hybridkit.errors import PoseError
from hybridkit.modes.space import Mode
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class PoseSample:
    """A pose and the time it was taken (on the caller's clock) [s].

    ``note`` says why no newer pose has come, if the source knows (a tracker that lost
    the body); [`checked_pose`][hybridkit.running.pose_sources.checked_pose] adds it to
    the message of a stale pose.
    """

    w: FloatArray
    time: float
    note: str = ""


class PoseSource(Protocol):
    """Gives $w$ at time ``t`` from the measured joints and the mode in force."""

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        """The latest pose (its ``time`` on the caller's clock)."""
        ...


def checked_pose(
    source: PoseSource,
    t: float,
    phi: FloatArray,
    mode: Mode,
    max_age: float,
    run_time: float | None = None,
) -> FloatArray:
    """``source.read(...)``'s pose, refused if not finite or older than ``max_age`` [s].

    ``t`` is on the source's clock (a robot's monotonic clock); ``run_time``, where
    given, is the same instant on the run's clock, which a refusal names instead.

    Raises:
        PoseError: naming the source, the value or the age.
    """
    sample = source.read(t, phi, mode)
    w = np.asarray(sample.w, dtype=float)
    name = type(source).__name__
    when = f"t = {t if run_time is None else run_time:.3f} s"
    if not np.all(np.isfinite(w)):
        raise PoseError(f"{name} gave a non-finite pose {w.tolist()} at {when}")
    age = t - sample.time
    if age > max_age:
        since = f"; since then: {sample.note}" if sample.note else ""
        raise PoseError(
            f"{name}'s pose is {age:.3f} s old at {when} (at most {max_age:.3f} s allowed){since}"
        )
    return w


def odometry_increment(
    model: CompiledModel,
    w: FloatArray,
    phi_before: FloatArray,
    phi_after: FloatArray,
    rows: Sequence[int],
) -> FloatArray:
    r"""$\Delta w$ from eq. (2), $\tilde A \Delta w = \tilde B \Delta\phi$, in ``rows``.

    Evaluated at the midpoint $(w, \phi + \Delta\phi / 2)$ (the pose changes with the
    joints), in the least-squares sense: exact when the joint motion satisfies the rows.
    ``rows`` need not form a mode (an emulated body's wheels down mid-lift).
    """
    step = phi_after - phi_before
    A, B = model.unchecked.matrices(np.concatenate([w, phi_before + step / 2]))
    selected = list(rows)
    increment: FloatArray = np.linalg.lstsq(A[selected], B[selected] @ step, rcond=None)[0]
    return increment


@dataclass
class OdometryPoseSource:
    r"""Dead reckoning:
    [`odometry_increment`][hybridkit.running.pose_sources.odometry_increment] in the
    rows of the mode in force.

    Args:
        model: The compiled kinematic model.
        w0: The pose at the first reading.
    """

    model: CompiledModel
    w0: FloatArray
    _w: FloatArray = field(init=False, repr=False)
    _phi: FloatArray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._w = np.array(self.w0, dtype=float)

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        """The pose after the joints moved to ``phi`` in ``mode``."""
        phi = np.asarray(phi, dtype=float)
        if self._phi is not None:
            self._w = self._w + odometry_increment(self.model, self._w, self._phi, phi, mode.rows)
        self._phi = phi
        return PoseSample(self._w.copy(), t)


@dataclass
class SimulatedPoseSource:
    """A pose read from a simulation: ``provider()`` returns ``(w, time)``."""

    provider: Callable[[], tuple[FloatArray, float]]

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        """``provider()``'s pose and stamp."""
        w, stamp = self.provider()
        return PoseSample(np.asarray(w, dtype=float), stamp)
