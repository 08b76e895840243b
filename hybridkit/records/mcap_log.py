"""Runs as MCAP files, the log format robotics tools open (Foxglove, beside rosbag2).

One JSON-schema channel per quantity, one message per sample at its time
(``log_time`` in nanoseconds; the exact time ``t`` [s] is in the message too):

======================== ============================================================
topic                    message
======================== ============================================================
``/hybridkit/pose``      ``t`` and the controlled coordinates ``w`` by name
``/hybridkit/joints``    ``t`` and the actuated coordinates ``phi`` by name
``/hybridkit/inputs``    ``t`` and ``u`` (one entry per actuated coordinate)
``/hybridkit/mode``      ``t`` and the mode number in force
``/hybridkit/det``       ``t``, ``det(A~^T A~)``, ``sigma_min`` and the cost ``V``
``/hybridkit/margins``   ``t`` and every flow guard's margin by name
``/hybridkit/channels``  ``t`` and every extra channel by name (the obstacle, ...)
``/hybridkit/decisions`` one :class:`~hybridkit.records.result.DecisionRecord` per switch
======================== ============================================================

A metadata record ``hybridkit.run`` holds the coordinate, guard and channel names and
the seed; ``hybridkit.end`` holds ``stopped_by`` and is written when the run ends.
Floats keep every bit (JSON numbers are printed with ``repr``); a non-finite one is
written as ``{"$float": "NaN"}`` (or ``"Infinity"``, ``"-Infinity"``), which JSON has
no number for.

:class:`McapRunWriter` writes as a run goes, unchunked and flushed after every sample,
so a process that dies keeps every sample written before; :func:`read_mcap` reads such
a file too (then ``stopped_by`` says the log ended early).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from hybridkit.errors import ResultFormatError
from hybridkit.records.decision_record import DecisionRecord

if TYPE_CHECKING:
    from hybridkit.records.result import SimulationResult

PREFIX = "/hybridkit/"
SAMPLE_TOPICS = ("pose", "joints", "inputs", "mode", "det", "margins", "channels")
DECISIONS = "decisions"
FORMAT = "hybridkit-mcap 1"
TRUNCATED = "the log ended before the run did (no hybridkit.end record): the process died?"

MAX_RECORD_BYTES = 1 << 28
"""The longest record read (256 MiB): a damaged length field is refused, not allocated."""

_NON_FINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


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
    """

    def __init__(
        self,
        path: Path | str,
        w_names: Sequence[str],
        phi_names: Sequence[str],
        guard_names: Sequence[str],
        channel_names: Sequence[str],
        seed: int,
    ) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.stream: IO[bytes] = self.path.open("wb")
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
            "margins": _number_schema(guard_names),
            "channels": _number_schema(channel_names),
            DECISIONS: {"type": "object", "properties": {"time": {"type": "number"}}},
        }
        for topic, schema in schemas.items():
            schema_id = self.writer.register_schema(
                name=f"hybridkit.{topic}", encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self.channels[topic] = self.writer.register_channel(
                topic=PREFIX + topic, message_encoding="json", schema_id=schema_id
            )
        self.w_names, self.phi_names = tuple(w_names), tuple(phi_names)
        self.writer.add_metadata(
            "hybridkit.run",
            {
                "format": FORMAT,
                "w_names": json.dumps(list(w_names)),
                "phi_names": json.dumps(list(phi_names)),
                "guard_names": json.dumps(list(guard_names)),
                "channel_names": json.dumps(list(channel_names)),
                "seed": str(int(seed)),
            },
        )
        self.stream.flush()
        self.finished = False

    def _write(self, topic: str, t: float, message: Mapping[str, Any]) -> None:
        stamp = max(0, round(t * 1e9))
        data = json.dumps(_encode(message), allow_nan=False).encode()
        self.writer.add_message(
            channel_id=self.channels[topic], log_time=stamp, publish_time=stamp, data=data
        )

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
        self._write("pose", t, {"t": t, **dict(zip(self.w_names, values[:n_w], strict=True))})
        self._write("joints", t, {"t": t, **dict(zip(self.phi_names, values[n_w:], strict=True))})
        self._write("inputs", t, {"t": t, **{f"u_{i + 1}": float(x) for i, x in enumerate(u)}})
        self._write("mode", t, {"t": t, "mode": int(mode)})
        self._write(
            "det", t, {"t": t, "det": float(det), "sigma_min": float(sigma_min), "V": float(cost)}
        )
        self._write("margins", t, {"t": t, **{k: float(v) for k, v in margins.items()}})
        self._write("channels", t, {"t": t, **{k: float(v) for k, v in channels.items()}})
        self.stream.flush()

    def sample_of(self, result: SimulationResult, j: int) -> None:
        """Sample ``j`` of a recorded ``result``, as :meth:`sample`."""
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
        self.stream.flush()

    def finish(self, stopped_by: str) -> None:
        """Write ``stopped_by`` and the summary, and close the file."""
        if self.finished:
            return
        self.writer.add_metadata("hybridkit.end", {"stopped_by": stopped_by})
        self.writer.finish()  # type: ignore[no-untyped-call]
        self.stream.close()
        self.finished = True


def write_mcap(result: SimulationResult, path: Path | str) -> Path:
    """Write a finished ``result`` to ``path`` (see the module doc)."""
    writer = McapRunWriter(
        path,
        result.w_names,
        result.phi_names,
        list(result.guard_margins),
        list(result.channels),
        result.seed,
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
    writer.finish(result.stopped_by)
    return writer.path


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
        except (McapError, ValueError, RecursionError) as error:  # garbage, bad JSON
            raise ResultFormatError(
                f"{path}: damaged at byte {stream.tell()}: {type(error).__name__}: {error}"
            ) from None
    return metadata, messages, complete


def read_mcap(path: Path | str) -> dict[str, Any]:
    """The fields of the :class:`~hybridkit.records.result.SimulationResult` written to
    ``path``, by name (:meth:`~hybridkit.records.result.SimulationResult.from_mcap`
    builds the result).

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
    if run is None or run.get("format") != FORMAT:
        raise ResultFormatError(
            f"{path}: no hybridkit.run metadata of {FORMAT!r}: not a hybridkit log"
        )
    w_names = tuple(json.loads(run["w_names"]))
    phi_names = tuple(json.loads(run["phi_names"]))
    guards = list(json.loads(run["guard_names"]))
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
            g: np.array([m[g] for m in rows["margins"]], dtype=float) for g in guards
        },
        "channels": {
            c: np.array([m.get(c, math.nan) for m in rows["channels"]], dtype=float)
            for c in channels
        },
        "decisions": tuple(DecisionRecord.from_json(m) for m in by_topic[DECISIONS]),
        "seed": int(run["seed"]),
        "stopped_by": stopped_by,
    }
