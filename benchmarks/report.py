"""How the benchmarks print: rows of ``key value`` pairs, or JSON (``--json``)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence


def row_text(row: Mapping[str, object]) -> str:
    """``key value, key value ...``, floats to 4 significant digits."""
    return ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items())


def print_rows(rows: Sequence[Mapping[str, object]], as_json: bool) -> None:
    """Every row on its line, or all of them as JSON."""
    if as_json:
        print(json.dumps(list(rows), indent=2))
        return
    for row in rows:
        print(row_text(row))
