"""MCAP logs: read back by the mcap reader with every channel and count right; lossless."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
from mcap.reader import make_reader
from models import TRAIN_START, train_system

from hybridkit import (
    DeterminantGuard,
    RandomScheduler,
    SimulationResult,
    SimulationSettings,
    simulate,
)
from hybridkit.errors import ResultFormatError
from hybridkit.mcap_log import TRUNCATED, McapRunWriter


@pytest.fixture(scope="module")
def result(train_model):
    system = train_system(train_model, flow_guards=(DeterminantGuard(1e-6),))
    run = simulate(
        system,
        RandomScheduler(),
        TRAIN_START,
        system.modes.mode(1),
        SimulationSettings(8.0, 0.1, 2.0),
        channels={"distance": lambda q, t: float(np.hypot(q[0], q[1]))},
    )
    # a non-finite value survives too
    run.channels["distance"][3] = np.nan
    run.channels["lateral_slip"][4] = np.inf
    return run


def test_the_mcap_reader_sees_every_channel_and_message(result, tmp_path):
    path = result.to_mcap(tmp_path / "run.mcap")
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        topics = {channel.topic for channel in summary.channels.values()}
        counts = Counter(channel.topic for _, channel, _ in reader.iter_messages())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    samples = result.times.size
    expected = {
        f"/hybridkit/{t}": samples
        for t in ("pose", "joints", "inputs", "mode", "det", "margins", "channels")
    }
    expected["/hybridkit/decisions"] = len(result.decisions)
    assert topics == set(expected)
    assert dict(counts) == expected
    assert summary.statistics.message_count == sum(expected.values())
    assert json.loads(metadata["hybridkit.run"]["w_names"]) == ["x", "y", "theta"]
    assert metadata["hybridkit.end"]["stopped_by"] == ""
    with path.open("rb") as stream:
        pose = next(m for _, c, m in make_reader(stream).iter_messages(topics=["/hybridkit/pose"]))
    assert json.loads(pose.data) == {"t": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0}
    assert pose.log_time == 0


def test_the_round_trip_is_lossless(result, tmp_path):
    back = SimulationResult.from_mcap(result.to_mcap(tmp_path / "run.mcap"))
    assert back.equals(result)
    assert np.isnan(back.channels["distance"][3])
    assert np.isinf(back.channels["lateral_slip"][4])


def test_a_log_cut_short_keeps_every_sample_written(result, tmp_path):
    path = tmp_path / "crash.mcap"
    writer = McapRunWriter(
        path, result.w_names, result.phi_names, list(result.guard_margins), list(result.channels), 0
    )
    for j in range(5):
        writer.sample_of(result, j)
    writer.stream.close()  # the process dies: no summary, no footer
    back = SimulationResult.from_mcap(path)
    assert back.times.size == 5
    np.testing.assert_array_equal(back.q, result.q[:5])
    assert back.stopped_by == TRUNCATED


def test_other_files_are_refused(tmp_path):
    path = tmp_path / "noise.mcap"
    path.write_bytes(b"not an mcap file at all")
    with pytest.raises(ResultFormatError, match=r"not a hybridkit log|cannot be read"):
        SimulationResult.from_mcap(path)
