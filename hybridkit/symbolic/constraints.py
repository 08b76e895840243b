"""The symbolic matrices of eq. (1), as a model derives them:
[`SymbolicConstraints`][hybridkit.symbolic.constraints.SymbolicConstraints]."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class SymbolicConstraints:
    """The symbolic matrices of eq. (1): ``A(q) w' = B(q) phi'``.

    Attributes:
        A: ``m x len(w)`` matrix.
        B: ``m x len(phi)`` matrix.
        dA_dq: ``m x len(w) x len(q)`` array, ``dA_dq[i, j, k] = d A[i, j] / d q[k]``.
    """

    A: sp.Matrix
    B: sp.Matrix
    dA_dq: sp.Array
