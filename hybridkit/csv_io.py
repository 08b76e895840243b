"""CSV input and output of named columns, exact (floats via ``repr``).

``repr`` prints the shortest decimal that reads back as the same double, so a table
written here and read back is bit-for-bit the same (NaN and infinities included).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hybridkit.errors import ResultFormatError
from hybridkit.validation import FloatArray


def _text(value: object) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return str(value)


def write_csv(
    path: Path | str, columns: Mapping[str, Sequence[object] | FloatArray], comment: str = ""
) -> None:
    """Write equally long ``columns`` to ``path``; an optional ``# comment`` first line."""
    lengths = {name: len(values) for name, values in columns.items()}
    if len(set(lengths.values())) > 1:
        raise ResultFormatError(f"columns have different lengths: {lengths}")
    rows = zip(*columns.values(), strict=True)
    with Path(path).open("w", newline="") as stream:
        if comment:
            stream.write(f"# {comment}\n")
        writer = csv.writer(stream)
        writer.writerow(list(columns))
        for row in rows:
            writer.writerow([_text(v) for v in row])


def read_csv(path: Path | str) -> tuple[str, dict[str, list[str]]]:
    """Read a table written by :func:`write_csv`: its comment and its columns as text."""
    try:
        with Path(path).open(newline="") as stream:
            first = stream.readline()
            comment = first[2:].rstrip("\n") if first.startswith("# ") else ""
            if not comment:
                stream.seek(0)
            reader = csv.reader(stream)
            header = next(reader)
            columns: dict[str, list[str]] = {name: [] for name in header}
            for number, row in enumerate(reader, start=2):
                if len(row) != len(header):
                    raise ResultFormatError(
                        f"{path}: row {number} has {len(row)} fields, expected {len(header)}"
                    )
                for name, value in zip(header, row, strict=True):
                    columns[name].append(value)
    except (OSError, StopIteration, csv.Error) as error:
        raise ResultFormatError(f"cannot read table {path}: {error}") from error
    return comment, columns
