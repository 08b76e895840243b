"""CSV input and output of named columns, exact (floats via ``repr``) and checked.

``repr`` prints the shortest decimal that reads back as the same double, so a table
written here and read back is bit-for-bit the same (NaN and infinities included).

A table may start with one ``# comment`` line. With ``integrity=True`` a second line,
``# integrity rows=N sha256=H``, records the number of data rows and a SHA-256 of
everything else in the file (comment, header and rows);
[`read_csv`][hybridkit.records.csv_io.read_csv] verifies it whenever it is present, so a
truncated, edited or damaged file is refused by name instead of read short or wrong.
Files are written to a temporary name and renamed, so a crash mid-write leaves the old
file or none, never half of one.
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import secrets
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hybridkit.errors import ResultFormatError
from hybridkit.validation import FloatArray

INTEGRITY = "# integrity "


def _text(value: object) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return str(value)


def write_csv(
    path: Path | str,
    columns: Mapping[str, Sequence[object] | FloatArray],
    comment: str = "",
    integrity: bool = False,
) -> None:
    """Write equally long ``columns`` to ``path``, atomically.

    Args:
        path: The file.
        columns: Name -> values; every column as long as the others.
        comment: An optional first line (``# comment``).
        integrity: Also record the row count and a SHA-256 (see the module doc).
    """
    lengths = {name: len(values) for name, values in columns.items()}
    if len(set(lengths.values())) > 1:
        raise ResultFormatError(f"columns have different lengths: {lengths}")
    head = f"# {comment}\n" if comment else ""
    body = io.StringIO(newline="")
    writer = csv.writer(body)
    writer.writerow(list(columns))
    rows = 0
    for row in zip(*columns.values(), strict=True):
        writer.writerow([_text(v) for v in row])
        rows += 1
    text = head + body.getvalue()
    if integrity:
        digest = hashlib.sha256(text.encode()).hexdigest()
        text = head + f"{INTEGRITY}rows={rows} sha256={digest}\n" + body.getvalue()
    write_text_atomically(Path(path), text)


def write_text_atomically(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it over ``path``.

    The file gets the permissions any new file gets (``0666`` less the umask), as
    ``open(path, "w")`` would give it, not ``mkstemp``'s ``0600``.
    """
    temporary = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
    handle = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(handle, "w", newline="") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def read_csv(path: Path | str, require_integrity: bool = False) -> tuple[str, dict[str, list[str]]]:
    """Read a table written by [`write_csv`][hybridkit.records.csv_io.write_csv]: its
    comment and its columns as text.

    With ``require_integrity``, a table without an integrity line is refused too.

    Raises:
        ResultFormatError: naming the file, if it cannot be read, is not UTF-8, has a
            row of the wrong width (with its line number), or fails its integrity line.
    """
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as error:
        raise ResultFormatError(f"cannot read table {path}: {error}") from error
    except UnicodeDecodeError as error:
        raise ResultFormatError(
            f"{path} is not a UTF-8 text table (byte {error.start} is {text_byte(error)})"
        ) from error
    lines = text.splitlines(keepends=True)
    comment = lines[0][2:].rstrip("\n") if lines and lines[0].startswith("# ") else ""
    head = lines[:1] if comment else []
    start = len(head)
    if len(lines) > start and lines[start].startswith(INTEGRITY):
        rows = _check_integrity(path, lines[start], "".join(head + lines[start + 1 :]))
        start += 1
    elif require_integrity:
        raise ResultFormatError(
            f"{path} has no integrity line (written by another program, or edited): "
            "refusing to read it as a result"
        )
    else:
        rows = None
    reader = csv.reader(io.StringIO("".join(lines[start:]), newline=""))
    try:
        header = next(reader)
    except (StopIteration, csv.Error) as error:
        raise ResultFormatError(f"cannot read table {path}: no header line") from error
    columns: dict[str, list[str]] = {name: [] for name in header}
    try:
        for number, row in enumerate(reader, start=start + 2):
            if len(row) != len(header):
                raise ResultFormatError(
                    f"{path}: line {number} has {len(row)} fields, expected {len(header)}"
                )
            for name, value in zip(header, row, strict=True):
                columns[name].append(value)
    except csv.Error as error:
        raise ResultFormatError(f"cannot read table {path}: {error}") from error
    count = len(next(iter(columns.values()), []))
    if rows is not None and count != rows:  # pragma: no cover - the digest catches it first
        raise ResultFormatError(f"{path} has {count} rows, its integrity line says {rows}")
    return comment, columns


def text_byte(error: UnicodeDecodeError) -> str:
    """The offending byte of a decode error, as ``0x..``."""
    return f"0x{error.object[error.start]:02x}"


def _check_integrity(path: Path | str, line: str, covered: str) -> int:
    fields = dict(part.split("=", 1) for part in line[len(INTEGRITY) :].split() if "=" in part)
    try:
        rows, expected = int(fields["rows"]), fields["sha256"]
    except (KeyError, ValueError) as error:
        raise ResultFormatError(f"{path}: unreadable integrity line {line.strip()!r}") from error
    found = hashlib.sha256(covered.encode()).hexdigest()
    if found != expected:
        data_rows = max(covered.count("\n") - (2 if covered.startswith("# ") else 1), 0)
        raise ResultFormatError(
            f"{path} is damaged: its content does not match its integrity line (sha256 "
            f"{found[:12]}... != {expected[:12]}...; {data_rows} data rows, {rows} written)"
        )
    return rows
