"""Homing to the scenario's shape before a hardware run (on the emulated bus)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from emulated_servos import start_at_q0
from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.hardware import ServoBus, ServoBusEmulator
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.homing import HomingSettings, home
from hybridkit_snake.hardware.mx64 import MX64_PROTOCOL_1
from hybridkit_snake.hardware.run import run_hardware

from hybridkit import CompilationCache, SimulatedPoseSource
from hybridkit.errors import HardwareError

# the emulator is a thread of this process: what is under test is homing, not the bus's
# timing (a clean-clone CI run lost servo 1 after 30 attempts of 34 ms)
pytestmark = pytest.mark.usefixtures("patient_bus")


def experiment(joints=None):
    data = tomllib.loads(bundled_scenario("paper").read_text())
    data["simulation"]["strategy"] = "random"
    if joints is not None:
        data["initial"]["joints"] = joints
    return build_experiment(parse_scenario(data), CompilationCache(None))


def straight_robot(chosen):
    """The emulator with every servo at its centre: the snake lies straight."""
    hardware = chosen.scenario.hardware_or_default
    body = EmulatedBody(chosen.robot, hardware, chosen.q0[:3])
    return ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, observer=body), body


def torque(emulator):
    return {s.get("torque_enable") for s in emulator.servos.values()}


def test_a_straight_robot_without_homing_stops_at_the_start():
    chosen = experiment()
    emulator, body = straight_robot(chosen)
    with emulator:
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=30)  # the bus is not under test
        with pytest.raises(HardwareError, match=r"singular configuration in mode 1") as raised:
            run_hardware(chosen, bus, SimulatedPoseSource(body.pose), 1.0, homing=None)
        assert torque(emulator) == {0}
    assert raised.value.run.cycles == 0


def test_homing_brings_the_joints_to_the_start_shape_and_the_run_goes_on():
    chosen = experiment()
    emulator, body = straight_robot(chosen)
    with emulator:
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=30)  # the bus is not under test
        run = run_hardware(chosen, bus, SimulatedPoseSource(body.pose), 1.0)
        assert torque(emulator) == {0}  # the run's own end
    assert run.stopped_by == ""
    first = run.result.phi[0]
    assert np.abs(first - chosen.q0[3:]).max() <= math.radians(0.5) + 0.002  # one servo step
    assert run.cycles > 10


def test_an_unreachable_shape_is_refused_before_any_servo_moves():
    chosen = experiment(joints=[-0.5, -0.5, 2.8, 0.5, 0.5])  # 160 deg > the 150 deg yaw limit
    emulator, body = straight_robot(chosen)
    with emulator:
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=30)  # the bus is not under test
        with pytest.raises(HardwareError, match=r"yaw joint 3 \(phi_3\) at 160\.4 deg, beyond"):
            run_hardware(chosen, bus, SimulatedPoseSource(body.pose), 1.0)
        assert torque(emulator) == {0}
        assert {s.get("goal_position") for s in emulator.servos.values()} == {
            MX64_PROTOCOL_1.center_step
        }


def test_joints_that_do_not_arrive_stop_the_robot():
    chosen = experiment()
    emulator, body = straight_robot(chosen)
    slow = HomingSettings(speed=0.3, settle_s=0.1, tolerance=1e-6)  # tighter than a step
    with emulator:
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=30)  # the bus is not under test
        with pytest.raises(HardwareError, match=r"homing: yaw joint \d \(phi_\d\) is at"):
            run_hardware(chosen, bus, SimulatedPoseSource(body.pose), 1.0, homing=slow)
        assert torque(emulator) == {0}


class Joints:
    """Joints that follow their goals exactly (``stuck`` ones stay), on a clock that
    moves ``cycle`` seconds per command: a loop whose cycles run late."""

    def __init__(self, start, cycle, stuck=()):
        self.phi, self.cycle, self.stuck, self.now = np.array(start, float), cycle, stuck, 0.0

    def read(self):
        return self.phi.copy()

    def command(self, goals, mode, period):
        moving = [i for i in range(self.phi.size) if i not in self.stuck]
        self.phi[moving] = goals[moving]
        self.now += self.cycle
        return goals


def test_homing_counts_its_allowance_in_cycles_so_late_cycles_do_not_fail_it():
    shape = np.array([-0.5, -0.5, 0.5, 0.5, 0.5])
    settings = HomingSettings(speed=0.3, settle_s=0.5)
    # each cycle takes 5 periods: 1.67 s of ramp at 10 ms steps lasts 8.3 s of clock,
    # beyond the 2.2 s a wall-clock allowance gave
    late = Joints(np.zeros(5), cycle=0.05)
    report = home(late.read, late.command, shape, None, 0.01, settings, lambda: late.now, sleep)
    # the ramp's own length, 0.5 rad at 3 mrad a cycle: it ends with the goals at the
    # shape, not as soon as the joints come within tolerance of it
    assert report.cycles == math.ceil(0.5 / (0.3 * 0.01))
    assert np.array_equal(late.phi, shape)
    assert report.largest_error == 0.0
    assert report.duration_s == pytest.approx(report.cycles * 0.05)
    # a joint that never moves fails after the allowance's cycles, whatever the clock
    stuck = Joints(np.zeros(5), cycle=0.0, stuck=(2,))
    with pytest.raises(HardwareError, match=r"yaw joint 3 \(phi_3\) is at 0\.0 deg after 217"):
        home(stuck.read, stuck.command, shape, None, 0.01, settings, lambda: stuck.now, sleep)


def sleep(seconds):
    pass


def test_an_optimal_hardware_run_decides_ahead_and_reports_its_cycles(tmp_path):
    """Optimal switching on the emulated robot: decisions from the worker process, the
    cycle percentiles and the late count in summary.json, the late flag in telemetry."""
    from hybridkit_snake.hardware.run import HARDWARE_SUMMARY_KEYS, write_hardware_outputs

    data = tomllib.loads(bundled_scenario("paper").read_text())
    chosen = build_experiment(parse_scenario(data), CompilationCache(None))  # optimal
    hardware = chosen.scenario.hardware_or_default
    body = EmulatedBody(chosen.robot, hardware, chosen.q0[:3])
    # at the start shape, as `emulate` starts: homed from straight, the emulated body's
    # head ends far from the scenario's (eq. (2) near its singular straight shape), and
    # the run is another scene, one that turns near-singular at t = 4 s
    with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, observer=body) as emulator:
        start_at_q0(emulator, chosen)
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=30)  # a loaded reply is late
        run = run_hardware(chosen, bus, SimulatedPoseSource(body.pose), 4.5)
    summary = write_hardware_outputs(run, chosen, tmp_path)
    assert tuple(summary) == HARDWARE_SUMMARY_KEYS
    decisions = run.result.decisions
    assert [round(d.time) for d in decisions] == [0, 2, 4]
    assert summary["late_decisions"] == sum(d.late for d in decisions)
    on_time = [d for d in decisions[1:] if not d.late]
    assert all(d.candidates == 16 for d in on_time)  # a whole search, made by the worker
    cycles = summary["cycle_ms_p50"], summary["cycle_ms_p99"], summary["cycle_ms_max"]
    assert 0 < cycles[0] <= cycles[1] <= cycles[2]
    header = (tmp_path / "telemetry.csv").read_text().splitlines()
    assert "decision_late" in next(line for line in header if not line.startswith("#"))
