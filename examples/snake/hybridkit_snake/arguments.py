"""The ``hybridkit-snake`` scenario argument: a file or a bundled scenario's name.

The arguments and conventions every command line shares (``--duration``, ``--out``, a
UDP port, ``--version``, ``-q``/``-v``) are
[`hybridkit.command_line`][hybridkit.command_line]'s.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from hybridkit import named_file


def bundled_scenario(name: str) -> Path:
    """The path of a scenario shipped with the package (``paper``, ``paper-as-printed``,
    ``long-10``, ``long-20``, ``long-30``)."""
    return Path(str(resources.files("hybridkit_snake") / "scenarios" / f"{name}.toml"))


def bundled_names() -> list[str]:
    """The names of the bundled scenarios."""
    folder = Path(str(resources.files("hybridkit_snake") / "scenarios"))
    return sorted(path.stem for path in folder.glob("*.toml"))


def scenario_path(path: str) -> Path:
    """A scenario file, or a bundled scenario's name (a folder of that name does not hide
    it).

    Raises:
        ConfigurationError: for neither, listing the bundled scenarios.
    """
    return named_file(path, bundled_scenario, bundled_names())
