"""Compiled forms: the functions numba compiles, written once beside the numpy forms.

- :mod:`.marker`: :func:`kernel`, the mark of a function numba may compile;
- :mod:`.forms`: :class:`CompiledTerm` and :class:`CompiledController`, what a cost term,
  a flow guard or a controller hands the compiler, and the signatures of their kernels;
- :mod:`.linear_algebra`, :mod:`.geometry`, :mod:`.integration`: the kernels every term
  and the candidate loop share (Cholesky, eigenvalues, pseudo-inverse; support polygon,
  segment and box clearances; one RK4 step).

Nothing in this package imports numba (:mod:`hybridkit.kernels` compiles).
"""

from hybridkit.compiled.forms import CompiledController, CompiledTerm
from hybridkit.compiled.marker import is_kernel, kernel

__all__ = ["CompiledController", "CompiledTerm", "is_kernel", "kernel"]
