"""Caching generated code in memory and on disk, keyed by a hash of the model.

Deriving and compiling a 20-link model takes seconds; loading its generated module
takes milliseconds. The key hashes the model declaration (not the derived matrices),
the code generator's version and sympy's version, so a changed model or generator never
loads stale code. Files are written atomically; a damaged file is regenerated.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import sympy

CODEGEN_VERSION = "1"


def cache_key(declaration: str) -> str:
    """The hex digest naming the generated module of ``declaration``."""
    text = f"hybridkit-codegen {CODEGEN_VERSION}\nsympy {sympy.__version__}\n{declaration}"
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
    """``$HYBRIDKIT_CACHE_DIR`` if set, else ``~/.cache/hybridkit``."""
    configured = os.environ.get("HYBRIDKIT_CACHE_DIR")
    if configured:
        return Path(configured)
    return Path.home() / ".cache" / "hybridkit"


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
        """The process-wide cache in :func:`default_cache_directory`."""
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
            source = path.read_text()
        except OSError:
            return None
        try:
            compile(source, str(path), "exec")
        except SyntaxError:
            return None
        self._memory[key] = source
        return source

    def get_recipe(self, recipe: str) -> dict[str, object] | None:
        """What :meth:`put_recipe` recorded for ``recipe`` (with its source cached), or None.

        A *recipe* is a text that fully determines a declaration (a builder's name, its
        parameters and a hash of its source code): it lets a warm start skip building
        the sympy declaration that the cache key hashes.
        """
        name = f"recipe-{cache_key(recipe)}"
        text = self._recipes.get(name)
        if text is None and self.directory is not None:
            try:
                text = (self.directory / f"{name}.json").read_text()
            except OSError:
                return None
        if text is None:
            return None
        try:
            record = json.loads(text)
        except json.JSONDecodeError:
            return None
        if not isinstance(record, dict) or self.get(str(record.get("key"))) is None:
            return None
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
        text = json.dumps(record, sort_keys=True)
        self._recipes[name] = text
        self._write(f"{name}.json", text)

    def put(self, key: str, source: str) -> None:
        """Keep ``source`` under ``key``; write it to disk atomically if there is a directory."""
        self._memory[key] = source
        self._write(f"{key}.py", source)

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


def load_namespace(source: str, filename: str) -> dict[str, object]:
    """Execute generated ``source`` and return its namespace."""
    namespace: dict[str, object] = {}
    exec(compile(source, filename, "exec"), namespace)
    return namespace
