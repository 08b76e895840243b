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
from typing import Any, TypeVar, overload

from hybridkit.errors import ParameterError

KernelFunction = TypeVar("KernelFunction", bound=Callable[..., Any])

_MARK = "__hybridkit_kernel__"
_ALLOCATES = "__hybridkit_kernel_allocates__"


@overload
def kernel(function: KernelFunction, /) -> KernelFunction: ...


@overload
def kernel(*, allocates: bool = True) -> Callable[[KernelFunction], KernelFunction]: ...


def kernel(
    function: KernelFunction | None = None, /, *, allocates: bool = True
) -> KernelFunction | Callable[[KernelFunction], KernelFunction]:
    """Mark ``function`` as compilable by numba's ``nopython`` mode (see the module doc):
    ``@kernel``, or ``@kernel(allocates=False)``.

    Only what numba compiles may appear in it: numbers, numpy arrays, loops, ``math``,
    and calls of other marked functions named at module level.

    ``allocates=False`` declares that the function creates no array and keeps none: it
    reads and writes the arrays its caller passes (and views of them) and returns
    numbers. numba then compiles it without its runtime's reference counting, its array
    arguments borrowed from the caller
    ([`numba_options`][hybridkit.kernels.compile.numba_options]): every call of a
    function with array arguments otherwise pays two atomic operations per array, which
    were 40 % of a ten-link snake's predictions. numba refuses to compile an allocation
    in such a function (a typing error naming the numpy function, ``zeros`` or ``det``):
    leave it allocating, or move the allocation into a marked function of its own (as
    [`gram_cholesky`][hybridkit.compiled.linear_algebra.gram_cholesky] calls
    [`determinant_fallback`][hybridkit.compiled.linear_algebra.determinant_fallback]).
    """

    if not isinstance(allocates, bool):
        raise ParameterError(f"kernel(allocates=...) must be True or False, got {allocates!r}")

    def mark(marked: KernelFunction) -> KernelFunction:
        setattr(marked, _MARK, True)
        setattr(marked, _ALLOCATES, allocates)
        return marked

    return mark if function is None else mark(function)


def is_kernel(value: object) -> bool:
    """Whether ``value`` is a function marked by
    [`kernel`][hybridkit.compiled.marker.kernel]."""
    return callable(value) and getattr(value, _MARK, False) is True


def allocates(value: object) -> bool:
    """Whether the marked ``value`` may allocate arrays (the default), rather than being
    marked ``kernel(allocates=False)``."""
    return getattr(value, _ALLOCATES, True) is not False
