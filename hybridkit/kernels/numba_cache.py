"""numba's on-disk cache, checked before it is trusted.

numba keeps each ``cache=True`` function's machine code in an index file (``.nbi``: a
pickled numba version, then a pickled source stamp and table of overloads) and one data
file per overload (``.nbc``, pickled). A damaged one (truncated, garbage, written half
by a process that died) makes numba raise from deep inside ``pickle`` at the function's
first call (``UnpicklingError``, ``EOFError``, ``MemoryError``, ``ValueError``), in this
process and in every later one. [`repair`][hybridkit.kernels.numba_cache.repair] reads
each file of the given functions the way numba does; a file that does not read is
removed, with one [`CacheIntegrityWarning`][hybridkit.errors.CacheIntegrityWarning]
naming it, and numba compiles that function again (the same code, so the same results)
and rewrites it.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

from hybridkit.errors import CacheIntegrityWarning
from hybridkit.validation import user_stacklevel

_CHECKED: set[str] = set()


def dispatchers(module: ModuleType) -> list[Any]:
    """The numba functions of ``module`` that cache on disk."""
    from numba.core.dispatcher import Dispatcher

    found = []
    for value in vars(module).values():
        if isinstance(value, Dispatcher) and getattr(value, "_cache", None) is not None:
            found.append(value)
    return found


def _damaged(cache_file: Any) -> list[Path]:
    """The index and data files of one function that numba could not read."""
    index = Path(cache_file._index_path)
    try:
        overloads = cache_file._load_index()
    except Exception:
        folder = index.parent
        stem = index.name[: -len(".nbi")]
        return [index, *sorted(folder.glob(f"{stem}.*.nbc"))]
    damaged = []
    for name in dict(overloads).values():
        try:
            cache_file._load_data(name)
        except FileNotFoundError:
            continue  # numba compiles a missing overload again by itself
        except Exception:
            damaged.append(Path(cache_file._data_path(name)))
    return damaged


def repair(functions: Iterable[Any]) -> list[Path]:
    """Remove every cache file of ``functions`` (numba dispatchers) that numba could not
    read, once per function and process; return what was removed."""
    removed: list[Path] = []
    for function in functions:
        cache = getattr(function, "_cache", None)
        cache_file = getattr(cache, "_cache_file", None)
        if cache_file is None or not hasattr(cache_file, "_index_path"):
            continue
        label = str(cache_file._index_path)
        if label in _CHECKED:
            continue
        _CHECKED.add(label)
        for path in _damaged(cache_file):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    if removed:
        names = ", ".join(str(path) for path in removed)
        warnings.warn(
            f"numba cache files that could not be read were removed and are compiled "
            f"again: {names}",
            CacheIntegrityWarning,
            stacklevel=user_stacklevel(),
        )
    return removed


def is_cached(function: Any) -> bool:
    """Whether numba's on-disk cache holds machine code of ``function`` (a numba
    dispatcher) that it would load: an index that reads, is stamped with the function's
    source as it is now, and names an overload. Nothing is compiled or loaded."""
    cache = getattr(function, "_cache", None)
    cache_file = getattr(cache, "_cache_file", None)
    if cache_file is None or not hasattr(cache_file, "_load_index"):
        return False
    try:
        return bool(cache_file._load_index())
    except Exception:  # damaged: numba would compile it again
        return False
