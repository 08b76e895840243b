"""The record of a simulation run, saved to and loaded from CSV or NPZ without loss.

A [`SimulationResult`][hybridkit.records.result.SimulationResult] holds the sampled
trajectory (times, ``q``, ``u``, mode numbers, ``det(A~^T A~)``, the smallest singular
value of ``A~``, the cost ``V``, each flow guard's margin and any extra channels) and
one [`DecisionRecord`][hybridkit.records.decision_record.DecisionRecord] per switching
instant. ``save_csv`` writes the samples to the given file and the decisions to
``<stem>.decisions.csv`` beside it; ``save_npz`` writes one archive.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hybridkit.errors import ResultFormatError
from hybridkit.records.csv_io import read_csv, write_csv
from hybridkit.records.decision_record import DecisionRecord
from hybridkit.validation import FloatArray, require_module

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from hybridkit.control.reference import Reference
    from hybridkit.records.scene import RobotScene

FORMAT = "hybridkit-result 1"


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A sampled hybrid trajectory (see the module docstring).

    Attributes:
        w_names, phi_names: Coordinate names.
        times: Shape ``(N,)`` [s].
        q: Shape ``(N, n_q)``.
        u: Shape ``(N, n_phi)``, the input of eq. (5) at each sample.
        modes: Shape ``(N,)``, the mode number in force.
        det: ``det(A~^T A~)`` in the mode in force.
        sigma_min: Smallest singular value of ``A~``.
        cost: ``V`` at each sample.
        guard_margins: Flow guard name -> margin at each sample.
        channels: Extra per-sample quantities by name.
        decisions: One record per switching instant.
        seed: The seed of the run.
        stopped_by: Empty for a complete run; else the error that ended it early
            (``simulate(..., on_error="stop")``).
    """

    w_names: tuple[str, ...]
    phi_names: tuple[str, ...]
    times: FloatArray
    q: FloatArray
    u: FloatArray
    modes: np.ndarray
    det: FloatArray
    sigma_min: FloatArray
    cost: FloatArray
    guard_margins: dict[str, FloatArray]
    channels: dict[str, FloatArray]
    decisions: tuple[DecisionRecord, ...]
    seed: int
    stopped_by: str = ""

    @property
    def w(self) -> FloatArray:
        """The controlled coordinates, ``(N, n_w)``."""
        return self.q[:, : len(self.w_names)]

    @property
    def phi(self) -> FloatArray:
        """The actuated coordinates, ``(N, n_phi)``."""
        return self.q[:, len(self.w_names) :]

    def to_mcap(self, path: Path | str, scene: RobotScene | None = None) -> Path:
        """Write the run as an MCAP log
        ([`hybridkit.records.mcap_log`][hybridkit.records.mcap_log]): one JSON-schema
        channel per quantity, lossless, chunked and indexed; with ``scene``, also the
        frames and bodies Foxglove's 3D panel draws."""
        from hybridkit.records.mcap_log import write_mcap

        return write_mcap(self, path, scene)

    @classmethod
    def from_mcap(cls, path: Path | str) -> SimulationResult:
        """Read a run written by
        [`to_mcap`][hybridkit.records.result.SimulationResult.to_mcap] or streamed by a
        [`McapRunWriter`][hybridkit.records.mcap_log.McapRunWriter] (also one cut short
        by a crash)."""
        from hybridkit.records.mcap_log import read_mcap

        return cls(**read_mcap(path))

    def plot(self, reference: Reference | None = None, title: str = "") -> Figure:
        """Time plots of ``w`` (and ``w_d`` from ``reference``), ``phi``, ``u``,
        ``det``, the guard margins and the mode, switches marked
        ([`hybridkit.records.plots`][hybridkit.records.plots]; needs matplotlib, the
        ``plot`` extra)."""
        from hybridkit.records.plots import plot_result

        return plot_result(self, reference, title)

    def equals(self, other: SimulationResult, include_timing: bool = True) -> bool:
        """Exact equality of every field, NaNs compared equal.

        With ``include_timing=False`` the measured decision times are left out: what is
        left is the deterministic part of a run (equal for equal scenario and seed).
        """

        def same(a: np.ndarray, b: np.ndarray) -> bool:
            return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))

        return (
            self.w_names == other.w_names
            and self.phi_names == other.phi_names
            and all(
                same(getattr(self, n), getattr(other, n))
                for n in ("times", "q", "u", "modes", "det", "sigma_min", "cost")
            )
            and self.guard_margins.keys() == other.guard_margins.keys()
            and all(same(v, other.guard_margins[k]) for k, v in self.guard_margins.items())
            and self.channels.keys() == other.channels.keys()
            and all(same(v, other.channels[k]) for k, v in self.channels.items())
            and _decisions_json(self.decisions, include_timing)
            == _decisions_json(other.decisions, include_timing)
            and self.seed == other.seed
            and self.stopped_by == other.stopped_by
        )

    def sample_columns(self) -> dict[str, FloatArray | np.ndarray]:
        """The per-sample table.

        Columns: t, coordinates, u_1.., mode, det, sigma_min, V, margins, channels.
        """
        columns: dict[str, FloatArray | np.ndarray] = {"t": self.times}
        for i, name in enumerate(self.w_names + self.phi_names):
            columns[name] = self.q[:, i]
        for i in range(len(self.phi_names)):
            columns[f"u_{i + 1}"] = self.u[:, i]
        columns.update(mode=self.modes, det=self.det, sigma_min=self.sigma_min, V=self.cost)
        for name, values in self.guard_margins.items():
            columns[f"margin:{name}"] = values
        for name, values in self.channels.items():
            columns[f"channel:{name}"] = values
        return columns

    def to_pandas(self) -> Any:
        """The per-sample table
        ([`sample_columns`][hybridkit.records.result.SimulationResult.sample_columns])
        as a ``pandas.DataFrame``, one row per sample (needs pandas, the ``pandas``
        extra)."""
        pandas = require_module("pandas", "hybridkit[pandas]", "SimulationResult.to_pandas")
        return pandas.DataFrame(self.sample_columns())

    def save_csv(self, path: Path | str) -> None:
        """Write samples to ``path`` and decisions to ``<stem>.decisions.csv``."""
        path = Path(path)
        stopped = json.dumps(self.stopped_by)
        comment = f"{FORMAT} n_w={len(self.w_names)} seed={self.seed} stopped_by={stopped}"
        write_csv(path, self.sample_columns(), comment, integrity=True)
        records = [d.to_json() for d in self.decisions]
        names = list(DecisionRecord.__dataclass_fields__)
        columns: dict[str, list[object]] = {n: [r[n] for r in records] for n in names}
        for name in _JSON_COLUMNS:
            columns[name] = [json.dumps(r[name], sort_keys=True) for r in records]
        write_csv(decisions_path(path), columns, FORMAT, integrity=True)

    @classmethod
    def load_csv(cls, path: Path | str) -> SimulationResult:
        """Read what [`save_csv`][hybridkit.records.result.SimulationResult.save_csv]
        wrote."""
        path = Path(path)
        comment, table = read_csv(path, require_integrity=True)
        settings = _parse_comment(comment, path)
        try:
            n_w, seed = int(settings["n_w"]), int(settings["seed"])
            names = list(table)
            u_start = names.index("u_1") if "u_1" in names else names.index("mode")
            coordinate_names = names[1:u_start]
            n_phi = len(coordinate_names) - n_w

            def column(name: str) -> FloatArray:
                return np.array([float(v) for v in table[name]])

            _, decision_table = read_csv(decisions_path(path), require_integrity=True)
            count = len(decision_table["time"])
            late = decision_table.get("late", ["0"] * count)  # files from before issue 15
            speeds = decision_table.get("path_speed", ["1"] * count)  # files before issue 23
            lateral = decision_table.get("lateral_rate", ["0"] * count)  # and before offsets
            decisions = tuple(
                DecisionRecord.from_json(
                    {
                        "time": float(decision_table["time"][i]),
                        "from_mode": int(decision_table["from_mode"][i]),
                        "to_mode": int(decision_table["to_mode"][i]),
                        "candidates": int(decision_table["candidates"][i]),
                        "feasible": int(decision_table["feasible"][i]),
                        "cost": float(decision_table["cost"][i]),
                        "elapsed_s": float(decision_table["elapsed_s"][i]),
                        "fallback": decision_table["fallback"][i] == "1",
                        "late": late[i] == "1",
                        "path_speed": float(speeds[i]),
                        "lateral_rate": float(lateral[i]),
                        **{
                            name: json.loads(decision_table[name][i])
                            for name in _JSON_COLUMNS
                            if name in decision_table
                        },
                    }
                )
                for i in range(count)
            )
            return cls(
                tuple(coordinate_names[:n_w]),
                tuple(coordinate_names[n_w:]),
                column("t"),
                np.column_stack([column(n) for n in coordinate_names]),
                np.column_stack([column(f"u_{i + 1}") for i in range(n_phi)]),
                np.array([int(v) for v in table["mode"]], dtype=int),
                column("det"),
                column("sigma_min"),
                column("V"),
                {n[len("margin:") :]: column(n) for n in names if n.startswith("margin:")},
                {n[len("channel:") :]: column(n) for n in names if n.startswith("channel:")},
                decisions,
                seed,
                json.loads(settings.get("stopped_by", '""')),
            )
        except (KeyError, ValueError, IndexError) as error:
            raise ResultFormatError(f"{path} is not a hybridkit result table: {error!r}") from error

    def save_npz(self, path: Path | str) -> None:
        """Write every field to one ``.npz`` archive (no pickles), with a digest of every
        array in its header."""
        header = {
            "format": FORMAT,
            "w_names": list(self.w_names),
            "phi_names": list(self.phi_names),
            "guards": list(self.guard_margins),
            "channels": list(self.channels),
            "seed": self.seed,
            "stopped_by": self.stopped_by,
            "decisions": _decisions_json(self.decisions),
        }
        arrays: dict[str, Any] = {
            "times": self.times,
            "q": self.q,
            "u": self.u,
            "modes": self.modes,
            "det": self.det,
            "sigma_min": self.sigma_min,
            "cost": self.cost,
        }
        arrays.update({f"margin_{i}": v for i, v in enumerate(self.guard_margins.values())})
        arrays.update({f"channel_{i}": v for i, v in enumerate(self.channels.values())})
        header["rows"] = int(self.times.size)
        header["sha256"] = _arrays_digest(arrays)
        np.savez(Path(path), header=np.array(json.dumps(header)), **arrays)

    @classmethod
    def load_npz(cls, path: Path | str) -> SimulationResult:
        """Read what [`save_npz`][hybridkit.records.result.SimulationResult.save_npz]
        wrote.

        Raises:
            ResultFormatError: naming the file, if it is not a readable archive, has
                arrays of inconsistent lengths, or does not match its digest.
        """
        try:
            with np.load(Path(path), allow_pickle=False) as archive:
                header = json.loads(str(archive["header"]))
                if header.get("format") != FORMAT:
                    raise ResultFormatError(
                        f"{path}: format {header.get('format')!r}, expected {FORMAT!r}"
                    )
                arrays = {name: archive[name] for name in archive.files if name != "header"}
                _check_archive(path, header, arrays)
                return cls(
                    tuple(header["w_names"]),
                    tuple(header["phi_names"]),
                    archive["times"],
                    archive["q"],
                    archive["u"],
                    archive["modes"],
                    archive["det"],
                    archive["sigma_min"],
                    archive["cost"],
                    {n: archive[f"margin_{i}"] for i, n in enumerate(header["guards"])},
                    {n: archive[f"channel_{i}"] for i, n in enumerate(header["channels"])},
                    tuple(DecisionRecord.from_json(d) for d in json.loads(header["decisions"])),
                    int(header["seed"]),
                    header.get("stopped_by", ""),
                )
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as error:
            raise ResultFormatError(f"cannot read result archive {path}: {error!r}") from error


def _arrays_digest(arrays: dict[str, Any]) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name} {array.dtype.str} {array.shape}\n".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _check_archive(path: Path | str, header: dict[str, Any], arrays: dict[str, Any]) -> None:
    """Refuse an archive whose arrays disagree in length or with the header's digest."""
    rows = arrays["times"].shape[0]
    short = sorted(
        f"{name} {array.shape}"
        for name, array in arrays.items()
        if array.ndim == 0 or array.shape[0] != rows
    )
    if short:
        raise ResultFormatError(
            f"{path} is damaged: {rows} times but arrays {', '.join(short)} disagree"
        )
    if "sha256" in header and _arrays_digest(arrays) != header["sha256"]:
        raise ResultFormatError(f"{path} is damaged: its arrays do not match their digest")
    if "rows" in header and header["rows"] != rows:
        raise ResultFormatError(f"{path} has {rows} rows, its header says {header['rows']}")


def decisions_path(path: Path) -> Path:
    """Where
    [`SimulationResult.save_csv`][hybridkit.records.result.SimulationResult.save_csv]
    puts the decisions of ``path``."""
    return path.with_name(path.stem + ".decisions.csv")


_JSON_COLUMNS = ("rejected_by", "costs", "rejections", "bounded")


def _decisions_json(decisions: tuple[DecisionRecord, ...], include_timing: bool = True) -> str:
    # json writes NaN as NaN and reads it back; repr-exact floats survive the round trip
    records = [d.to_json() for d in decisions]
    if not include_timing:
        for record in records:
            record.pop("elapsed_s")
    return json.dumps(records, sort_keys=True)


def _parse_comment(comment: str, path: Path) -> dict[str, str]:
    if not comment.startswith(FORMAT):
        raise ResultFormatError(f"{path}: first line {comment!r} does not start with {FORMAT!r}")
    rest = comment[len(FORMAT) :]
    settings: dict[str, str] = {}
    if " stopped_by=" in rest:
        rest, stopped = rest.split(" stopped_by=", 1)
        settings["stopped_by"] = stopped
    for part in rest.split():
        if "=" in part:
            key, value = part.split("=", 1)
            settings[key] = value
    return settings
