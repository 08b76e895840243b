"""Issue 24, item 1: the snake as a ROS 2 node on ros2_control's topics, and its body
emulated behind them; every ending publishes zero velocities and writes the files; no
packet leaves this host (discovery on loopback, the multicast counter unchanged).

The root conftest sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a random
``ROS_DOMAIN_ID`` before anything imports rclpy; the children inherit both."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"  # the root conftest

from geometry_msgs.msg import PoseStamped  # noqa: E402
from hybridkit_snake import build_experiment, load_scenario, parse_scenario  # noqa: E402
from hybridkit_snake.cli import bundled_scenario  # noqa: E402
from hybridkit_snake.experiment import run_experiment  # noqa: E402
from hybridkit_snake.ros.topics import GroundedRows, LiftGoals, snake_topics  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from polling import wait_while_working  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

from hybridkit import CompilationCache, SimulationResult, warm_up  # noqa: E402
from hybridkit.errors import (  # noqa: E402
    ConfigurationError,
    HardwareError,
    ParameterError,
    PoseError,
)
from hybridkit.ros import (  # noqa: E402
    PoseStampedSource,
    RosActuators,
    RosNode,
    RosOutputs,
    RosTopics,
    planar_pose,
)
from hybridkit.ros.node import DECISIONS  # noqa: E402
from hybridkit.ros.outputs import yaw_quaternion  # noqa: E402

PAPER = bundled_scenario("paper")

STARTUP_S = 240
"""How long a child may take to reach its loop: a hang detector, not a speed claim (a
child that finds the kernels uncompiled compiles them first, for a minute or more on a
loaded 2-core machine)."""

PATIENT = """
[hardware]
max_pose_age = 2.0
max_obstacle_age = 2.0

[ros]
max_joint_state_age = 1.0
start_timeout = 240.0
"""
"""The paper's scene with ages a loaded machine keeps to (the emulator's publishing
thread and the node share two cores with the other tests); the defaults are 0.1 s. The
joint states' is the shortest, so that a killed emulator is seen there first."""


def out_mcast_packets() -> int:
    """The host's ``IpExt: OutMcastPkts`` (``/proc/net/netstat``): IP multicast sent."""
    lines = Path("/proc/net/netstat").read_text().splitlines()
    for names, values in zip(lines[::2], lines[1::2], strict=True):
        if names.startswith("IpExt:"):
            return int(dict(zip(names.split(), values.split(), strict=True))["OutMcastPkts"])
    raise AssertionError("no IpExt line in /proc/net/netstat")


MULTICAST_BEFORE = out_mcast_packets()  # before this module starts any node


@pytest.fixture(scope="module")
def patient_paper(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ros") / "paper.toml"
    path.write_text(PAPER.read_text() + PATIENT)
    warm_up(build_experiment(load_scenario(path)).system)  # the children load, not compile
    return path


@pytest.fixture(scope="module")
def node():
    with RosNode("hybridkit_test") as made:
        yield made


def as_from_a_shell() -> None:
    """The stop signals' default actions in a child (a test worker ignores SIGINT, and
    an ignored signal stays ignored across exec)."""
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        signal.signal(getattr(signal, name), signal.SIG_DFL)


def child(*arguments: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "hybridkit_snake.cli", *arguments],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_from_a_shell,
    )


class Listener:
    """The test's own node on the controller's outputs and the yaw commands."""

    def __init__(self, node: RosNode, scenario: Path) -> None:
        topics = snake_topics(load_scenario(scenario))
        self.commands: list[list[float]] = []
        self.decisions: list[dict] = []
        self.diagnostics: list[object] = []
        self._lock = threading.Lock()
        self.subscriptions = [
            node.subscribe(Float64MultiArray, topics.joint_commands, self._command),
            node.subscribe(String, "/hybridkit_snake/decision", self._decision, DECISIONS),
        ]
        from diagnostic_msgs.msg import DiagnosticArray

        self.subscriptions.append(
            node.subscribe(DiagnosticArray, "/diagnostics", self.diagnostics.append)
        )

    def _command(self, message) -> None:
        with self._lock:
            self.commands.append(list(message.data))

    def _decision(self, message) -> None:
        with self._lock:
            self.decisions.append(json.loads(message.data))

    def last_command(self) -> list[float]:
        with self._lock:
            return self.commands[-1]


def run_pair(node, scenario, out, emulator_options=(), duration="20", act=None):
    """``ros-emulate`` and ``ros`` as two processes; ``act(controller, emulator,
    listener)`` runs once the controller's commands flow. Returns (status, listener,
    controller's stderr)."""
    listener = Listener(node, scenario)
    emulator = child("ros-emulate", str(scenario), *emulator_options)
    try:
        controller = child("ros", str(scenario), "--duration", duration, "--out", str(out))
        try:
            if act is not None:
                flowing = wait_while_working(lambda: len(listener.commands) > 50, controller.pid)
                assert flowing == "held", f"no commands from the node: it {flowing}"
                act(controller, emulator, listener)
            _, error = controller.communicate(timeout=STARTUP_S + 120)
        finally:
            if controller.poll() is None:
                controller.kill()
                controller.wait()
    finally:
        if emulator.poll() is None:
            emulator.send_signal(signal.SIGINT)
            emulator.communicate(timeout=30)
    time.sleep(0.5)  # the last reliable messages reach the listener
    return controller.returncode, listener, error


# -- in-process: the conversions and the checks -----------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0, math.pi - 1e-9])
def test_a_pose_stamped_gives_its_planar_pose_and_back(yaw):
    message = PoseStamped()
    message.pose.position.x, message.pose.position.y, message.pose.position.z = 0.4, -0.2, 1.0
    o = message.pose.orientation
    o.x, o.y, o.z, o.w = yaw_quaternion(yaw)
    assert planar_pose(message) == pytest.approx([0.4, -0.2, yaw], abs=1e-12)
    # a rotation about x (a tilted marker) leaves the heading: q = q_z(yaw) q_x(0.1)
    c, s = math.cos(yaw / 2), math.sin(yaw / 2)
    cx, sx = math.cos(0.05), math.sin(0.05)
    o.w, o.x, o.y, o.z = c * cx, c * sx, s * sx, s * cx
    assert planar_pose(message)[2] == pytest.approx(yaw, abs=1e-9)


def test_topics_refuse_repeated_or_missing_joint_names():
    with pytest.raises(ParameterError, match=r"joint names \['a'\] appear twice"):
        RosTopics(("a", "b"), contact_joint_names=("a",))
    with pytest.raises(ParameterError, match="at least one joint"):
        RosTopics(())
    with pytest.raises(ParameterError, match="'torque': expected 'velocity' or 'position'"):
        RosTopics(("a",), command_interface="torque")


def test_the_ros_table_is_checked_by_name():
    data = dict(__import__("tomllib").loads(PAPER.read_text()))
    data["ros"] = {"yaw_joints": ["j1", "j2", "j3", "j4", "j1"]}
    with pytest.raises(ConfigurationError, match=r"ros.yaw_joints: repeats a name"):
        parse_scenario(data)
    data["ros"] = {"pitch_joints": ["p2", "p3"]}
    with pytest.raises(ConfigurationError, match=r"ros\.pitch_joints: must be a list of 5 names"):
        parse_scenario(data)
    data["ros"] = {"pitch_joints": ["yaw_joint_1", "a", "b", "c", "d"]}
    with pytest.raises(ConfigurationError, match=r"joints \['yaw_joint_1'\] are also yaw"):
        parse_scenario(data)
    data["ros"] = {"head": "gps"}
    with pytest.raises(ConfigurationError, match=r"ros\.head: must be one of"):
        parse_scenario(data)


def test_table_1_goals_invert_to_the_mode_grounded_for_every_mode():
    experiment = build_experiment(load_scenario(PAPER), CompilationCache(None))
    alpha = experiment.scenario.hardware_or_default.alpha
    goals, grounded = LiftGoals(5, alpha), GroundedRows(5, alpha)
    for mode in experiment.robot.modes:
        assert list(grounded(np.array(goals(mode)))) == sorted(mode.active)


def test_no_joint_state_is_a_hardware_error_naming_the_topic_and_joints(node):
    topics = RosTopics(("j1", "j2"), joint_states="/nobody/joint_states")
    actuators = RosActuators(node, topics, start_timeout=0.3)
    with pytest.raises(HardwareError, match=r"no joint state of \['j1', 'j2'\] on "):
        actuators.start()


def test_a_joint_state_older_than_its_limit_stops_the_robot(node):
    from sensor_msgs.msg import JointState

    clock = [100.0]
    topics = RosTopics(("j1", "j2"), joint_states="/aged/joint_states")
    actuators = RosActuators(node, topics, max_state_age=0.1, clock=lambda: clock[0])
    actuators.states(JointState(name=["j2", "j1", "other"], position=[2.0, 1.0, 9.0]))
    assert actuators.read().tolist() == [1.0, 2.0]  # by name, not by place
    clock[0] += 0.25
    with pytest.raises(HardwareError, match=r"is 0.250 s old \(at most 0.100 s allowed\)"):
        actuators.read()
    actuators.states(JointState(name=["j1", "j2"], position=[1.0, math.nan]))
    with pytest.raises(HardwareError, match="not finite"):
        actuators.read()


def test_a_pose_refused_for_its_frame_or_order_says_why(node):
    clock = [10.0]
    source = PoseStampedSource(node, "/refused/pose", "world", clock=lambda: clock[0])
    message = PoseStamped()
    message.header.frame_id = "map"
    source.pose(message)
    with pytest.raises(PoseError, match="in frame 'map', not 'world', was ignored"):
        source.read(10.0, np.zeros(5), None)
    message.header.frame_id = "world"
    message.header.stamp.sec = 5
    source.pose(message)
    assert source.read(10.0, np.zeros(5), None).w.tolist() == [0.0, 0.0, 0.0]
    message.header.stamp.sec = 4
    source.pose(message)
    assert "out of order" in source.read(10.0, np.zeros(5), None).note


def test_markers_put_each_wheel_where_the_model_does_coloured_by_contact(node):
    experiment = build_experiment(load_scenario(PAPER), CompilationCache(None))
    scene = experiment.scene()
    outputs = RosOutputs(node, ["a guard"], 0.01, scene)
    mode = experiment.robot.modes.mode(3)
    markers = outputs.markers(experiment.q0, mode.number, {"x_ob": -0.6, "y_ob": -0.3})
    starts, ends = experiment.robot.model.collision_segments(experiment.q0)
    bodies = [m for m in markers.markers if m.ns == "bodies"]
    assert len(bodies) == len(starts)
    for marker, start, end, name, row in zip(
        bodies,
        starts,
        ends,
        scene.body_names,
        experiment.robot.model.collision_contact_rows,
        strict=True,
    ):
        centre = (start + end) / 2
        assert [marker.pose.position.x, marker.pose.position.y] == pytest.approx(centre)
        heading = 2 * math.atan2(marker.pose.orientation.z, marker.pose.orientation.w)
        direction = np.arctan2(*(end - start)[::-1])
        assert math.remainder(heading - direction, 2 * math.pi) == pytest.approx(0, abs=1e-9)
        if row >= 0:  # a wheel: green touching, grey lifted
            touching = row in mode.active
            assert (marker.color.g > 0.65) == touching, name
    obstacle = [m for m in markers.markers if m.type == m.CYLINDER]
    assert len(obstacle) == 1
    assert obstacle[0].pose.position.x == -0.6
    assert obstacle[0].scale.x == pytest.approx(0.06)


def test_diagnostics_report_the_cycle_percentiles_of_what_was_recorded(node):
    outputs = RosOutputs(node, [], 0.01)
    cycles = np.random.default_rng(4).uniform(0.001, 0.012, 300)
    for index, cycle in enumerate(cycles):
        outputs.sample(
            index * 0.01, np.zeros(8), np.zeros(5), 1, 1.0, 1.0, 0.0, {}, {"cycle_s": cycle}
        )
    status = outputs.diagnostics().status[0]
    values = {item.key: item.value for item in status.values}
    assert float(values["cycle_ms_p99"]) == pytest.approx(np.percentile(cycles, 99) * 1e3, abs=1e-3)
    assert float(values["cycle_ms_max"]) == pytest.approx(cycles.max() * 1e3, abs=1e-3)
    assert int(values["cycles_over_period"]) == int(np.sum(cycles > 0.01))
    assert status.level == status.WARN  # cycles over the period were recorded


# -- two processes over ROS 2 -----------------------------------------------------------


def test_the_paper_over_ros_decides_as_simulate_and_ends_in_zero_commands(
    node, patient_paper, tmp_path
):
    """30 s of the paper's scene: its decisions over ROS 2 are ``simulate``'s, at the
    same instants, up to the first near-tie (at 24 s ``simulate`` prefers mode 5 to mode
    1 by 3e-3 in 307.7, 1e-5 relative: a state a hair away, as a loaded machine's timing
    gives, may choose 1 there); the first switches (to modes 5 and 12 at 24 and 26 s,
    back to 1 at 28 s) are in these 30 s."""
    started = time.time()
    status, listener, error = run_pair(node, patient_paper, tmp_path / "ros", duration="30")
    assert status == 0, error
    summary = json.loads((tmp_path / "ros" / "summary.json").read_text())
    assert summary["stopped_by"] == ""
    assert summary["stop_problems"] == []
    run = SimulationResult.load_csv(tmp_path / "ros" / "trajectory.csv")
    scenario = load_scenario(patient_paper).with_overrides(duration=30.0)
    simulated = run_experiment(build_experiment(scenario)).result
    expected = [d for d in simulated.decisions if d.time < 29.5]
    assert {d.to_mode for d in expected} == {1, 5, 12}  # the scene switches in these 30 s
    published = [(round(d["time"]), d["to_mode"]) for d in listener.decisions]
    assert published == [(round(d.time), d.to_mode) for d in run.decisions]  # as written
    assert [t for t, _ in published] == [round(d.time) for d in expected]  # same instants
    for (_, mode), reference in zip(published, expected, strict=True):
        if mode != reference.to_mode:  # the first difference must be a near-tie of simulate's
            gap = abs(reference.costs[mode] - reference.cost)
            print(f"t = {reference.time:g} s: mode {mode}, simulate's {reference.to_mode}")
            assert gap <= 1e-4 * abs(reference.cost), (reference.time, gap)
            break
    # the emulated body followed the modes the node chose
    assert set(run.modes.tolist()) == {mode for _, mode in published}
    # the head along its simulated path
    head = np.column_stack(
        [np.interp(run.times, simulated.times, simulated.w[:, i]) for i in range(2)]
    )
    gap = np.hypot(*(run.w[:, :2] - head).T)
    print(f"head within {gap.max() * 1e3:.2f} mm of simulate over {run.times[-1]:.1f} s")
    assert gap.max() < 0.005
    assert listener.last_command() == [0.0] * 5
    assert len(listener.diagnostics) >= 25  # once a second
    # run.mcap as Foxglove reads it: its schemas, indexed, wall-clock stamps, and the
    # transform world -> head where trajectory.csv has the head
    with (tmp_path / "ros" / "run.mcap").open("rb") as stream:
        reader = make_reader(stream)
        summary_ = reader.get_summary()
        schemas = {summary_.schemas[c.schema_id].name for c in summary_.channels.values()}
        assert {"foxglove.FrameTransforms", "foxglove.SceneUpdate"} <= schemas
        assert summary_.chunk_indexes  # indexed
        clock = {m.name: m.metadata for m in reader.iter_metadata()}["hybridkit.clock"]
        transforms = [
            (message.log_time, json.loads(message.data))
            for _, _, message in reader.iter_messages(topics=["/tf"])
        ]
    assert clock["clock"] == "wall"
    origin = int(clock["origin_ns"])
    assert abs(origin / 1e9 - started) < 600  # stamped on the wall clock of this run
    assert len(transforms) > 5 * 30  # at most 20 Hz (one per sample): fewer when loaded
    for stamp, message in transforms[::50]:
        index = int(np.argmin(abs(run.times - (stamp - origin) / 1e9)))
        head = message["transforms"][0]
        assert (head["parent_frame_id"], head["child_frame_id"]) == ("world", "head")
        position = [head["translation"]["x"], head["translation"]["y"]]
        assert position == pytest.approx(run.w[index, :2].tolist(), abs=1e-12)


@pytest.mark.parametrize(("name", "status"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_stop_signal_ends_the_node_in_zero_commands_and_files(
    node, patient_paper, tmp_path, name, status
):
    def stop(controller, emulator, listener):
        controller.send_signal(getattr(signal, name))

    code, listener, error = run_pair(node, patient_paper, tmp_path, duration="120", act=stop)
    assert code == status, error
    assert listener.last_command() == [0.0] * 5
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stopped_by"].startswith("stopped by"), summary["stopped_by"]
    assert summary["cycles"] >= 50  # 51 commands seen; the signal may cut the last sample
    assert (tmp_path / "run.mcap").stat().st_size > 0


def test_the_emulator_killed_ends_the_node_in_zero_commands(node, patient_paper, tmp_path):
    def kill(controller, emulator, listener):
        emulator.kill()

    code, listener, error = run_pair(node, patient_paper, tmp_path, duration="120", act=kill)
    assert code == 1, error
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "the joint state on /joint_states is" in summary["stopped_by"]
    assert listener.last_command() == [0.0] * 5  # the listener is still subscribed


def test_a_stale_obstacle_ends_the_node_in_zero_commands(node, patient_paper, tmp_path):
    code, listener, error = run_pair(
        node, patient_paper, tmp_path, ("--obstacle-until", "3"), duration="120"
    )
    assert code == 1, error
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "the latest measurement of the obstacle is" in summary["stopped_by"]
    assert 3.0 < summary["duration"] < 3.0 + 2.0 + 1.0  # stale after its 2 s allowance
    assert listener.last_command() == [0.0] * 5


def test_no_multicast_left_this_host():
    """Last in this file: every node above discovered on loopback only."""
    assert out_mcast_packets() == MULTICAST_BEFORE
