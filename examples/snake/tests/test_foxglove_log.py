"""run.mcap as Foxglove reads it: its schema names, a chunk index that seeks by time, and
a transform chain, wheel colours and obstacle that agree with trajectory.csv."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hybridkit_snake import build_experiment, load_scenario
from hybridkit_snake.cli import bundled_scenario, main
from mcap.reader import make_reader

from hybridkit import CompilationCache, SimulationResult
from hybridkit.records.mcap_log import plain_field, plain_fields

DURATION = 6.0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """``simulate paper`` with random switching (modes change, wheels lift) for 6 s."""
    out = tmp_path_factory.mktemp("foxglove")
    arguments = ["-q", "simulate", "paper", "--strategy", "random", "--duration", str(DURATION)]
    assert main([*arguments, "--out", str(out)]) == 0
    scenario = load_scenario(bundled_scenario("paper")).with_overrides(duration=DURATION)
    experiment = build_experiment(scenario, CompilationCache(None))
    return out, experiment, SimulationResult.load_csv(out / "trajectory.csv")


def messages(path, topic, **window):
    with path.open("rb") as stream:
        reader = make_reader(stream)
        return [
            (message.log_time, json.loads(message.data))
            for _, _, message in reader.iter_messages(topics=[topic], **window)
        ]


def yaw_of(rotation):
    assert rotation["x"] == rotation["y"] == 0.0  # planar: about z only
    return 2.0 * math.atan2(rotation["z"], rotation["w"])


def test_the_log_uses_foxglove_schemas_and_its_index_seeks_by_time(run):
    out, _, result = run
    with (out / "run.mcap").open("rb") as stream:
        summary = make_reader(stream).get_summary()
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/hybridkit/head"] == "foxglove.PoseInFrame"
    assert schemas["/hybridkit/bodies"] == schemas["/hybridkit/discs"] == "foxglove.SceneUpdate"
    assert all(
        summary.schemas[c.schema_id].encoding == "jsonschema" for c in summary.channels.values()
    )
    assert summary.chunk_indexes  # chunked and indexed
    assert all(index.message_index_offsets for index in summary.chunk_indexes)
    # an indexed read of [2 s, 3 s) returns exactly the samples of that window
    window = messages(
        out / "run.mcap", "/hybridkit/pose", starting_at=2_000_000_000, ending_before=3_000_000_000
    )
    inside = result.times[(result.times >= 2.0 - 1e-9) & (result.times < 3.0 - 1e-9)]
    np.testing.assert_array_equal([m["t"] for _, m in window], inside)
    assert [stamp for stamp, _ in window] == [round(t * 1e9) for t in inside]
    with (out / "run.mcap").open("rb") as stream:
        clock = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}["hybridkit.clock"]
    assert clock == {"clock": "simulation", "origin_ns": "0"}


def test_the_transform_chain_puts_the_tail_where_trajectory_csv_does(run):
    out, experiment, result = run
    robot = experiment.robot
    n = robot.n_links
    transforms = messages(out / "run.mcap", "/tf")
    heads = messages(out / "run.mcap", "/hybridkit/head")
    assert len(transforms) == len(heads) == result.times.size  # 10 Hz samples, 20 Hz cap
    for (stamp, message), (_, head), t, q in zip(
        transforms, heads, result.times, result.q, strict=True
    ):
        assert stamp == round(t * 1e9)
        frames = {f["child_frame_id"]: f for f in message["transforms"]}
        world_head = frames["head"]
        assert world_head["parent_frame_id"] == "world"
        link = frames[f"link_{n}"]
        assert link["parent_frame_id"] == "head"
        # world -> head -> link n, then the link's length along its x axis: the tail
        hx, hy = world_head["translation"]["x"], world_head["translation"]["y"]
        heading = yaw_of(world_head["rotation"])
        lx, ly = link["translation"]["x"], link["translation"]["y"]
        yaw = heading + yaw_of(link["rotation"])
        origin = np.array(
            [
                hx + math.cos(heading) * lx - math.sin(heading) * ly,
                hy + math.sin(heading) * lx + math.cos(heading) * ly,
            ]
        )
        tail = origin + robot.geometry.link_length * np.array([math.cos(yaw), math.sin(yaw)])
        np.testing.assert_allclose(tail, robot.joint_positions(q)[-1], atol=1e-12)
        np.testing.assert_allclose([hx, hy, heading], q[:3], atol=1e-12)
        pose = head["pose"]
        assert head["frame_id"] == "world"
        np.testing.assert_allclose(
            [pose["position"]["x"], pose["position"]["y"], yaw_of(pose["orientation"])],
            q[:3],
            atol=1e-12,
        )


def test_wheels_are_drawn_touching_exactly_where_their_link_is_grounded(run):
    out, experiment, result = run
    robot = experiment.robot
    updates = messages(out / "run.mcap", "/hybridkit/bodies")
    switches = np.flatnonzero(np.diff(result.modes)) + 1
    assert switches.size >= 2  # random switching: the colours change
    stamps = [stamp for stamp, _ in updates]
    for j in switches:  # the bodies are sent again at every change of mode
        assert round(result.times[j] * 1e9) in stamps
    assert np.diff(stamps).max() <= 1_000_000_000 + 1  # and at least once a second
    for stamp, update in updates:
        j = int(np.flatnonzero(np.round(result.times * 1e9) == stamp)[0])
        grounded = robot.grounded_links(robot.modes.mode(int(result.modes[j])))
        entities = {e["id"]: e for e in update["entities"]}
        assert set(entities) == set(robot.model.collision_body_names)
        for link in range(2, robot.n_links + 1):
            for side in ("left", "right"):
                wheel = entities[f"wheel_{link}_{side}"]
                assert wheel["frame_id"] == wheel["id"]
                assert wheel["frame_locked"]
                contact = {kv["key"]: kv["value"] for kv in wheel["metadata"]}["contact"]
                assert contact == ("touching" if link in grounded else "lifted")
                green = wheel["cubes"][0]["color"]["g"]
                assert (green == 0.7) == (link in grounded)
                size = wheel["cubes"][0]["size"]
                assert size["x"] == pytest.approx(robot.geometry.wheel_diameter, abs=1e-15)
                assert size["y"] == pytest.approx(robot.geometry.wheel_width, abs=1e-15)


def test_the_obstacle_is_drawn_at_its_recorded_centre(run):
    out, experiment, result = run
    discs = messages(out / "run.mcap", "/hybridkit/discs")
    assert len(discs) == result.times.size
    for (_, update), x, y in zip(
        discs, result.channels["x_ob"], result.channels["y_ob"], strict=True
    ):
        (obstacle,) = update["entities"]
        (cylinder,) = obstacle["cylinders"]
        assert obstacle["frame_id"] == "world"
        assert not obstacle["frame_locked"]
        assert [cylinder["pose"]["position"][k] for k in "xy"] == [x, y]
        assert cylinder["size"]["x"] == 2 * experiment.obstacle.radius


def test_the_log_reads_back_as_the_csv_with_plain_margin_fields(run):
    out, _, from_csv = run
    log = SimulationResult.from_mcap(out / "run.mcap")
    np.testing.assert_array_equal(log.q, from_csv.q)
    for name, values in from_csv.guard_margins.items():
        np.testing.assert_array_equal(log.guard_margins[name], values)
    margin = messages(out / "run.mcap", "/hybridkit/margins")[0][1]
    assert set(margin) == {"t", *plain_fields(list(from_csv.guard_margins))}
    assert plain_field("eq. (12) det(A~^T A~) > c_s") == "eq_12_det_a_t_a_c_s"
    assert plain_fields(["a b", "a-b", "A.B"]) == ["a_b", "a_b_2", "a_b_3"]
