"""The section 5 experiment over ROS 2:
[`run_ros_experiment`][hybridkit_snake.ros.node.run_ros_experiment].

The scenario's optimal controller runs through
[`hybridkit.ros.run_ros`][hybridkit.ros.run.run_ros] (the real-time loop of every robot
run): the yaw joints' velocities to ``[ros] yaw_commands``, Table 1's pitch goals of
each mode to ``pitch_commands``, the head pose from ``head_pose`` (or odometry) and the
obstacle from ``obstacle_pose`` (or the scenario's path). Decisions are taken in the
loop, at the switching instants, from the measured state, as ``simulate`` takes them.
The run's files are a hardware run's: ``trajectory.csv``, ``telemetry.csv``,
``summary.json`` and ``run.mcap`` (wall-clock stamps).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from hybridkit import (
    LiveParameters,
    OdometryPoseSource,
    PoseSource,
    RealTimeRun,
    RealTimeSettings,
    stop_signals_in_force,
)
from hybridkit.errors import HardwareError
from hybridkit.ros import PoseStampedParameters, RosNode, run_ros
from hybridkit_snake.experiment import Experiment, build_experiment
from hybridkit_snake.hardware.run import robot_log
from hybridkit_snake.ros.topics import LiftGoals, snake_topics
from hybridkit_snake.scenario import Scenario


def ros_experiment(
    scenario: Scenario,
    node: RosNode,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> Experiment:
    """The experiment of ``scenario``, its obstacle measured on ``node`` when ``[ros]
    obstacle = "topic"``: then it waits first for the obstacle's first pose (eq. (9)
    and the kernels' warm-up read it), up to ``[ros] start_timeout``.

    Raises:
        HardwareError: if no pose of the obstacle arrives in time, naming the topic.
    """
    ros, hardware = scenario.ros_or_default, scenario.hardware_or_default
    if ros.obstacle == "scripted":
        return build_experiment(scenario)
    obstacle = LiveParameters("obstacle", 2, hardware.max_obstacle_age)
    measured = PoseStampedParameters(node, ros.obstacle_pose, obstacle, ros.frame_id)
    deadline = clock() + ros.start_timeout
    while obstacle.received == 0:
        if clock() > deadline:
            why = f" ({measured.pose.problem})" if measured.pose.problem else ""
            raise HardwareError(
                f"no pose of the obstacle on {ros.obstacle_pose} within "
                f"{ros.start_timeout:g} s{why}: is its motion capture (or the emulator) "
                "running, on this ROS_DOMAIN_ID?"
            )
        sleep(0.01)
    return build_experiment(scenario, obstacle_source=obstacle)


def run_ros_experiment(
    experiment: Experiment,
    node: RosNode,
    duration: float,
    log: Path | None = None,
) -> RealTimeRun:
    """Run ``experiment`` on the robot behind its ``[ros]`` topics for ``duration``
    seconds (see the module docstring).

    Raises:
        HardwareError: (or ``StopRequestedError``) when the run ends early, with the run
            so far in ``error.run``; zero velocities were published by then.
    """
    scenario = experiment.scenario
    hardware, ros = scenario.hardware_or_default, scenario.ros_or_default
    system = experiment.system
    settings = RealTimeSettings(
        duration,
        scenario.controller.switch_period,
        hardware.rate,
        hardware.velocity_limit,
        hardware.max_pose_age,
        angles=(2,),  # theta_h: a tracker measures it in (-pi, pi]
    )
    pose: PoseSource | None = None
    if ros.head == "odometry":
        pose = OdometryPoseSource(experiment.robot.model, experiment.q0[:3])
    sink = robot_log(experiment, log)
    with stop_signals_in_force():  # the log's end is written whatever arrives meanwhile
        try:
            run = run_ros(
                system,
                experiment.scheduler(),
                experiment.initial_mode,
                settings,
                node,
                snake_topics(scenario),
                contact_goals=LiftGoals(scenario.robot.links - 1, hardware.alpha),
                pose_source=pose,
                scene=experiment.scene(),
                channels=experiment.channels(),
                seed=scenario.simulation.seed,
                sink=sink,
                max_state_age=ros.max_joint_state_age,
                start_timeout=ros.start_timeout,
            )
        except HardwareError as error:  # StopRequestedError too: the log says why
            if sink is not None:
                sink.finish(error.reason)
            raise
        if sink is not None:
            sink.finish(run.stopped_by)
    return run
