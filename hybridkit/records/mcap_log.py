"""Runs as MCAP files, the log format robotics tools open (Foxglove, beside rosbag2).

One JSON-schema channel per quantity, one message per sample at its time
(``log_time`` in nanoseconds; the exact time ``t`` [s] is in the message too):

| topic | message |
| --- | --- |
| ``/hybridkit/pose`` | ``t`` and the controlled coordinates ``w`` by name |
| ``/hybridkit/joints`` | ``t`` and the actuated coordinates ``phi`` by name |
| ``/hybridkit/inputs`` | ``t`` and ``u`` (one entry per actuated coordinate) |
| ``/hybridkit/mode`` | ``t`` and the mode number in force |
| ``/hybridkit/det`` | ``t``, ``det(A~^T A~)``, ``sigma_min`` and the cost ``V`` |
| ``/hybridkit/margins`` | ``t``, each flow guard's margin by [`plain_field`][plain_field] name |
| ``/hybridkit/channels`` | ``t`` and every extra channel by name (the obstacle, ...) |
| ``/hybridkit/decisions`` | one [`DecisionRecord`][DecisionRecord] per switch |

With a [`RobotScene`][hybridkit.records.scene.RobotScene], what Foxglove's 3D panel
draws, in Foxglove's own schemas ([`foxglove`][hybridkit.records.foxglove]), at most
``scene.rate`` times a second:

| topic | message |
| --- | --- |
| ``/tf`` | ``foxglove.FrameTransforms``: ``world`` -> base -> each body |
| ``/hybridkit/head`` | ``foxglove.PoseInFrame``: the base frame in ``world`` |
| ``/hybridkit/bodies`` | ``foxglove.SceneUpdate``: bodies by contact (at a switch, each second) |
| ``/hybridkit/discs`` | ``foxglove.SceneUpdate``: the scene's discs (the obstacle) |

Times: a simulation's log times start at 0 (metadata ``hybridkit.clock`` says
``"simulation"``); a run on a robot (``clock="wall"``) is stamped with wall-clock
nanoseconds since the Unix epoch, the run's ``t = 0`` read at its first sample, so that
it lines up with a camera or a rosbag (``hybridkit.clock`` gives the origin).

A metadata record ``hybridkit.run`` holds the coordinate, guard and channel names and
the seed; ``hybridkit.end`` holds ``stopped_by`` and is written when the run ends.
Floats keep every bit (JSON numbers are printed with ``repr``); a non-finite one is
written as ``{"$float": "NaN"}`` (or ``"Infinity"``, ``"-Infinity"``), which JSON has
no number for.

[`McapRunWriter`][hybridkit.records.mcap_log.McapRunWriter] writes as a run goes,
unchunked and flushed after every sample, so a process that dies keeps every sample
written before; [`read_mcap`][hybridkit.records.mcap_log.read_mcap] reads such a file
too (then ``stopped_by`` says the log ended early). When the run ends,
[`McapRunWriter.finish`][hybridkit.records.mcap_log.McapRunWriter.finish] rewrites the
file chunked (zstd) and indexed, so that readers seek by time and topic, and replaces
the streamed file with it atomically. A finished run
([`write_mcap`][hybridkit.records.mcap_log.write_mcap]) is written chunked and indexed
at once (``chunked=True``): the same bytes, without streaming and rewriting them.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from hybridkit.errors import ParameterError, ResultFormatError
from hybridkit.records import foxglove
from hybridkit.records.decision_record import DecisionRecord

if TYPE_CHECKING:
    from hybridkit.records.result import SimulationResult
    from hybridkit.records.scene import RobotScene

PREFIX = "/hybridkit/"
SAMPLE_TOPICS = ("pose", "joints", "inputs", "mode", "det", "margins", "channels")
DECISIONS = "decisions"
FORMAT = "hybridkit-mcap 2"
READABLE_FORMATS = ("hybridkit-mcap 1", FORMAT)
"""Format 1 (before 0.x's Foxglove topics) keyed the margins by the guards' names."""
TRANSFORMS, HEAD = "/tf", PREFIX + "head"
BODIES, DISCS = PREFIX + "bodies", PREFIX + "discs"
BODIES_EVERY_S = 1.0
"""The bodies are sent when the mode changes and at least this often [s]."""
CLOCKS = ("simulation", "wall")
CHUNK_BYTES = 1 << 18
TRUNCATED = "the log ended before the run did (no hybridkit.end record): the process died?"

MAX_RECORD_BYTES = 1 << 28
"""The longest record read (256 MiB): a damaged length field is refused, not allocated."""

_NON_FINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}

_STRICT_JSON = json.JSONEncoder(allow_nan=False)
"""``json.dumps(..., allow_nan=False)``'s encoder, made once (``dumps`` with an argument
builds a new one at every call): the same bytes."""


def _encode(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``{"$float": ...}``."""
    if isinstance(value, float) and not math.isfinite(value):
        return {
            "$float": "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
        }
    if isinstance(value, Mapping):
        return {str(k): _encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    if isinstance(value, np.generic):
        return _encode(value.item())
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"$float"}:
            return _NON_FINITE[value["$float"]]
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    return value


def plain_field(name: str) -> str:
    """A guard's name as a plain field name: lower case, every run of other characters
    one underscore (``"eq. (12) det(A~^T A~) > c_s"`` -> ``"eq_12_det_a_t_a_c_s"``)."""
    return re.sub(r"[^0-9a-z]+", "_", name.lower()).strip("_") or "guard"


def plain_fields(names: Sequence[str]) -> list[str]:
    """[`plain_field`][hybridkit.records.mcap_log.plain_field] of each name, a number
    appended where two would coincide."""
    fields: list[str] = []
    for name in names:
        field, count = plain_field(name), 2
        while field in fields:
            field, count = f"{plain_field(name)}_{count}", count + 1
        fields.append(field)
    return fields


def _number_schema(names: Sequence[str]) -> dict[str, Any]:
    number = {"oneOf": [{"type": "number"}, {"type": "object"}]}
    return {
        "type": "object",
        "properties": {"t": {"type": "number"}, **dict.fromkeys(names, number)},
    }


class McapRunWriter:
    """Writes a run to an MCAP file as it goes (see the module doc).

    Args:
        path: The file to write.
        w_names: The controlled coordinates' names.
        phi_names: The actuated coordinates' names.
        guard_names: The flow guards whose margins each sample carries.
        channel_names: The extra channels each sample carries.
        seed: The run's seed.
        scene: What Foxglove draws of the robot (``/tf``, the head, the bodies), or None.
        clock: ``"simulation"`` (log times from 0) or ``"wall"`` (wall-clock
            nanoseconds, the origin read at the first sample).
        chunked: Write chunked and indexed at once, flushing nothing until
            [`finish`][hybridkit.records.mcap_log.McapRunWriter.finish] (a finished
            run's file: the same bytes as the streamed file rewritten indexed), instead
            of streaming each sample to disk as a robot's run does.
    """

    def __init__(
        self,
        path: Path | str,
        w_names: Sequence[str],
        phi_names: Sequence[str],
        guard_names: Sequence[str],
        channel_names: Sequence[str],
        seed: int,
        *,
        scene: RobotScene | None = None,
        clock: str = "simulation",
        chunked: bool = False,
    ) -> None:
        from mcap.writer import Writer

        if clock not in CLOCKS:
            raise ParameterError(f"clock must be one of {CLOCKS}, got {clock!r}")
        self.scene, self.clock = scene, clock
        self.origin_ns: int | None = 0 if clock == "simulation" else None
        self.next_scene_t = self.next_bodies_t = -math.inf
        self.drawn_mode: int | None = None
        self.path = Path(path)
        self.stream: IO[bytes] = self.path.open("wb")
        self.chunked = chunked
        if chunked:  # as write_indexed writes
            self.writer = Writer(self.stream, chunk_size=CHUNK_BYTES, enable_data_crcs=True)
        else:
            self.writer = Writer(self.stream, use_chunking=False, enable_data_crcs=True)
        self.writer.start(profile="", library=FORMAT)
        self.channels: dict[str, int] = {}
        schemas = {
            "pose": _number_schema(w_names),
            "joints": _number_schema(phi_names),
            "inputs": _number_schema([f"u_{i + 1}" for i in range(len(phi_names))]),
            "mode": {
                "type": "object",
                "properties": {"t": {"type": "number"}, "mode": {"type": "integer"}},
            },
            "det": _number_schema(["det", "sigma_min", "V"]),
            "margins": _number_schema(plain_fields(guard_names)),
            "channels": _number_schema(channel_names),
            DECISIONS: {"type": "object", "properties": {"time": {"type": "number"}}},
        }
        for topic, schema in schemas.items():
            self._register(PREFIX + topic, f"hybridkit.{topic}", schema)
        if scene is not None:
            self._register(TRANSFORMS, foxglove.FRAME_TRANSFORMS)
            self._register(HEAD, foxglove.POSE_IN_FRAME)
            self._register(BODIES, foxglove.SCENE_UPDATE)
            if scene.discs:
                self._register(DISCS, foxglove.SCENE_UPDATE)
        self.w_names, self.phi_names = tuple(w_names), tuple(phi_names)
        self.guard_fields = dict(zip(guard_names, plain_fields(guard_names), strict=True))
        self.writer.add_metadata(
            "hybridkit.run",
            {
                "format": FORMAT,
                "w_names": json.dumps(list(w_names)),
                "phi_names": json.dumps(list(phi_names)),
                "guard_names": json.dumps(list(guard_names)),
                "guard_fields": json.dumps(plain_fields(guard_names)),
                "channel_names": json.dumps(list(channel_names)),
                "seed": str(int(seed)),
            },
        )
        if clock == "simulation":
            self.writer.add_metadata("hybridkit.clock", {"clock": clock, "origin_ns": "0"})
        self._flush()
        self.finished = False

    def _flush(self) -> None:
        if not self.chunked:  # a chunked file is whole only once finished
            self.stream.flush()

    def _register(self, topic: str, name: str, schema: dict[str, Any] | None = None) -> None:
        schema_id = self.writer.register_schema(
            name=name,
            encoding="jsonschema",
            data=json.dumps(foxglove.SCHEMAS[name] if schema is None else schema).encode(),
        )
        self.channels[topic] = self.writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id
        )

    def _stamp(self, t: float) -> int:
        """The log time [ns] of run time ``t`` [s] (see the module doc)."""
        if self.origin_ns is None:  # a robot's run: its t = 0 on the wall clock
            self.origin_ns = time.time_ns() - round(t * 1e9)
            self.writer.add_metadata(
                "hybridkit.clock", {"clock": self.clock, "origin_ns": str(self.origin_ns)}
            )
        return max(0, self.origin_ns + round(t * 1e9))

    def _write(self, topic: str, t: float, message: Mapping[str, Any]) -> None:
        self._add(PREFIX + topic, self._stamp(t), _encode(message))

    def _write_numbers(self, topic: str, t: float, numbers: dict[str, float]) -> None:
        """A sample topic's flat message of Python numbers: encoded as ``_write``
        encodes it, without walking it where every number is finite."""
        finite = all(map(math.isfinite, numbers.values()))
        self._add(PREFIX + topic, self._stamp(t), numbers if finite else _encode(numbers))

    def _add(self, channel: str, stamp: int, message: Mapping[str, Any]) -> None:
        self.writer.add_message(
            channel_id=self.channels[channel],
            log_time=stamp,
            publish_time=stamp,
            data=_STRICT_JSON.encode(message).encode(),
        )

    def _write_scene(
        self, t: float, q: np.ndarray, mode: int, channels: Mapping[str, float]
    ) -> None:
        scene = self.scene
        if scene is None or t < self.next_scene_t or not np.all(np.isfinite(q)):
            return  # a non-finite state is in the samples (encoded); Foxglove draws none
        self.next_scene_t = t + 1.0 / scene.rate
        stamp = self._stamp(t)
        messages = [(TRANSFORMS, scene.transforms(stamp, q)), (HEAD, scene.head_pose(stamp, q))]
        if mode != self.drawn_mode or t >= self.next_bodies_t:
            self.drawn_mode, self.next_bodies_t = mode, t + BODIES_EVERY_S
            messages.append((BODIES, scene.bodies(stamp, q, mode)))
        if scene.discs:
            messages.append((DISCS, scene.discs_at(stamp, channels)))
        for topic, message in messages:
            self._add(topic, stamp, message)

    def sample(
        self,
        t: float,
        q: np.ndarray,
        u: np.ndarray,
        mode: int,
        det: float,
        sigma_min: float,
        cost: float,
        margins: Mapping[str, float],
        channels: Mapping[str, float],
    ) -> None:
        """One sample on every sample topic, then flush."""
        n_w = len(self.w_names)
        values = [float(x) for x in q]
        t = float(t)
        self._write_numbers(
            "pose", t, {"t": t, **dict(zip(self.w_names, values[:n_w], strict=True))}
        )
        self._write_numbers(
            "joints", t, {"t": t, **dict(zip(self.phi_names, values[n_w:], strict=True))}
        )
        self._write_numbers(
            "inputs", t, {"t": t, **{f"u_{i + 1}": float(x) for i, x in enumerate(u)}}
        )
        self._write_numbers("mode", t, {"t": t, "mode": int(mode)})
        self._write_numbers(
            "det", t, {"t": t, "det": float(det), "sigma_min": float(sigma_min), "V": float(cost)}
        )
        fields = self.guard_fields
        self._write_numbers(
            "margins", t, {"t": t, **{fields[k]: float(v) for k, v in margins.items()}}
        )
        self._write_numbers("channels", t, {"t": t, **{k: float(v) for k, v in channels.items()}})
        self._write_scene(t, np.asarray(q, dtype=float), int(mode), channels)
        self._flush()

    def sample_of(self, result: SimulationResult, j: int) -> None:
        """Sample ``j`` of a recorded ``result``, as
        [`sample`][hybridkit.records.mcap_log.McapRunWriter.sample]."""
        self.sample(
            float(result.times[j]),
            result.q[j],
            result.u[j],
            int(result.modes[j]),
            float(result.det[j]),
            float(result.sigma_min[j]),
            float(result.cost[j]),
            {name: float(values[j]) for name, values in result.guard_margins.items()},
            {name: float(values[j]) for name, values in result.channels.items()},
        )

    def decision(self, record: DecisionRecord) -> None:
        """One decision record, then flush."""
        self._write(DECISIONS, record.time, record.to_json())
        self._flush()

    def finish(self, stopped_by: str, indexed: bool = True) -> None:
        """Write ``stopped_by`` and the summary, close the file and (with ``indexed``,
        when it was streamed) rewrite it chunked and indexed
        ([`write_indexed`][hybridkit.records.mcap_log.write_indexed])."""
        if self.finished:
            return
        self.writer.add_metadata("hybridkit.end", {"stopped_by": stopped_by})
        self.writer.finish()  # type: ignore[no-untyped-call]
        self.stream.close()
        self.finished = True
        if indexed and not self.chunked:
            write_indexed(self.path)


def write_indexed(path: Path) -> None:
    """Rewrite the MCAP file ``path`` chunked (zstd), with its chunk, message and
    summary indexes, record for record, and put it in place of the original atomically
    (a crash meanwhile leaves the original)."""
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer

    temporary = path.with_name(f".{path.name}.{os.getpid()}.indexing")
    try:
        with path.open("rb") as source, temporary.open("wb") as target:
            writer = Writer(target, chunk_size=CHUNK_BYTES, enable_data_crcs=True)
            schemas: dict[int, int] = {}
            channels: dict[int, int] = {}
            for record in StreamReader(source, record_size_limit=MAX_RECORD_BYTES).records:
                # a schema or channel seen before is the summary section's repeat of it
                if isinstance(record, Schema) and record.id not in schemas:
                    schemas[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data
                    )
                elif isinstance(record, Channel) and record.id not in channels:
                    channels[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schemas.get(record.schema_id, 0),
                        dict(record.metadata),
                    )
                elif isinstance(record, Message):
                    writer.add_message(
                        channels[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Header):
                    writer.start(record.profile, record.library)
            writer.finish()  # type: ignore[no-untyped-call]
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_mcap(
    result: SimulationResult,
    path: Path | str,
    scene: RobotScene | None = None,
    indexed: bool = True,
) -> Path:
    """Write a finished ``result`` to ``path`` (see the module doc), with Foxglove's
    view of it when ``scene`` is given; chunked and indexed, or with ``indexed=False``
    as a robot's run streams it."""
    writer = McapRunWriter(
        path,
        result.w_names,
        result.phi_names,
        list(result.guard_margins),
        list(result.channels),
        result.seed,
        scene=scene,
        chunked=indexed,
    )
    decisions = sorted(result.decisions, key=lambda d: d.time)
    next_decision = 0
    for j, t in enumerate(result.times):
        while next_decision < len(decisions) and decisions[next_decision].time <= t:
            writer.decision(decisions[next_decision])
            next_decision += 1
        writer.sample_of(result, j)
    for record in decisions[next_decision:]:
        writer.decision(record)
    writer.finish(result.stopped_by, indexed)
    return writer.path


def _decompression_errors() -> tuple[type[Exception], ...]:
    """What the chunk decompressors raise for damaged data (zstd; lz4 raises
    RuntimeError)."""
    import zstandard

    return (zstandard.ZstdError, RuntimeError)


def _records(
    path: Path,
) -> tuple[dict[str, dict[str, str]], list[tuple[str, dict[str, Any]]], bool]:
    """Metadata by name, ``(topic, message)`` in file order, and whether the file ended
    properly; a file cut short is read up to its last whole record.

    Raises:
        ResultFormatError: for a file whose data CRC does not match (changed after it was
            written), that is not MCAP, or whose records cannot be decoded.
    """
    from mcap.exceptions import EndOfFile, InvalidMagic, McapError
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import CRCValidationError, StreamReader

    damaged: tuple[type[Exception], ...] = (
        McapError,
        ValueError,
        RecursionError,
        *_decompression_errors(),
    )
    metadata: dict[str, dict[str, str]] = {}
    messages: list[tuple[str, dict[str, Any]]] = []
    topics: dict[int, str] = {}
    complete = True
    with path.open("rb") as stream:
        reader = StreamReader(
            stream, skip_magic=False, validate_crcs=True, record_size_limit=MAX_RECORD_BYTES
        )
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    if record.channel_id not in topics:
                        raise ResultFormatError(
                            f"{path}: a message on channel {record.channel_id}, which was "
                            "never declared: not a hybridkit log"
                        )
                    messages.append((topics[record.channel_id], _decode(json.loads(record.data))))
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
        except CRCValidationError as error:
            raise ResultFormatError(
                f"{path}: its data CRC is {error.actual:#010x} where the file says "
                f"{error.expected:#010x}: it was changed after it was written"
            ) from None
        except InvalidMagic as error:
            raise ResultFormatError(f"{path}: cannot be read as MCAP: {error}") from None
        except (EndOfFile, struct.error):
            complete = False  # cut short: everything up to the last whole record is kept
        except damaged as error:  # garbage, bad JSON, a damaged chunk
            raise ResultFormatError(
                f"{path}: damaged at byte {stream.tell()}: {type(error).__name__}: {error}"
            ) from None
    return metadata, messages, complete


def read_mcap(path: Path | str) -> dict[str, Any]:
    """The fields of the [`SimulationResult`][hybridkit.records.result.SimulationResult]
    written to ``path``, by name
    ([`from_mcap`][hybridkit.records.result.SimulationResult.from_mcap] builds the
    result).

    Raises:
        ResultFormatError: for a file that is not a hybridkit MCAP log.
    """

    path = Path(path)
    try:
        metadata, messages, complete = _records(path)
    except ResultFormatError:
        raise
    except (OSError, ValueError) as error:
        raise ResultFormatError(f"{path}: cannot be read as MCAP: {error}") from error
    try:
        return _result_of(path, metadata, messages, complete)
    except ResultFormatError:
        raise
    except (KeyError, ValueError, TypeError, AttributeError) as error:
        raise ResultFormatError(
            f"{path}: its hybridkit records do not decode ({type(error).__name__}: {error}): "
            "damaged or not written by hybridkit"
        ) from None


def _result_of(
    path: Path,
    metadata: dict[str, dict[str, str]],
    messages: list[tuple[str, dict[str, Any]]],
    complete: bool,
) -> dict[str, Any]:
    run = metadata.get("hybridkit.run")
    if run is None or run.get("format") not in READABLE_FORMATS:
        raise ResultFormatError(
            f"{path}: no hybridkit.run metadata of {FORMAT!r}: not a hybridkit log"
        )
    w_names = tuple(json.loads(run["w_names"]))
    phi_names = tuple(json.loads(run["phi_names"]))
    guards = list(json.loads(run["guard_names"]))
    fields = list(json.loads(run["guard_fields"])) if "guard_fields" in run else guards
    channels = list(json.loads(run["channel_names"]))
    by_topic: dict[str, list[dict[str, Any]]] = {topic: [] for topic in (*SAMPLE_TOPICS, DECISIONS)}
    for topic, message in messages:
        by_topic.setdefault(topic.removeprefix(PREFIX), []).append(message)
    count = min(len(by_topic[topic]) for topic in SAMPLE_TOPICS)  # whole samples only
    rows = {topic: by_topic[topic][:count] for topic in SAMPLE_TOPICS}
    for message in rows["channels"]:  # a robot's telemetry names appear as they come
        channels.extend(k for k in message if k != "t" and k not in channels)
    q = np.array(
        [
            [m[n] for n in w_names] + [j[n] for n in phi_names]
            for m, j in zip(rows["pose"], rows["joints"], strict=True)
        ],
        dtype=float,
    ).reshape(count, len(w_names) + len(phi_names))
    u = np.array(
        [[m[f"u_{i + 1}"] for i in range(len(phi_names))] for m in rows["inputs"]], dtype=float
    ).reshape(count, len(phi_names))
    stopped_by = (
        metadata["hybridkit.end"]["stopped_by"] if "hybridkit.end" in metadata else TRUNCATED
    )
    if not complete and "hybridkit.end" not in metadata:
        stopped_by = TRUNCATED
    return {
        "w_names": w_names,
        "phi_names": phi_names,
        "times": np.array([m["t"] for m in rows["pose"]], dtype=float),
        "q": q,
        "u": u,
        "modes": np.array([m["mode"] for m in rows["mode"]], dtype=int),
        "det": np.array([m["det"] for m in rows["det"]], dtype=float),
        "sigma_min": np.array([m["sigma_min"] for m in rows["det"]], dtype=float),
        "cost": np.array([m["V"] for m in rows["det"]], dtype=float),
        "guard_margins": {
            g: np.array([m[f] for m in rows["margins"]], dtype=float)
            for g, f in zip(guards, fields, strict=True)
        },
        "channels": {
            c: np.array([m.get(c, math.nan) for m in rows["channels"]], dtype=float)
            for c in channels
        },
        "decisions": tuple(DecisionRecord.from_json(m) for m in by_topic[DECISIONS]),
        "seed": int(run["seed"]),
        "stopped_by": stopped_by,
    }
