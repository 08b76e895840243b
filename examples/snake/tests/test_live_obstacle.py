"""Section 5's obstacle measured live: LiveParameters, the fake motion-capture stream, and
the hardware loop on the emulated bus seeing it (a stale stream, NaN, a collision)."""

from __future__ import annotations

import math
import re
import socket
import time
import tomllib

import numpy as np
import pytest
from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.hardware import ServoBus, ServoBusEmulator
from hybridkit_snake.hardware.cli import sensors
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.mocap_stream import (
    MotionCaptureStreamServer,
    StreamFaults,
    _spatial,
)
from hybridkit_snake.hardware.motion_capture import planar_pose, planar_position
from hybridkit_snake.hardware.mx64 import MX64_PROTOCOL_1
from hybridkit_snake.hardware.run import run_hardware
from polling import wait_for

from hybridkit import CompilationCache, LiveParameters, SimulatedPoseSource
from hybridkit.errors import DimensionError, HardwareError, MeasurementError

# the servo emulator is a thread of this process: the bus waits for a late reply
pytestmark = pytest.mark.usefixtures("patient_bus")


class ManualClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_live_parameters_fit_the_velocity_and_refuse_stale_or_non_finite_data():
    clock = ManualClock()
    live = LiveParameters("obstacle", 2, max_age=0.05, window=0.2, clock=clock)
    with pytest.raises(MeasurementError, match="no measurement of the obstacle"):
        live.at(0.0)
    velocity = np.array([0.3, -0.12])
    for k in range(30):  # 100 Hz; the fit keeps the last 0.2 s
        clock.now = 100.0 + 0.01 * k
        live.push(np.array([1.0, 2.0]) + velocity * (clock.now - 100.0))
    np.testing.assert_allclose(live.at(5.0), [1.0 + 0.3 * 0.29, 2.0 - 0.12 * 0.29])
    np.testing.assert_allclose(live.rate(5.0), velocity, atol=1e-9)
    clock.now += 0.06
    with pytest.raises(MeasurementError, match=r"0\.060 s old \(at most 0\.050 s"):
        live.at(5.0)
    live.push([math.nan, 1.0])
    with pytest.raises(MeasurementError, match=r"\[nan, 1.0\] \(not finite\)"):
        live.rate(5.0)
    with pytest.raises(DimensionError, match="measurement of obstacle"):
        live.push([1.0, 2.0, 3.0])


@pytest.mark.parametrize("up_axis", ["y", "z"])
def test_the_fake_stream_inverts_the_ground_plane_projection(up_axis):
    for pose in ([0.3, -1.2, 2.5], [-0.4, 0.7, -3.0]):
        position, rotation = _spatial(pose, up_axis)
        np.testing.assert_allclose(planar_pose(tuple(position), tuple(rotation), up_axis), pose)
        np.testing.assert_allclose(planar_position(tuple(position), up_axis), pose[:2])


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def live_scenario(**hardware):
    """The paper's scene with the obstacle measured; 0.3 s ages, not the default 0.1:
    the fake stream is a thread of this process, which a loaded machine may hold back
    (the staleness tests set their own)."""
    data = tomllib.loads(bundled_scenario("paper").read_text())
    data["simulation"]["strategy"] = "optimal"
    ages = {"max_obstacle_age": 0.3, "max_pose_age": 0.3}
    data["hardware"] = {"obstacle": "mocap", "pose": "odometry", **ages, **hardware}
    return parse_scenario(data)


class CountingPose:
    """The emulated body's head as the loop reads it, counting the loop's cycles (one
    reading each), so that stream faults are timed by the loop's progress."""

    def __init__(self, body) -> None:
        self.body = body
        self.cycles = 0

    def __call__(self):
        self.cycles += 1
        return self.body.pose()


def run_with_stream(scenario, obstacle, duration, measured_pose=False, **faults):
    """The section 5 loop: emulated servos, the head from the emulated body, the obstacle
    from ``obstacle(t)`` through the fake motion-capture stream, its faults conditions
    on ``pose.cycles``, the loop's cycle count (``faults`` maps a fault to a cycle)."""
    scripted = build_experiment(scenario, CompilationCache(None))
    hardware = scenario.hardware_or_default
    body = EmulatedBody(scripted.robot, hardware, scripted.q0[:3])
    pose = CountingPose(body)
    port = free_port()
    origin: list[float] = []

    def obstacle_now():
        """``obstacle`` on a clock 1 s ahead of the loop's, held at its start until the
        loop's first cycle (however long building and compiling took)."""
        if pose.cycles == 0:
            return obstacle(0.0)
        if not origin:
            origin.append(time.monotonic() - 1.0)
        return obstacle(time.monotonic() - origin[0])

    bodies = {
        hardware.mocap_rigid_body: lambda: body.pose()[0],
        hardware.mocap_obstacle_body: obstacle_now,
    }
    conditions = {
        name: (lambda cycle=cycle: pose.cycles >= cycle) for name, cycle in faults.items()
    }
    stream_faults = StreamFaults(body=hardware.mocap_obstacle_body, **conditions)
    server = MotionCaptureStreamServer(
        port, bodies, up_axis=hardware.mocap_up_axis, faults=stream_faults
    )
    with server:
        measured = sensors(scenario, scripted.q0[:3], scripted.robot.model, port)
        try:
            measured.wait_for_obstacle()
            experiment = build_experiment(
                scenario, CompilationCache(None), obstacle_source=measured.obstacle
            )
            with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, observer=body) as emulator:
                for angle, servo_id in zip(experiment.q0[3:], hardware.yaw_ids, strict=True):
                    # the registers too: the emulator's motion thread copies the position
                    # into them, but a loaded machine may run the first read before it does
                    # (a straight snake, singular in every mode)
                    steps = emulator.model.radians_to_steps(angle)
                    emulator.servos[servo_id].position = float(steps)
                    emulator.servos[servo_id].set("present_position", steps)
                    emulator.servos[servo_id].set("goal_position", steps)
                # 30 attempts per read, each waiting 0.5 s for its reply (the module's
                # patient_bus): these runs end by the obstacle's faults; clean-clone CI runs
                # lost servo 1 after 10, then 30, attempts of 34 ms
                bus = ServoBus(emulator.port, MX64_PROTOCOL_1, retries=30)
                try:
                    source = measured.pose if measured_pose else SimulatedPoseSource(pose)
                    run = run_hardware(experiment, bus, source, duration, homing=None)
                    error = None
                except HardwareError as raised:
                    run, error = raised.run, raised
                torque = {s.get("torque_enable") for s in emulator.servos.values()}
        finally:
            measured.stop()
    return experiment, run, error, torque, origin


def test_the_loop_avoids_the_obstacle_as_measured():
    scenario = live_scenario()
    script = build_experiment(scenario, CompilationCache(None)).obstacle
    _, run, error, torque, _ = run_with_stream(scenario, lambda t: script.center(t), 4.0)
    assert error is None, error
    assert torque == {0}
    channels = run.result.channels
    measured = np.column_stack([channels["x_ob"], channels["y_ob"]])
    # the telemetry records the stream's obstacle: a point of the scripted line at the
    # stream's clock, which runs a constant offset ahead of the run's
    velocity = np.asarray(scenario.obstacle.velocity)
    relative = measured - script.center(0.0)
    stream_time = relative @ velocity / (velocity @ velocity)
    off_line = relative - np.outer(stream_time, velocity)
    assert np.abs(off_line).max() < 1e-6  # NatNet sends float32: 0.6 m to 6e-8 m
    # until the loop's first cycle the stream holds the script's start (stream time 0);
    # the samples that read it are the run's first ones, however many cycles the
    # stream's thread took to send its next frame (a loaded machine holds it back: a
    # clean-clone two-worker run saw more than one such sample); once the stream has
    # moved, every sample reads ahead of the run (held: within float32's resolution of
    # the start, 3e-8 m at 7 mm/s, about 4 us)
    held = np.abs(stream_time) < 1e-4
    moved = int(np.argmin(held))  # the first sample past the start
    assert not held[moved:].any()
    lag = stream_time - run.result.times
    assert lag[moved:].min() > 0.0
    # the stream's clock runs at the run's (slope 1), a constant offset apart, give or
    # take a frame (8 ms) and a cycle (10 ms) for most samples: on a loaded machine the
    # stream's threads can be held back for a while (0.21 s, then 0.78 s, seen in
    # clean-clone two-worker runs), so the bound is on the median, not the largest
    times = run.result.times[moved:]
    stream_time = stream_time[moved:]
    slope, offset = np.polyfit(times, stream_time, 1)
    assert slope == pytest.approx(1.0, abs=0.05)
    assert np.median(np.abs(stream_time - (slope * times + offset))) < 0.05
    assert np.ptp(stream_time) > 3.0  # it moved, as the script moves it, over the run
    assert len(run.result.decisions) >= 2  # optimal switching, with the measured obstacle


@pytest.mark.parametrize(
    ("fault", "why"),
    [
        ("stop", ""),
        ("untracked", "; since then: rigid body 2 not tracked in frame"),
        ("backwards", "(out of order,"),
    ],
)
def test_a_stream_that_goes_stale_stops_the_robot_with_torque_off_and_says_why(fault, why):
    """The stream stops, or marks the obstacle untracked, or sends frames out of order,
    from the loop's 50th cycle: the robot stops once the last measurement is 0.3 s old
    (0.3 s, not less: the fake stream is a thread of this process, which a loaded machine
    may hold back)."""
    scenario = live_scenario(max_obstacle_age=0.3)
    script = build_experiment(scenario, CompilationCache(None)).obstacle
    _, run, error, torque, _ = run_with_stream(
        scenario, lambda t: script.center(t), 6.0, **{fault: 50}
    )
    assert isinstance(error, HardwareError)  # the loop's stop, naming the measurement
    assert "latest measurement of the obstacle is" in error.reason
    assert "(at most 0.300 s allowed)" in error.reason
    assert why in error.reason
    assert torque == {0}
    assert run.stopped_by == error.reason
    # the fault began at cycle 50 (the 49th sample, the first read served a decision):
    # the stop came once the last measurement was 0.3 s old, as the loop measured it
    age = float(
        re.search(r"latest measurement of the obstacle is ([0-9.]+) s old", error.reason)[1]
    )
    assert age >= 0.3
    times = run.result.times
    assert times.size > 49
    # not before the fault, and within the allowed age of it, give or take a frame and a
    # cycle; how much sooner than 0.1 s depends on when the stream's last frame came,
    # which a loaded machine delays
    assert 0.0 <= times[-1] - times[48] < 0.3 + 0.3


def test_a_non_finite_obstacle_stops_the_robot():
    scenario = live_scenario()
    script = build_experiment(scenario, CompilationCache(None)).obstacle
    _, run, error, torque, _ = run_with_stream(scenario, lambda t: script.center(t), 6.0, nan=50)
    assert isinstance(error, HardwareError)
    assert "the obstacle was measured as [nan, nan] (not finite)" in error.reason
    assert run.stopped_by == error.reason
    assert torque == {0}
    # pose read 1 served the first decision; read 50 (cycle 49) lets the stream send NaN,
    # which that same cycle's obstacle read may already see (the stream's thread runs
    # between the cycle's pose and obstacle reads on a loaded machine: a clean-clone CI
    # run recorded 48) or the next cycle's does
    assert run.result.times.size >= 48


def test_an_obstacle_moved_onto_the_robot_is_a_collision_stop():
    scenario = live_scenario()
    experiment = build_experiment(scenario, CompilationCache(None))
    head = experiment.q0[:2]
    start = experiment.obstacle.center(0.0)

    def pushed_by_hand(t):  # from the script's start to the head within 2 s
        fraction = min(t / 2.0, 1.0)
        return start + fraction * (head - start)

    _, run, error, torque, origin = run_with_stream(scenario, pushed_by_hand, 6.0)
    channels, times = run.result.channels, run.result.times
    # what a run that ends without the collision saw (one clean-clone CI run did, on a
    # machine twice as slow as usual; not reproduced since, under three CPU burners too)
    seen = (
        "no sample"
        if times.size == 0
        else (
            f"{times.size} samples to t = {times[-1]:.3f} s, clearance from "
            f"{channels['clearance'][0]:.3f} to {channels['clearance'].min():.3f} m, the "
            f"obstacle measured last at ({channels['x_ob'][-1]:.3f}, {channels['y_ob'][-1]:.3f}), "
            f"the stream's clock started: {bool(origin)}"
        )
    )
    assert error is not None, seen
    assert "collision" in error.reason, error.reason
    assert torque == {0}
    assert run.result.channels["clearance"][-1] <= 0.0


@pytest.mark.parametrize("port", ["70000", "0", "nine"])
def test_a_stream_port_out_of_range_is_refused_by_name(port, capsys, tmp_path):
    from hybridkit_snake.cli import main

    with pytest.raises(SystemExit) as ended:
        main(["hardware", "paper", "--dry-run", "--mocap-stream", port, "--out", str(tmp_path)])
    assert ended.value.code == 2
    assert f"expected a UDP port from 1 to 65535, got '{port}'" in capsys.readouterr().err


def test_the_paper_start_runs_with_the_head_measured_by_motion_capture():
    """The paper's start heading is 3.24 rad against a desired pi; the tracker's atan2
    measures -3.04. Unwrapped against w_d(0), the run tracks as with odometry."""
    scenario = live_scenario(pose="mocap")
    script = build_experiment(scenario, CompilationCache(None)).obstacle
    experiment, run, error, torque, _ = run_with_stream(
        scenario, lambda t: script.center(t), 4.0, measured_pose=True
    )
    assert error is None, error
    assert torque == {0}
    headings = run.result.w[:, 2]
    assert abs(headings[0] - np.pi) < 0.5  # the turn nearest w_d(0) = pi, not -3.04
    assert np.abs(np.diff(headings)).max() < 0.5  # no turn of 2 pi between cycles
    errors = experiment.system.tracking_errors(run.result.times, run.result.w)
    assert errors[-1] < 0.5 * errors[0]  # e' = -K e: exp(-4) ideally, slower on servos


def test_a_malformed_datagram_is_dropped_and_counted_and_the_receiver_lives():
    from hybridkit_snake.hardware.motion_capture import natnet_client
    from hybridkit_snake.hardware.natnet_packets import (
        NAT_FRAMEOFDATA,
        RigidBodyState,
        frame_of_data,
        message,
    )

    port = free_port()
    frames = []
    server = MotionCaptureStreamServer(port, {1: lambda: (0.1, 0.2, 0.3)}, rate=200.0)
    good = frame_of_data(7, [RigidBodyState(1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))], 0.0)
    bad = [
        good[: len(good) // 2],  # truncated
        message(NAT_FRAMEOFDATA, b"\xff" * 40),  # garbage: absurd counts
        message(NAT_FRAMEOFDATA, good[4:10]),  # cut inside the prefix
        b"\x07\x00",  # a header cut short
    ]
    with server:
        client = natnet_client("127.0.0.1", "127.0.0.1", port)
        client.on_data_frame_received_event.handlers.append(frames.append)
        client.connect()
        client.run_async()
        try:
            assert wait_for_count(frames, 5)
            for datagram in bad:
                server.send_raw(datagram)
            sent_after = server.frames + 20
            # a loaded client reads its socket late: wait for frames the server sent after
            # the bad datagrams (one socket, in order), not for any 20 more frames
            assert wait_for(lambda: frames[-1].prefix.frame_number >= sent_after, 20.0)
            dropped = client.dropped
        finally:
            client.shutdown()
    assert dropped == len(bad)
    assert "error" in client.last_drop.lower()
    assert {body.id_num for frame in frames for body in frame.rigid_bodies} == {1}


def wait_for_count(items, count, seconds=20.0):
    return wait_for(lambda: len(items) >= count, seconds, every=0.01)


def test_a_mocap_stream_for_a_scenario_that_measures_nothing_is_refused(capsys, tmp_path):
    from hybridkit_snake.cli import main

    status = main(
        ["hardware", "paper", "--dry-run", "--mocap-stream", "9870", "--out", str(tmp_path / "o")]
    )
    assert status == 2
    error = capsys.readouterr().err
    assert 'set [hardware] obstacle = "mocap"' in error
    assert "paper-live" in error
    assert not (tmp_path / "o").exists()


class EverReadingSource:
    """A measured obstacle that moves between any two reads (a stream's thread)."""

    def __init__(self):
        self.reads = 0

    def at(self, t):
        self.reads += 1
        return np.array([0.001 * self.reads, -0.001 * self.reads])


def test_a_samples_obstacle_coordinates_are_one_reads():
    from hybridkit_snake.experiment import ObstacleCentre, ObstacleCoordinate
    from hybridkit_snake.obstacle import MovingObstacle

    source = EverReadingSource()
    centre = ObstacleCentre(MovingObstacle.measured(source, 0.03))
    x, y = ObstacleCoordinate(centre, 0), ObstacleCoordinate(centre, 1)
    q = np.zeros(8)
    first = (x(q, 1.0), y(q, 1.0))
    assert first == (0.001, -0.001)  # one read for both: on one line through the origin
    second = (x(q, 1.01), y(q, 1.01))
    assert second == (0.002, -0.002)  # the next sample reads again
    assert source.reads == 2
