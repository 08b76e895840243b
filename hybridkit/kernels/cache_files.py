"""What the cache folder holds, when each entry was last used, and removing the unused.

Left alone, the cache folder
([`default_cache_directory`][hybridkit.symbolic.cache.default_cache_directory]) only
grows: a changed model, scenario size or code generator writes new entries and
never reads the old ones again. Its entries, by kind:

- **model**: ``<key>.py``, a derived model's generated module
  ([`CompilationCache`][hybridkit.symbolic.cache.CompilationCache]);
- **recipe**: ``recipe-<hash>.json``, which model a builder's recipe produced (useless
  once that model's file is gone);
- **kernel module**: ``kernels/k_<key>.py``
  ([`load_kernel_module`][hybridkit.kernels.loading.load_kernel_module]) with what numba
  and Python compiled from it in ``kernels/__pycache__/k_<key>.*`` (compiled code whose
  module file is gone can never load again);
- **temporary**: a ``*.tmp`` file an interrupted atomic write left behind (one older
  than an hour).

Loading an entry from disk marks it used
([`mark_used`][hybridkit.symbolic.cache.mark_used]: an empty file of the same name in
``used/`` beside it, whose modification time is the load's; the entry's own files keep
theirs, which numba and Python validate their compiled code against). An entry's last
use is the latest modification time of its files and its mark; reading its files for
another reason (a search, a backup) does not count. A mark whose entry is gone is a
temporary file that can never load. [`prune`][hybridkit.kernels.cache_files.prune] removes
the entries unused for longer than a given age, and those that can never load;
[`clear`][hybridkit.kernels.cache_files.clear] removes every entry. Both remove only
files named as hybridkit names them, so a cache folder pointed at the wrong place loses
nothing else. A process that loses an entry it has not loaded yet derives or compiles it
again. numba's own cache of hybridkit's package kernels (beside the installed package, or
in ``NUMBA_CACHE_DIR``) is numba's, and not counted here.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from hybridkit.errors import ParameterError
from hybridkit.symbolic.cache import USED_FOLDER, default_cache_directory

TEMPORARY_AGE_S = 3600.0
"""A ``*.tmp`` file younger than this may be a write in progress, and is kept."""

_MODEL = re.compile(r"[0-9a-f]{32}\.py")
_RECIPE = re.compile(r"recipe-[0-9a-f]{32}\.json")
_KERNEL_MODULE = re.compile(r"k_([0-9a-f]{24})\.py")
_COMPILED = re.compile(r"k_([0-9a-f]{24})\..+\.(nbi|nbc|pyc)")
_TEMPORARY = re.compile(r"[^/]+\.tmp")


@dataclass(frozen=True)
class CacheEntry:
    """One entry of the cache folder: its files, their size and its last use.

    Attributes:
        kind: ``"model"``, ``"recipe"``, ``"kernel module"`` or ``"temporary"``.
        name: The file name of its main file (``k_<key>.py``, ``<key>.py`` ...).
        files: Every file of the entry (a kernel module's compiled code included).
        size_bytes: Their total size.
        last_used: The latest modification time of its files, its usage mark included
            (epoch seconds).
        loadable: False where the entry can never load again (compiled code whose module
            is gone, a recipe whose model is gone, a mark whose entry is gone).
    """

    kind: str
    name: str
    files: tuple[Path, ...]
    size_bytes: int
    last_used: float
    loadable: bool = True


def _entry(kind: str, name: str, files: list[Path], loadable: bool = True) -> CacheEntry | None:
    sizes, times = 0, 0.0
    present = []
    for path in files:
        try:
            status = path.stat()
        except FileNotFoundError:  # removed by another process since it was listed
            continue
        present.append(path)
        sizes += status.st_size
        times = max(times, status.st_mtime)
    if not present:
        return None
    return CacheEntry(kind, name, tuple(present), sizes, times, loadable)


def _files(folder: Path) -> list[Path]:
    try:
        return sorted(path for path in folder.iterdir() if path.is_file())
    except (FileNotFoundError, NotADirectoryError):
        return []


def cache_entries(directory: Path | None = None) -> list[CacheEntry]:
    """Every entry of the cache folder ``directory`` (default: the process's), by kind
    and name; files hybridkit does not name are not entries."""
    folder = default_cache_directory() if directory is None else Path(directory)
    entries: list[CacheEntry | None] = []
    models = set()
    recipes = []
    marks = {path.name: path for path in _files(folder / USED_FOLDER)}
    for path in _files(folder):
        if _MODEL.fullmatch(path.name):
            models.add(path.stem)
            entries.append(_entry("model", path.name, [path, *_own(marks, path.name)]))
        elif _RECIPE.fullmatch(path.name):
            recipes.append(path)
        elif _TEMPORARY.fullmatch(path.name):
            entries.append(_entry("temporary", path.name, [path]))
    for path in recipes:
        own = [path, *_own(marks, path.name)]
        entries.append(_entry("recipe", path.name, own, _recipe_key(path) in models))
    kernels = folder / "kernels"
    kernel_marks = {path.name: path for path in _files(kernels / USED_FOLDER)}
    compiled: dict[str, list[Path]] = {}
    for path in _files(kernels / "__pycache__"):
        match = _COMPILED.fullmatch(path.name)
        if match:
            compiled.setdefault(match.group(1), []).append(path)
    for path in _files(kernels):
        match = _KERNEL_MODULE.fullmatch(path.name)
        if match:
            own = [path, *compiled.pop(match.group(1), []), *_own(kernel_marks, path.name)]
            entries.append(_entry("kernel module", path.name, own))
        elif _TEMPORARY.fullmatch(path.name):
            entries.append(_entry("temporary", path.name, [path]))
    for key, orphans in sorted(compiled.items()):
        entries.append(_entry("kernel module", f"k_{key}.py", orphans, loadable=False))
    for mark in [*marks.values(), *kernel_marks.values()]:
        entries.append(_entry("temporary", f"{USED_FOLDER}/{mark.name}", [mark], loadable=False))
    return sorted((entry for entry in entries if entry is not None), key=lambda e: (e.kind, e.name))


def _own(marks: dict[str, Path], name: str) -> list[Path]:
    """The usage mark of the file ``name`` (taken out of ``marks``), if it has one."""
    mark = marks.pop(name, None)
    return [] if mark is None else [mark]


def _recipe_key(path: Path) -> str | None:
    """The model key a recipe record names (None if it does not read)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    key = record.get("key") if isinstance(record, dict) else None
    return key if isinstance(key, str) else None


def unused(entries: Iterable[CacheEntry], unused_for_s: float, now: float) -> list[CacheEntry]:
    """The ``entries`` [`prune`][hybridkit.kernels.cache_files.prune] removes: unused for
    more than ``unused_for_s`` seconds before ``now``, never loadable again (a recipe
    whose model goes in the same pass too), or a temporary file older than
    [`TEMPORARY_AGE_S`][hybridkit.kernels.cache_files.TEMPORARY_AGE_S].

    Raises:
        ParameterError: if ``unused_for_s`` is negative or not finite.
    """
    if not (math.isfinite(unused_for_s) and unused_for_s >= 0.0):
        raise ParameterError(
            f"unused_for_s = {unused_for_s!r}: expected a finite number of seconds >= 0"
        )
    entries = list(entries)
    chosen = []
    for entry in entries:
        age = now - entry.last_used
        if entry.kind == "temporary" and entry.loadable:
            stale = age > max(unused_for_s, TEMPORARY_AGE_S)
        else:
            stale = not entry.loadable or age > unused_for_s
        if stale:
            chosen.append(entry)
    # a recipe names its model: once the model goes, the recipe can never load again
    gone = {entry.name.removesuffix(".py") for entry in chosen if entry.kind == "model"}
    for entry in entries:
        recipe = bool(gone) and entry.kind == "recipe" and entry not in chosen
        if recipe and _recipe_key(entry.files[0]) in gone:  # the file read only then
            chosen.append(entry)
    return chosen


def remove(entries: Iterable[CacheEntry]) -> int:
    """Delete the files of ``entries``; the bytes freed (a file already gone counts 0)."""
    freed = 0
    for entry in entries:
        for path in entry.files:
            try:
                size = path.stat().st_size
                path.unlink()
            except FileNotFoundError:
                continue
            freed += size
    return freed


def prune(
    unused_for_s: float, directory: Path | None = None, now: float | None = None
) -> list[CacheEntry]:
    """Remove the entries of the cache folder that
    [`unused`][hybridkit.kernels.cache_files.unused] chooses; return them."""
    chosen = unused(cache_entries(directory), unused_for_s, time.time() if now is None else now)
    remove(chosen)
    return chosen


def clear(directory: Path | None = None) -> list[CacheEntry]:
    """Remove every entry of the cache folder, and the folders it leaves empty (not the
    cache folder itself); return what was removed."""
    folder = default_cache_directory() if directory is None else Path(directory)
    entries = cache_entries(folder)
    remove(entries)
    kernels = folder / "kernels"
    for empty in (kernels / "__pycache__", kernels / USED_FOLDER, kernels, folder / USED_FOLDER):
        with contextlib.suppress(OSError):  # not empty, or not there
            empty.rmdir()
    return entries
