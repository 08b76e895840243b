"""Compiling marked functions with numba, and fingerprinting what was compiled.

[`compiled`][hybridkit.kernels.compile.compiled] turns a function marked by
[`hybridkit.compiled.kernel`][hybridkit.compiled.marker.kernel] into a numba dispatcher
(``nopython``, with [`numba_options`][hybridkit.kernels.compile.numba_options]). The
marked functions it calls by a module-level name are compiled first and put in its
place, so a kernel written as plain Python calls compiled code once compiled, and plain
Python before. numba caches each one beside its own source file (or in numba's user-wide
cache where that folder cannot be written).

numba's cache trusts an entry while the function's own file is unchanged: it sees
neither a change in a callee's file, whose code is compiled into the caller's, nor the
options that compiled it. So a marked function is cached under its name and a hash of
its options and, with callees,
[`sources_fingerprint`][hybridkit.kernels.compile.sources_fingerprint] of itself and
everything it calls (``support_polygon_kernel__<hash>``): a changed callee or option
gives a new entry, compiled afresh. A generated module's key includes the same
fingerprint of every function it calls.
"""

from __future__ import annotations

import hashlib
import inspect
import types
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hybridkit.compiled import marker
from hybridkit.compiled.marker import is_kernel
from hybridkit.errors import ParameterError

_COMPILED: dict[Callable[..., Any], Any] = {}

REFERENCE_COUNTING = "_nrt"
"""numba's option that compiles a function with (True) or without (False) its runtime's
reference counting: underscored, yet numba's own answer to reference counts it cannot
prune (numba issue 2350), and an option of every numba release since 2015."""


def numba_options(allocates: bool) -> dict[str, Any]:
    """numba's options for a kernel, generated or marked: cached on disk, and compiled
    without reference counting where it ``allocates`` no array.

    numba counts references to every array a function receives, at its entry and at each
    exit, and cannot prune them where the function calls another that may raise (every
    call of a compiled function, to numba): two atomic operations per array argument per
    call, which were 40 % of the time of a ten-link snake's predictions (``perf``, the
    exhaustive decision). A function that allocates nothing borrows its arguments as C
    does. The option is always given, so that no kernel inherits its caller's (numba
    compiles a callee with its caller's options where its own do not say)."""
    return {"cache": True, REFERENCE_COUNTING: allocates}


def decorator(allocates: bool) -> str:
    """The decorator line of a generated function, with
    [`numba_options`][hybridkit.kernels.compile.numba_options]."""
    options = numba_options(allocates)
    return "@njit(" + ", ".join(f"{name}={value!r}" for name, value in options.items()) + ")"


def _callees(function: Callable[..., Any]) -> Iterator[tuple[str, Callable[..., Any]]]:
    """The marked functions ``function`` names at module level (in its code and in the
    code objects nested in it)."""
    code = getattr(function, "__code__", None)
    if code is None:
        return
    stack, names = [code], set()
    while stack:
        current = stack.pop()
        names.update(current.co_names)
        stack.extend(c for c in current.co_consts if isinstance(c, types.CodeType))
    scope = function.__globals__
    for name in sorted(names):
        value = scope.get(name)
        if value is not function and callable(value) and is_kernel(value):
            yield name, value


def closure(functions: Iterable[Callable[..., Any]]) -> list[Callable[..., Any]]:
    """``functions`` and every marked function they call, each once, callees first."""
    ordered: list[Callable[..., Any]] = []
    seen: set[int] = set()

    def visit(function: Callable[..., Any], path: tuple[str, ...]) -> None:
        if id(function) in seen:
            return
        name = getattr(function, "__qualname__", repr(function))
        if name in path:
            raise ParameterError(f"kernel {name} calls itself through {' -> '.join(path)}")
        for _, callee in _callees(function):
            visit(callee, (*path, name))
        seen.add(id(function))
        ordered.append(function)

    for function in functions:
        visit(function, ())
    return ordered


def compiled(function: Callable[..., Any]) -> Any:
    """The numba dispatcher of the marked ``function`` (built once per process)."""
    found = _COMPILED.get(function)
    if found is not None:
        return found
    if not is_kernel(function):
        name = getattr(function, "__qualname__", repr(function))
        raise ParameterError(
            f"{name} is not marked as a kernel (decorate it with hybridkit.kernel)"
        )
    import numba

    scope = dict(function.__globals__)
    callees = list(_callees(function))
    for name, callee in callees:
        scope[name] = compiled(callee)
    copy = types.FunctionType(
        function.__code__, scope, function.__name__, function.__defaults__, function.__closure__
    )
    # numba names a cache entry by the function's qualified name and trusts it while
    # the function's own file is unchanged, whatever options compiled it; the callees'
    # code is compiled into it, so a function is cached under a name that carries the
    # hash of its options and of its callees' sources
    options = numba_options(marker.allocates(function))
    identity = repr(sorted(options.items())) + (sources_fingerprint([function]) if callees else "")
    digest = hashlib.sha256(identity.encode()).hexdigest()[:12]
    copy.__qualname__ = f"{function.__qualname__}__{digest}"
    copy.__module__ = function.__module__
    copy.__doc__ = function.__doc__
    dispatcher = numba.njit(**options)(copy)
    _COMPILED[function] = dispatcher
    return dispatcher


def dispatchers() -> list[Any]:
    """Every dispatcher [`compiled`][hybridkit.kernels.compile.compiled] built in this
    process."""
    return list(_COMPILED.values())


def sources_fingerprint(functions: Iterable[Callable[..., Any]]) -> str:
    """A hash of the source of ``functions`` and of everything they call."""
    digest = hashlib.sha256()
    for function in closure(functions):
        digest.update(f"{function.__module__}.{function.__qualname__}\n".encode())
        try:
            digest.update(inspect.getsource(function).encode())
        except (OSError, TypeError):  # no source to read: its code is the next best thing
            digest.update(function.__code__.co_code)
    return digest.hexdigest()[:16]
