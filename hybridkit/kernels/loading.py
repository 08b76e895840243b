"""Generated kernel modules on disk, imported once per process.

numba caches compiled code only for functions that live in a file, so each generated
module ([`hybridkit.kernels.module_source`][hybridkit.kernels.module_source]) is written
to ``<cache directory>/kernels/k_<key>.py`` (the compiled-model cache's directory,
``hybridkit.symbolic.default_cache_directory``) and imported from there; numba keeps its
machine code beside it in ``__pycache__``. The kernels the text calls are compiled
([`hybridkit.kernels.compile.compiled`][hybridkit.kernels.compile.compiled]) and put in
the module before it runs. The key hashes the module text, numba's version and the
source of those kernels (their callees included), so a process that finds the file and
numba's cache compiles nothing. A file whose text differs from what its key names
(damaged, edited) is reported by a
[`CacheIntegrityWarning`][hybridkit.errors.CacheIntegrityWarning] and rewritten. Where
the directory cannot be written, a temporary one serves the process (compiled once per
process).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

from hybridkit.errors import CacheIntegrityWarning
from hybridkit.kernels.compile import compiled, sources_fingerprint
from hybridkit.symbolic.cache import default_cache_directory, mark_used
from hybridkit.validation import user_stacklevel

_LOADED: dict[str, ModuleType] = {}
_FALLBACK: list[Path] = []


def kernel_key(source: str, kernels: Mapping[str, Callable[..., Any]]) -> str:
    """The key naming the module of ``source`` calling ``kernels``."""
    import numba

    called = sources_fingerprint(kernels[name] for name in sorted(kernels))
    text = f"numba {numba.__version__}\nkernels {called}\n{source}"
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def kernel_directory() -> Path:
    """Where generated kernel modules are written."""
    return default_cache_directory() / "kernels"


def _fallback_directory() -> Path:
    if not _FALLBACK:
        _FALLBACK.append(Path(tempfile.mkdtemp(prefix="hybridkit-kernels-")))
    return _FALLBACK[0]


def _written(directory: Path, key: str, source: str) -> Path:
    """The module file of ``source`` in ``directory``, written if missing or damaged."""
    path = directory / f"k_{key}.py"
    try:
        existing = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        existing = None
    except (OSError, UnicodeDecodeError):
        existing = ""
    if existing == source:
        mark_used(path)
        return path
    if existing is not None:
        warnings.warn(
            f"compiled-kernel cache file {path}: its content does not match its key; rewriting it",
            CacheIntegrityWarning,
            stacklevel=user_stacklevel(),
        )
    directory.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=directory, suffix=".tmp")
    with os.fdopen(handle, "w", encoding="utf-8") as stream:
        stream.write(source)
    os.replace(temporary, path)
    return path


def load_kernel_module(source: str, kernels: Mapping[str, Callable[..., Any]]) -> ModuleType:
    """The imported module of ``source``, with ``kernels`` compiled and put in it under
    their names (from this process's memory, else from disk)."""
    key = kernel_key(source, kernels)
    module = _LOADED.get(key)
    if module is not None:
        return module
    try:
        path = _written(kernel_directory(), key, source)
    except OSError:
        path = _written(_fallback_directory(), key, source)
    name = f"hybridkit_kernel_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py path always has one
        raise ImportError(f"cannot import the generated kernel module {path}")
    module = importlib.util.module_from_spec(spec)
    for called, function in kernels.items():
        setattr(module, called, compiled(function))
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _LOADED[key] = module
    return module
