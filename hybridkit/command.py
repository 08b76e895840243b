"""The ``hybridkit`` command: what the library itself does from a shell.

``hybridkit cache info`` shows where the cache folder is and what it holds, by kind;
``hybridkit cache prune`` removes the entries unused for ``--unused-for`` days (30 by
default) and those that can never load again; ``hybridkit cache clear`` removes every
entry. ``--dry-run`` says what would go and removes nothing; ``-v`` lists each entry.
The entries and the rules are [`hybridkit.kernels.cache_files`][hybridkit.kernels.cache_files]'s.
``python -m hybridkit`` is the same command.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Sequence

from hybridkit.command_line import add_command, command_parser, run_command, verbosity
from hybridkit.kernels.cache_files import CacheEntry, cache_entries, clear, remove, unused
from hybridkit.symbolic.cache import default_cache_directory

KINDS = ("kernel module", "model", "recipe", "temporary")
DAY_S = 86400.0


def days(text: str) -> float:
    """``--unused-for``: a finite number of days >= 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number of days >= 0, got {text!r}")
    return value


def size_text(size_bytes: int) -> str:
    """``size_bytes`` for reading: ``512 B``, ``8.1 kB``, ``150.3 MB``, ``1.2 GB``."""
    if size_bytes < 1000:
        return f"{size_bytes} B"
    value = float(size_bytes)
    for unit in ("kB", "MB", "GB"):
        value /= 1000.0
        if value < 1000.0 or unit == "GB":
            break
    return f"{value:.1f} {unit}"


def _total(entries: Sequence[CacheEntry]) -> str:
    count, size = len(entries), size_text(sum(entry.size_bytes for entry in entries))
    return f"{count} {'entry' if count == 1 else 'entries'}, {size}"


def _listing(entries: Sequence[CacheEntry], now: float) -> list[str]:
    return [
        f"  {entry.kind:<14} {entry.name:<42} {size_text(entry.size_bytes):>9}  "
        + (
            "can never load again"
            if not entry.loadable
            else f"last used {(now - entry.last_used) / DAY_S:.1f} days ago"
        )
        for entry in entries
    ]


def info_command(arguments: argparse.Namespace) -> int:
    """``hybridkit cache info``."""
    folder = default_cache_directory()
    now = time.time()
    entries = cache_entries(folder)
    lines = [f"cache folder: {folder} (set HYBRIDKIT_CACHE_DIR to move it)"]
    if not folder.is_dir():
        lines.append("it does not exist yet: nothing is cached")
    lines.append(f"{'kind':<14} {'entries':>7} {'size':>9}")
    for kind in KINDS:
        own = [entry for entry in entries if entry.kind == kind]
        size = size_text(sum(entry.size_bytes for entry in own))
        lines.append(f"{kind:<14} {len(own):>7} {size:>9}")
    size = size_text(sum(entry.size_bytes for entry in entries))
    lines.append(f"{'total':<14} {len(entries):>7} {size:>9}")
    stale = unused(entries, arguments.unused_for * DAY_S, now)
    lines.append(
        f"unused for {arguments.unused_for:g} days, or never loadable again: "
        f"{_total(stale)} (hybridkit cache prune --unused-for {arguments.unused_for:g})"
    )
    if os.environ.get("NUMBA_CACHE_DIR"):
        lines.append(
            "NUMBA_CACHE_DIR is set: numba keeps the kernels' compiled code there, not counted"
        )
    if verbosity(arguments) > 0:
        lines += _listing(entries, now)
    print("\n".join(lines))
    return 0


def _report(
    arguments: argparse.Namespace, removed: Sequence[CacheEntry], of: str, now: float
) -> int:
    """What prune or clear removed (or, with ``--dry-run``, would remove): each entry with
    ``-v``, one line unless ``-q``."""
    if verbosity(arguments) > 0 and removed:
        print("\n".join(_listing(removed, now)))
    if verbosity(arguments) >= 0:
        verb = "would remove" if arguments.dry_run else "removed"
        print(f"{verb} {_total(removed)}{of}")
    return 0


def prune_command(arguments: argparse.Namespace) -> int:
    """``hybridkit cache prune``."""
    folder = default_cache_directory()
    now = time.time()
    entries = cache_entries(folder)
    chosen = unused(entries, arguments.unused_for * DAY_S, now)
    if not arguments.dry_run:
        remove(chosen)
    return _report(arguments, chosen, f" of {_total(entries)} from {folder}", now)


def clear_command(arguments: argparse.Namespace) -> int:
    """``hybridkit cache clear``."""
    folder = default_cache_directory()
    entries = cache_entries(folder) if arguments.dry_run else clear(folder)
    return _report(arguments, entries, f" from {folder}", time.time())


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``hybridkit``."""
    main = command_parser("hybridkit", __doc__.split("\n\n")[0] if __doc__ else None, "hybridkit")
    commands = main.add_subparsers(dest="command", required=True)
    cache = add_command(commands, "cache", "the cache of derived models and compiled kernels")
    actions = cache.add_subparsers(dest="action", required=True)
    info = add_command(actions, "info", "where the cache folder is and what it holds")
    info.add_argument(
        "--unused-for", type=days, default=30.0, help="count what prune would remove at this age"
    )
    info.set_defaults(handler=info_command)
    prune = add_command(
        actions, "prune", "remove the entries unused for a while, and those that cannot load"
    )
    prune.add_argument(
        "--unused-for", type=days, default=30.0, help="remove entries unused for this many days"
    )
    prune.add_argument("--dry-run", action="store_true", help="say what would go; remove nothing")
    prune.set_defaults(handler=prune_command)
    clear_parser = add_command(actions, "clear", "remove every entry of the cache folder")
    clear_parser.add_argument(
        "--dry-run", action="store_true", help="say what would go; remove nothing"
    )
    clear_parser.set_defaults(handler=clear_command)
    return main


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    return run_command(parser(), argv)
