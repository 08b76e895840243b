"""Caching generated code in memory and on disk, keyed by a hash of the model.

Deriving and compiling a 20-link model takes seconds; loading its generated module
takes milliseconds. The key hashes the model declaration (not the derived matrices),
the code generator's version and sympy's version, so a changed model or generator never
loads stale code.

Files are written atomically. Each module file starts with a line holding a SHA-256 of
its key and source, and each recipe record a SHA-256 of its recipe and key; both are
checked *before* anything is executed. A file that fails (empty, truncated, garbage,
edited, or a valid module of another model) is reported once by a
[`CacheIntegrityWarning`][hybridkit.errors.CacheIntegrityWarning] naming it, and
regenerated.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import sympy

from hybridkit.errors import CacheIntegrityWarning
from hybridkit.symbolic.differentiation import differentiator
from hybridkit.validation import user_stacklevel

CODEGEN_VERSION = "8"
CHECKSUM_PREFIX = "# hybridkit-module sha256="


def module_checksum(key: str, source: str) -> str:
    """The SHA-256 a cached module file records: of its key and its source."""
    return hashlib.sha256(f"{key}\n{source}".encode()).hexdigest()


def recipe_checksum(recipe_name: str, key: str) -> str:
    """The SHA-256 a recipe record carries: of the recipe's file name and its module key."""
    return hashlib.sha256(f"{recipe_name}\n{key}".encode()).hexdigest()


def cache_key(declaration: str) -> str:
    """The hex digest naming the generated module of ``declaration``."""
    text = (
        f"hybridkit-codegen {CODEGEN_VERSION}\nsympy {sympy.__version__}\n"
        f"derivatives {differentiator()}\n{declaration}"
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def source_hash(*objects: object) -> str:
    """A hash of the source code of functions, classes or modules, for recipes.

    A recipe naming a builder includes it, so that editing the builder invalidates
    the code cached under the recipe.
    """
    digest = hashlib.sha256()
    for item in objects:
        digest.update(inspect.getsource(item).encode())  # type: ignore[arg-type]
    return digest.hexdigest()[:16]


def default_cache_directory() -> Path:
    """``$HYBRIDKIT_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/hybridkit`` where
    ``XDG_CACHE_HOME`` is an absolute path (the XDG Base Directory rule: a relative one
    is ignored), else ``~/.cache/hybridkit``."""
    configured = os.environ.get("HYBRIDKIT_CACHE_DIR")
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME", "")
    if base and Path(base).is_absolute():
        return Path(base) / "hybridkit"
    return Path.home() / ".cache" / "hybridkit"


USED_FOLDER = "used"
"""The folder, beside a cache file, of its usage mark: an empty file of the same name
whose modification time is the file's last load."""


def mark_used(path: Path) -> None:
    """Record that the cache file ``path`` was just loaded from disk: the modification
    time of its usage mark (``used/<name>`` beside it) is set to now. The file itself is
    not touched (numba and Python check their compiled code against its modification
    time), and a mark is not a file's access time, which reading it for any other reason
    (a search, a backup) sets too. Best effort: a read-only cache is not an error.
    [`hybridkit.kernels.cache_files`][hybridkit.kernels.cache_files] prunes by it."""
    mark = path.parent / USED_FOLDER / path.name
    try:
        os.utime(mark)
    except FileNotFoundError:
        try:
            mark.parent.mkdir(exist_ok=True)
            mark.touch()
        except OSError:
            return
    except OSError:
        return


@dataclass(frozen=True)
class KnownRecipe:
    """A recipe found in the cache: its record, the module key and the module source."""

    record: dict[str, object]
    key: str
    source: str


class CompilationCache:
    """Generated module sources, in memory and (unless ``directory`` is None) on disk.

    Args:
        directory: Where module files go; ``None`` keeps the cache in memory only.
    """

    def __init__(self, directory: Path | str | None) -> None:
        self.directory = Path(directory) if directory is not None else None
        self._memory: dict[str, str] = {}
        self._recipes: dict[str, str] = {}

    @classmethod
    def default(cls) -> CompilationCache:
        """The process-wide cache in
        [`default_cache_directory`][hybridkit.symbolic.cache.default_cache_directory]."""
        global _DEFAULT
        if _DEFAULT is None or _DEFAULT.directory != default_cache_directory():
            _DEFAULT = cls(default_cache_directory())
        return _DEFAULT

    @property
    def entries(self) -> MappingProxyType[str, str]:
        """The sources held in memory, by key."""
        return MappingProxyType(self._memory)

    def get(self, key: str) -> str | None:
        """The cached source for ``key``, or None."""
        if key in self._memory:
            return self._memory[key]
        if self.directory is None:
            return None
        path = self.directory / f"{key}.py"
        try:
            text = path.read_bytes().decode("utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as error:
            self._damaged(path, f"unreadable ({error})")
            return None
        first, _, source = text.partition("\n")
        if first != CHECKSUM_PREFIX + module_checksum(key, source):
            self._damaged(path, "its content does not match its checksum")
            return None
        mark_used(path)
        self._memory[key] = source
        return source

    def _damaged(self, path: Path, why: str) -> None:
        """Say once per file that a cached file was refused and will be regenerated."""
        if path not in _REPORTED:
            _REPORTED.add(path)
            warnings.warn(
                f"compiled-model cache file {path}: {why}; regenerating it",
                CacheIntegrityWarning,
                stacklevel=user_stacklevel(),
            )

    def get_recipe(self, recipe: str) -> dict[str, object] | None:
        """What [`put_recipe`][hybridkit.symbolic.cache.CompilationCache.put_recipe]
        recorded for ``recipe`` (with its source cached), or None.

        A *recipe* is a text that fully determines a declaration (a builder's name, its
        parameters and a hash of its source code): it lets a warm start skip building
        the sympy declaration that the cache key hashes.
        """
        name = f"recipe-{cache_key(recipe)}"
        text = self._recipes.get(name)
        path = None if self.directory is None else self.directory / f"{name}.json"
        if text is None and path is not None:
            try:
                text = path.read_bytes().decode("utf-8")
            except FileNotFoundError:
                return None
            except (OSError, UnicodeDecodeError) as error:
                self._damaged(path, f"unreadable ({error})")
                return None
        if text is None:
            return None
        try:
            record = json.loads(text)
        except json.JSONDecodeError:
            record = None
        if not isinstance(record, dict) or record.get("check") != recipe_checksum(
            name, str(record.get("key"))
        ):
            if path is not None:
                self._damaged(path, "it is not a recipe record with a matching checksum")
            return None
        if self.get(str(record.get("key"))) is None:
            return None
        if path is not None and name not in self._recipes:
            mark_used(path)
        self._recipes[name] = text
        return record

    def lookup_recipe(self, recipe: str) -> KnownRecipe | None:
        """The record, key and cached source of ``recipe``, or None if any is missing."""
        record = self.get_recipe(recipe)
        if record is None:
            return None
        key = str(record.get("key"))
        source = self.get(key)
        return None if source is None else KnownRecipe(record, key, source)

    def put_recipe(self, recipe: str, record: dict[str, object]) -> None:
        """Record which cached module (``record["key"]``) ``recipe`` produced."""
        name = f"recipe-{cache_key(recipe)}"
        checked = {**record, "check": recipe_checksum(name, str(record.get("key")))}
        text = json.dumps(checked, sort_keys=True)
        self._recipes[name] = text
        self._write(f"{name}.json", text)

    def put(self, key: str, source: str) -> None:
        """Keep ``source`` under ``key``; write it to disk atomically if there is a directory."""
        self._memory[key] = source
        self._write(f"{key}.py", f"{CHECKSUM_PREFIX}{module_checksum(key, source)}\n{source}")

    def _write(self, filename: str, text: str) -> None:
        if self.directory is None:
            return
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
            with os.fdopen(handle, "w") as stream:
                stream.write(text)
            os.replace(temporary, self.directory / filename)
        except OSError:
            return  # a read-only cache directory only costs speed


_DEFAULT: CompilationCache | None = None
_REPORTED: set[Path] = set()


def load_namespace(source: str, filename: str) -> dict[str, object]:
    """Execute generated ``source`` and return its namespace."""
    namespace: dict[str, object] = {}
    exec(compile(source, filename, "exec"), namespace)
    return namespace
