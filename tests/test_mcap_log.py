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
from hybridkit.records.mcap_log import TRUNCATED, McapRunWriter, write_indexed, write_mcap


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


def read_or_refusal(path):
    """The log at ``path`` and "", or None and the ResultFormatError's message."""
    try:
        return SimulationResult.from_mcap(path), ""
    except ResultFormatError as error:
        return None, str(error)


def streamed(result, path):
    """``result`` written as a robot's run writes it: unchunked, sample by sample."""
    return write_mcap(result, path, indexed=False)


def test_a_finished_log_is_chunked_indexed_and_seeks_by_time(result, tmp_path):
    path = result.to_mcap(tmp_path / "run.mcap")
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        window = [
            json.loads(m.data)["t"]
            for _, _, m in reader.iter_messages(
                topics=["/hybridkit/mode"], starting_at=2_000_000_000, ending_before=4_000_000_000
            )
        ]
    assert summary.chunk_indexes
    assert {index.compression for index in summary.chunk_indexes} == {"zstd"}
    np.testing.assert_array_equal(
        window, result.times[(result.times >= 2.0) & (result.times < 4.0)]
    )
    # the same records as the streamed form, in the same order
    with streamed(result, tmp_path / "streamed.mcap").open("rb") as stream:
        before = [
            (c.topic, m.log_time, m.data)
            for _, c, m in make_reader(stream).iter_messages(log_time_order=False)
        ]
    with path.open("rb") as stream:
        after = [
            (c.topic, m.log_time, m.data)
            for _, c, m in make_reader(stream).iter_messages(log_time_order=False)
        ]
    assert before == after
    # written chunked at once, it is byte for byte the streamed file rewritten indexed,
    # which copies each channel once (not again from the streamed file's summary)
    rewritten = streamed(result, tmp_path / "rewritten.mcap")
    write_indexed(rewritten)
    assert path.read_bytes() == rewritten.read_bytes()
    topics = [channel.topic for channel in summary.channels.values()]
    assert len(topics) == len(set(topics)) == 8


def test_a_log_cut_at_any_byte_reads_up_to_its_last_whole_sample_or_is_refused(result, tmp_path):
    whole = streamed(result, tmp_path / "run.mcap").read_bytes()
    first_sample = whole.index(b'{"t": 0.0')
    cut = tmp_path / "cut.mcap"
    read = 0
    for end in range(0, len(whole), 97):  # a prime: every offset within a record, in turn
        cut.write_bytes(whole[:end])
        back, refusal = read_or_refusal(cut)
        if back is None:  # cut before the run's metadata was whole: not a log yet
            assert str(cut) in refusal
            assert end < first_sample
            continue
        read += 1
        count = back.times.size
        if back.stopped_by != TRUNCATED:  # cut after the end record: every sample is there
            assert count == result.times.size
            assert back.stopped_by == result.stopped_by
        np.testing.assert_array_equal(back.q, result.q[:count])  # whole samples, exact
        np.testing.assert_array_equal(back.times, result.times[:count])
    assert read > 0


def test_a_chunked_log_cut_short_reads_up_to_its_last_whole_chunk(result, tmp_path, monkeypatch):
    monkeypatch.setattr("hybridkit.records.mcap_log.CHUNK_BYTES", 2048)  # several chunks
    whole = result.to_mcap(tmp_path / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    counts = set()
    for end in range(0, len(whole), 211):
        cut.write_bytes(whole[:end])
        back, refusal = read_or_refusal(cut)
        if back is None:
            assert str(cut) in refusal
            continue
        counts.add(back.times.size)
        np.testing.assert_array_equal(back.q, result.q[: back.times.size])
    assert len(counts) > 3  # each whole chunk adds samples


def test_a_changed_digit_garbage_and_bad_metadata_are_refused_by_name(result, tmp_path):
    path = streamed(result, tmp_path / "run.mcap")
    whole = path.read_bytes()
    joints = json.dumps(
        {"t": 0.0, **dict(zip(result.phi_names, result.q[0, 3:].tolist(), strict=True))}
    )
    last = max(i for i, c in enumerate(joints) if c in "23456789")  # phi_4's, at t = 0
    digit = whole.index(joints.encode()) + last
    changed = bytearray(whole)
    changed[digit] = ord("1") if changed[digit] != ord("1") else ord("2")
    tampered = tmp_path / "tampered.mcap"
    tampered.write_bytes(bytes(changed))
    with pytest.raises(ResultFormatError, match=r"tampered.mcap: its data CRC .* changed after"):
        SimulationResult.from_mcap(tampered)
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(whole[:200] + bytes(range(256)) * 8 + whole[200:])
    with pytest.raises(ResultFormatError, match=r"garbage\.mcap"):
        SimulationResult.from_mcap(garbage)
    bad = tmp_path / "bad-metadata.mcap"
    names = json.dumps(list(result.w_names)).encode()
    bad.write_bytes(whole.replace(names, b"[" + b" " * (len(names) - 1), 1))
    with pytest.raises(ResultFormatError, match=r"bad-metadata\.mcap"):
        SimulationResult.from_mcap(bad)


def test_a_changed_byte_in_a_chunk_is_refused_by_name(result, tmp_path):
    whole = result.to_mcap(tmp_path / "run.mcap").read_bytes()
    refusals = set()
    for offset in range(100, len(whole) - 100, max(1, len(whole) // 40)):
        changed = bytearray(whole)
        changed[offset] ^= 0x5A
        tampered = tmp_path / "tampered.mcap"
        tampered.write_bytes(bytes(changed))
        back, refusal = read_or_refusal(tampered)
        if back is None:
            assert str(tampered) in refusal
            refusals.add(refusal.split(":")[1].strip()[:20])
        else:  # a byte the reader does not check (an index, padding): the samples are whole
            np.testing.assert_array_equal(back.q, result.q[: back.times.size])
    assert refusals


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"radius": 0.0}, "radius must be > 0, got 0.0"),
        ({"radius": float("nan")}, "radius must be finite"),
        ({"height": -0.1}, "height must be > 0"),
        ({"x_channel": ""}, "Disc x_channel must be a non-empty string"),
        ({"rgba": (1.0, 0.0, 0.0)}, r"Disc rgba must be 4 numbers in \[0, 1\]"),
        ({"rgba": (1.0, 0.0, 0.0, 2.0)}, r"Disc rgba must be 4 numbers in \[0, 1\]"),
    ],
)
def test_a_disc_refuses_a_size_or_colour_it_cannot_draw(changes, message):
    from hybridkit import Disc
    from hybridkit.errors import HybridkitError

    arguments = {"name": "obstacle", "x_channel": "x_ob", "y_channel": "y_ob", "radius": 0.03}
    with pytest.raises(HybridkitError, match=message):
        Disc(**{**arguments, **changes})
    assert Disc(**arguments).radius == 0.03
