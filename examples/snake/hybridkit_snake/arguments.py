"""The ``hybridkit-snake`` scenario argument: a file or a bundled scenario's name.

The arguments every command line shares (``--duration``, ``--out``, a UDP port) are
:mod:`hybridkit.command_line`'s.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def bundled_scenario(name: str) -> Path:
    """The path of a scenario shipped with the package (``paper``, ``paper-as-printed``,
    ``long-10``, ``long-20``, ``long-30``)."""
    return Path(str(resources.files("hybridkit_snake") / "scenarios" / f"{name}.toml"))


def scenario_path(path: str) -> Path:
    """A scenario file, or a bundled scenario's name (a folder of that name does not hide it)."""
    candidate = Path(path)
    if candidate.is_file():
        return candidate
    if not candidate.suffix and bundled_scenario(path).exists():
        return bundled_scenario(path)
    return candidate
