"""The mark of a compiled form: a plain Python function that numba may compile.

A term's compiled form is an ordinary function, written beside its numpy form, checked
by ruff and mypy and runnable in Python (slowly) as it is.
[`kernel`][hybridkit.compiled.marker.kernel] marks it;
[`hybridkit.kernels.compile.compiled`][hybridkit.kernels.compile.compiled] compiles it
with numba (``cache=True``), with every marked function it calls compiled likewise, when
a system's predictions first run compiled. Nothing here imports numba: a system on the
numpy backend never loads it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

KernelFunction = TypeVar("KernelFunction", bound=Callable[..., Any])

_MARK = "__hybridkit_kernel__"


def kernel(function: KernelFunction) -> KernelFunction:
    """Mark ``function`` as compilable by numba's ``nopython`` mode (see the module doc).

    Only what numba compiles may appear in it: numbers, numpy arrays, loops, ``math``,
    and calls of other marked functions named at module level.
    """
    setattr(function, _MARK, True)
    return function


def is_kernel(value: object) -> bool:
    """Whether ``value`` is a function marked by
    [`kernel`][hybridkit.compiled.marker.kernel]."""
    return callable(value) and getattr(value, _MARK, False) is True
