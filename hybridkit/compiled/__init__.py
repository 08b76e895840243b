"""Compiled forms: the functions numba compiles, written once beside the numpy forms.

- [`.marker`][hybridkit.compiled.marker]: [`kernel`][hybridkit.compiled.marker.kernel],
  the mark of a function numba may compile;
- [`.forms`][hybridkit.compiled.forms]:
  [`CompiledTerm`][hybridkit.compiled.forms.CompiledTerm] and
  [`CompiledController`][hybridkit.compiled.forms.CompiledController], what a cost term,
  a flow guard or a controller hands the compiler, and the signatures of their kernels;
- [`.linear_algebra`][hybridkit.compiled.linear_algebra],
  [`.geometry`][hybridkit.compiled.geometry],
  [`.integration`][hybridkit.compiled.integration]: the kernels every term and the
  candidate loop share (Cholesky, eigenvalues, pseudo-inverse; support polygon, segment
  and box clearances; one RK4 step).

Nothing in this package imports numba ([`hybridkit.kernels`][hybridkit.kernels]
compiles).
"""

from hybridkit.compiled.forms import CompiledController, CompiledTerm
from hybridkit.compiled.marker import is_kernel, kernel

__all__ = ["CompiledController", "CompiledTerm", "is_kernel", "kernel"]
