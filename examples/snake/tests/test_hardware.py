"""Section 5 on emulated servos: Table 1, eq. (14), pose sources and the closed loop."""

from __future__ import annotations

import math
import time
import tomllib

import numpy as np
import pytest
from emulated_servos import start_at_q0
from hybridkit_snake import build_experiment, load_scenario, parse_scenario
from hybridkit_snake.cli import bundled_scenario, main
from hybridkit_snake.hardware import DryRunBus, FaultPlan, ServoBus, ServoBusEmulator
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.motion_capture import MotionCapturePoseSource, planar_pose
from hybridkit_snake.hardware.mx64 import MX64_PROTOCOL_1, mx64
from hybridkit_snake.hardware.pitch import PitchController, grounded_from_pitch, pitch_targets
from hybridkit_snake.hardware.run import run_hardware, write_hardware_outputs
from hybridkit_snake.robot import snake_mode_space

from hybridkit import (
    CompilationCache,
    FixedScheduler,
    OdometryPoseSource,
    SimulatedPoseSource,
    SimulationSettings,
    checked_pose,
    simulate,
)
from hybridkit.errors import ConfigurationError, HardwareError, PoseError, StopRequestedError

ALPHA = math.pi / 120

# Table 1, for a link with both neighbours: (i, i-1, i+1) grounded? -> psi_id / alpha
TABLE_1 = {
    (True, False, False): 2,
    (True, False, True): 1,
    (True, True, False): 1,
    (True, True, True): 0,
    (False, False, False): 0,
    (False, False, True): -1,
    (False, True, False): -1,
    (False, True, True): -2,
}


@pytest.mark.parametrize(("row", "expected"), TABLE_1.items())
def test_pitch_targets_are_table_1(row, expected):
    own, before, after = row
    grounded = [True, before, own, after, True]  # link 4 of a 6-link snake is the middle one
    assert pitch_targets(grounded, ALPHA)[2] == pytest.approx(expected * ALPHA)


def test_head_and_tail_have_one_neighbour():
    # link 2 (first wheeled) and link n: the wheelless head and the missing link n+1 add 0
    targets = pitch_targets([True, False, True, True, False], ALPHA)
    assert targets.tolist() == pytest.approx([ALPHA, -2 * ALPHA, ALPHA, ALPHA, -ALPHA])
    assert pitch_targets([False, True, True, True, True], ALPHA)[0] == pytest.approx(-ALPHA)


def test_table_1_inverts_for_every_mode():
    for links in (6, 8, 9):
        space = snake_mode_space(links)
        for mode in space:
            grounded = tuple(r in mode.active for r in range(links - 1))
            assert grounded_from_pitch(pitch_targets(grounded, ALPHA), ALPHA) == grounded


def test_pi_law_of_eq_14_matches_its_closed_form():
    K_P, K_I, e0, dt = 4.0, 0.1, 0.05, 1e-4
    controller = PitchController(K_P, K_I, 1)
    psi = np.array([e0])
    for _ in range(round(2.0 / dt)):
        psi = psi + controller.rate(psi, np.zeros(1), dt) * dt
    # e'' + K_P e' + K_I e = 0, e(0) = e0, e'(0) = -K_P e0
    r1, r2 = np.roots([1.0, K_P, K_I])
    c1 = (-K_P * e0 - r2 * e0) / (r1 - r2)
    expected = c1 * np.exp(r1 * 2.0) + (e0 - c1) * np.exp(r2 * 2.0)
    assert psi[0] == pytest.approx(expected, rel=1e-3)


def test_odometry_reconstructs_the_simulated_head_pose():
    experiment = build_experiment(load_scenario(bundled_scenario("paper")), CompilationCache(None))
    mode = experiment.robot.modes.mode(5)
    result = simulate(
        experiment.system,
        FixedScheduler(mode),
        experiment.q0,
        experiment.initial_mode,
        SimulationSettings(4.0, 0.005, 2.0),
    )
    odometry = OdometryPoseSource(experiment.robot.model, result.q[0, :3])
    for t, q in zip(result.times, result.q, strict=True):
        w = odometry.read(t, q[3:], mode).w
    np.testing.assert_allclose(w, result.q[-1, :3], atol=2e-5)


class FakeFrame:
    numbers = iter(range(1, 1_000_000))

    def __init__(self, bodies):
        self.prefix = type("Prefix", (), {"frame_number": next(FakeFrame.numbers)})()
        self.rigid_bodies = bodies


class FakeBody:
    def __init__(self, id_num, pos, rot, valid=True):
        self.id_num, self.pos, self.rot, self.tracking_valid = id_num, pos, rot, valid


class FakeClient:
    class Event:
        def __init__(self):
            self.handlers = []

    def __init__(self):
        self.on_data_frame_received_event = FakeClient.Event()


def test_motion_capture_pose_and_staleness():
    yaw = 0.7
    z_up = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    y_up = (0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2))
    assert planar_pose((1.0, 2.0, 0.1), z_up, "z") == pytest.approx([1.0, 2.0, yaw])
    assert planar_pose((1.0, 0.1, -2.0), y_up, "y") == pytest.approx([1.0, 2.0, yaw])
    now = [10.0]
    client = FakeClient()
    source = MotionCapturePoseSource(3, up_axis="z", clock=lambda: now[0], client=client)
    mode = snake_mode_space(6).mode(1)
    with pytest.raises(PoseError, match="no motion-capture frame with rigid body 3"):
        source.read(10.0, np.zeros(5), mode)
    (handler,) = client.on_data_frame_received_event.handlers
    handler(FakeFrame([FakeBody(2, (9.0, 9.0, 0.0), z_up), FakeBody(3, (1.0, 2.0, 0.0), z_up)]))
    w = checked_pose(source, 10.05, np.zeros(5), mode, max_age=0.1)
    assert w == pytest.approx([1.0, 2.0, yaw])
    with pytest.raises(PoseError, match=r"0\.200 s old"):
        checked_pose(source, 10.2, np.zeros(5), mode, max_age=0.1)
    nan_source = SimulatedPoseSource(lambda: (np.array([np.nan, 0.0, 0.0]), 0.0))
    with pytest.raises(PoseError, match="non-finite pose"):
        checked_pose(nan_source, 0.0, np.zeros(5), mode, max_age=1.0)


def test_hardware_table_errors_name_the_key():
    data = tomllib.loads(bundled_scenario("paper").read_text())
    for table, message in (
        ({"yaw_ids": [1, 2, 3]}, "hardware.yaw_ids: must be a list of 5 ids, got 3 values"),
        ({"pitch_ids": [1, 7, 8, 9, 10]}, "hardware.pitch_ids: servo ids \\[1\\] are also yaw"),
        ({"protocol": 3.0}, r"hardware.protocol: must be one of \[1, 2\], got 3.0"),
        ({"yaw_signs": [1, 1, 2, 1, 1]}, "hardware.yaw_signs: must hold 1 or -1"),
        ({"K_P": -4}, "hardware.K_P: must be > 0"),
        ({"rate_hz": 100}, "hardware.rate_hz: unknown key"),
    ):
        with pytest.raises(ConfigurationError, match=message):
            parse_scenario({**data, "hardware": table})
    hardware = parse_scenario({**data, "hardware": {"protocol": 2.0}}).hardware
    assert hardware is not None
    assert (hardware.protocol, hardware.rate, hardware.K_P, hardware.K_I) == (2, 100.0, 4.0, 0.1)
    assert hardware.alpha == pytest.approx(math.pi / 120)
    assert hardware.pitch_ids == (6, 7, 8, 9, 10)


def emulated_experiment(strategy="random", **hardware):
    data = tomllib.loads(bundled_scenario("paper").read_text())
    data["simulation"]["strategy"] = strategy
    data["hardware"] = hardware
    return build_experiment(parse_scenario(data), CompilationCache(None))


class LoopClock:
    """The loop's own time: it moves only when the loop sleeps, so servos, body and loop
    see the same seconds however busy the machine is (a cycle's work takes none)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += max(seconds, 0.0)
        time.sleep(0.0005)  # let the emulator's thread answer


@pytest.mark.parametrize("protocol", [1, 2])
def test_closed_loop_through_adapter_and_emulator_tracks_and_lifts_by_table_1(protocol):
    experiment = emulated_experiment(protocol=float(protocol))
    hardware = experiment.scenario.hardware_or_default
    model = mx64(protocol)
    clock = LoopClock()
    body = EmulatedBody(experiment.robot, hardware, experiment.q0[:3], clock=clock)
    with ServoBusEmulator(model, hardware.servo_ids, observer=body, time_source=clock) as emulator:
        start_at_q0(emulator, experiment)
        bus = ServoBus(emulator.port, model)
        run = run_hardware(
            experiment,
            bus,
            SimulatedPoseSource(body.pose),
            6.5,
            clock=clock,
            sleep=clock.sleep,
        )
        assert all(s.get("torque_enable") == 0 for s in emulator.servos.values())
    result = run.result
    errors = experiment.system.tracking_errors(result.times, result.w)
    times = result.times
    print(
        f"protocol {protocol}.0: |w - w_d| {errors[0]:.4f} at t = 0, {errors[-1]:.5f} at "
        f"t = {times[-1]:.2f} s; {run.achieved_rate_hz:.1f} Hz; {len(result.decisions)} decisions"
    )
    assert run.achieved_rate_hz == pytest.approx(100.0, rel=0.02)  # on the loop's clock
    assert errors[-1] < 0.05 * errors[0]  # e = exp(-K t) e(0) ideally: 0.0015 e(0) at 6.5 s
    modes = result.modes
    used = sorted({int(m) for m in modes})
    assert len(used) >= 3  # random switching every 2 s
    space = experiment.robot.modes
    for number in used:
        grounded = [r in space.mode(number).active for r in range(5)]
        expected = pitch_targets(grounded, hardware.alpha)
        rows = np.flatnonzero(modes == number)
        for link, target in zip(range(2, 7), expected, strict=True):
            assert np.all(result.channels[f"psi_target_{link}"][rows] == target)
    # the body really lifted: its grounded sets followed the pitch servos
    assert len(body.grounded_history) >= 2


@pytest.mark.parametrize(
    ("faults", "message"),
    [
        ("overload=3@90", "servo 3 reports overload"),
        ("overheating=8@90", "servo 8 reports overheating"),
        ("silent=4@90", "servo 4 did not answer after 3 attempts"),
        ("drop=1.0", "servo 1 did not answer after 3 attempts"),
        ("corrupt=1.0", "servo 1 did not answer after 3 attempts"),
    ],
)
def test_every_fault_ends_in_torque_off_and_a_clear_error(faults, message, tmp_path):
    experiment = emulated_experiment("optimal")
    hardware = experiment.scenario.hardware_or_default
    body = EmulatedBody(experiment.robot, hardware, experiment.q0[:3])
    plan = FaultPlan.parse(faults)
    # a servo's status fault is the only ending these runs test: 10 attempts per read,
    # so a reply a loaded machine serves late is not taken for a lost one first
    retries = 3 if "did not answer" in message else 10
    with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, plan, observer=body) as emulator:
        start_at_q0(emulator, experiment)
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=retries)
        with pytest.raises(HardwareError, match=message) as raised:
            # no homing: the servos start at q0, so instruction N falls in the loop's
            # cycles whatever the machine's speed (homing's length is wall-clock)
            run_hardware(experiment, bus, SimulatedPoseSource(body.pose), 5.0, homing=None)
        torque = {i: s.get("torque_enable") for i, s in emulator.servos.items()}
    assert set(torque.values()) == {0}
    run = raised.value.run
    assert run.stopped_by == raised.value.reason
    summary = write_hardware_outputs(run, experiment, tmp_path)
    assert summary["stopped_by"] == raised.value.reason
    assert (tmp_path / "telemetry.csv").exists()
    if "@90" in faults:  # the fault came mid-run: what was logged before it is kept
        assert 0 < run.cycles == summary["cycles"]


class InterruptingPose:
    """A pose source whose 20th reading is interrupted by Ctrl-C."""

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def read(self, t, phi, mode):
        self.calls += 1
        if self.calls == 20:
            raise KeyboardInterrupt
        return self.inner.read(t, phi, mode)


def test_ctrl_c_switches_every_servo_off_and_keeps_the_telemetry():
    experiment = emulated_experiment("optimal")
    hardware = experiment.scenario.hardware_or_default
    body = EmulatedBody(experiment.robot, hardware, experiment.q0[:3])
    with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, observer=body) as emulator:
        start_at_q0(emulator, experiment)
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1)
        pose = InterruptingPose(SimulatedPoseSource(body.pose))
        with pytest.raises(StopRequestedError, match="stopped by Ctrl-C") as raised:
            run_hardware(experiment, bus, pose, 5.0)
        assert all(s.get("torque_enable") == 0 for s in emulator.servos.values())
    # reading 1 served the first decision (before the clock starts), 2-19 the cycles
    assert raised.value.run.cycles == 18


def test_stale_pose_stops_the_robot():
    experiment = emulated_experiment("optimal")
    hardware = experiment.scenario.hardware_or_default
    frozen = SimulatedPoseSource(lambda: (experiment.q0[:3], -100.0))
    with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids) as emulator:
        start_at_q0(emulator, experiment)
        with pytest.raises(HardwareError, match=r"pose is .* s old"):
            run_hardware(experiment, ServoBus(emulator.port, MX64_PROTOCOL_1), frozen, 2.0)
        assert all(s.get("torque_enable") == 0 for s in emulator.servos.values())


def test_dry_run_prints_packets_and_writes_outputs(tmp_path, capsys):
    status = main(["hardware", "paper", "--dry-run", "--duration", "0.05", "--out", str(tmp_path)])
    printed = capsys.readouterr().out
    assert status == 0
    assert "PING id=1 []  <ff ff 01 02 01 fb>" in printed
    assert "BULK_READ id=254" in printed
    assert "SYNC_WRITE id=254" in printed
    # speed limit 2 rad/s = 168 units, never 0 (which would mean maximum speed)
    assert "WRITE id=1 [20 a8 00]" in printed
    assert "torque off" in printed
    for name in ("trajectory.csv", "telemetry.csv", "summary.json"):
        assert (tmp_path / name).exists()


def test_hardware_without_port_is_refused(capsys, tmp_path):
    assert main(["hardware", "paper", "--out", str(tmp_path)]) == 2
    assert "no port: give --port" in capsys.readouterr().err


def test_goals_beyond_the_joint_limits_are_clamped_with_one_warning_each(caplog):
    import time

    from hybridkit_snake.hardware.cli import _initial_positions

    experiment = emulated_experiment("optimal", yaw_limit=0.3)
    bus = DryRunBus(MX64_PROTOCOL_1, lambda line: None, _initial_positions(experiment))
    pose = SimulatedPoseSource(lambda: (experiment.q0[:3], time.monotonic()))
    with caplog.at_level("WARNING", logger="hybridkit_snake.hardware"):
        # no homing: the start shape is beyond this yaw limit, which homing refuses
        run = run_hardware(experiment, bus, pose, 0.5, homing=None)
    clamped = [r.getMessage() for r in caplog.records if "clamped" in r.getMessage()]
    # phi(0) = (-pi/6, -pi/6, pi/6, pi/6, pi/6): every joint is beyond 0.3 rad
    assert sorted(m.split(":")[0] for m in clamped) == [f"yaw joint {i}" for i in range(1, 6)]
    assert all(m.endswith(("clamped to 0.3000", "clamped to -0.3000")) for m in clamped)
    assert run.cycles >= 2  # one warning per joint and side, not per cycle
    sync_writes = [packet for packet in bus.sent if packet[4] == 0x83]
    last = sync_writes[-1]  # yaw goals at the limits, both sides
    for limit in (0.3, -0.3):
        assert MX64_PROTOCOL_1.radians_to_steps(limit).to_bytes(2, "little") in last


def test_no_home_reaches_the_run(tmp_path, monkeypatch):
    """--no-home was parsed but not passed on (session 4): the run must get homing=None,
    and the default homing without it."""
    from hybridkit_snake.hardware import cli as hardware_cli
    from hybridkit_snake.hardware.run import DEFAULT_HOMING

    seen = []

    def recording(*arguments, homing, **keywords):
        seen.append(homing)
        return run_hardware(*arguments, homing=homing, **keywords)

    monkeypatch.setattr(hardware_cli, "run_hardware", recording)
    arguments = ["hardware", "paper", "--dry-run", "--duration", "0.05"]
    assert main([*arguments, "--out", str(tmp_path / "homed")]) == 0
    assert main([*arguments, "--no-home", "--out", str(tmp_path / "not-homed")]) == 0
    assert seen == [DEFAULT_HOMING, None]
