r"""Small dense linear algebra for the compiled kernels, written for the sizes at hand.

Every routine works in arrays the caller allocated (no allocation in the hot loop), on
the active rows packed first (``count`` of them), and mirrors a numpy reference of the
library:

- [`gram_cholesky`][hybridkit.compiled.linear_algebra.gram_cholesky]: $\tilde A^T \tilde
  A$ of the active rows, its Cholesky factor and $\det(\tilde A^T \tilde A)$ (eq. (12);
  numpy: ``np.linalg.det``);
-
  [`smallest_largest_eigenvalues`][hybridkit.compiled.linear_algebra.smallest_largest_eigenvalues]:
  cyclic Jacobi rotations, for the singularity criterion of
  [`singular`][hybridkit.control.pseudo_inverse.PseudoInverseController.singular]
  (numpy: ``eigvalsh``);
- [`pseudo_inverse_apply`][hybridkit.compiled.linear_algebra.pseudo_inverse_apply]:
  $\tilde B^\dagger$ applied to a right-hand side through the Cholesky factor of $\tilde
  B \tilde B^T$, with the conditioning check and the SVD fallback of
  ``PseudoInverseController._apply_inverse_batch``;
- [`cholesky_solve`][hybridkit.compiled.linear_algebra.cholesky_solve]: forward and back
  substitution;
- [`lower_triangular_inverse`][hybridkit.compiled.linear_algebra.lower_triangular_inverse]:
  a Cholesky factor's inverse, for many right-hand sides without a division each.

Each allocates nothing (``kernel(allocates=False)``); the two fallbacks that call LAPACK,
[`determinant_fallback`][hybridkit.compiled.linear_algebra.determinant_fallback] and
[`pseudo_inverse_fallback`][hybridkit.compiled.linear_algebra.pseudo_inverse_fallback],
are kernels of their own that may.
"""

from __future__ import annotations

import math

import numpy as np

from hybridkit.compiled.marker import kernel
from hybridkit.validation import BoolArray, FloatArray, IntArray

WELL_CONDITIONED = 1e-8
"""The same threshold as
[`hybridkit.control.pseudo_inverse.WELL_CONDITIONED`][hybridkit.control.pseudo_inverse.WELL_CONDITIONED]."""


@kernel(allocates=False)
def cholesky_in_place(G: FloatArray, n: int) -> bool:
    """Factor ``G[:n, :n] = L L^T`` into its lower triangle; return False if not positive
    definite. The squared pivots are ``L[i, i] ** 2``."""
    for j in range(n):
        total = G[j, j]
        for k in range(j):
            total -= G[j, k] * G[j, k]
        if not total > 0.0:
            return False
        pivot = math.sqrt(total)
        G[j, j] = pivot
        for i in range(j + 1, n):
            value = G[i, j]
            for k in range(j):
                value -= G[i, k] * G[j, k]
            G[i, j] = value / pivot
    return True


@kernel(allocates=False)
def cholesky_solve(L: FloatArray, n: int, x: FloatArray) -> None:
    """Solve ``L L^T y = x`` in place (``x`` of length ``n``)."""
    for i in range(n):
        value = x[i]
        for k in range(i):
            value -= L[i, k] * x[k]
        x[i] = value / L[i, i]
    for i in range(n - 1, -1, -1):
        value = x[i]
        for k in range(i + 1, n):
            value -= L[k, i] * x[k]
        x[i] = value / L[i, i]


@kernel(allocates=False)
def lower_triangular_inverse(L: FloatArray, n: int, inverse: FloatArray) -> None:
    """``L[:n, :n]``'s inverse (lower triangular, by forward substitution) into
    ``inverse`` ``(n * n,)``, row-major; the entries above the diagonal are zero."""
    for i in range(n):
        reciprocal = 1.0 / L[i, i]
        for j in range(n):
            inverse[i * n + j] = 0.0
        inverse[i * n + i] = reciprocal
        for j in range(i):
            total = 0.0
            for k in range(j, i):
                total += L[i, k] * inverse[k * n + j]
            inverse[i * n + j] = -total * reciprocal


@kernel(allocates=False)
def gram_cholesky(At: FloatArray, count: int, G: FloatArray, L: FloatArray) -> tuple[float, bool]:
    """``G = At^T At`` over the first ``count`` rows of ``At`` (the active rows), ``L`` its
    Cholesky factor.

    Returns ``(det, factored)``: ``det`` from the pivots when ``G`` is positive definite,
    else ``np.linalg.det(G)`` (zero or negative from rounding).
    """
    n = At.shape[1]
    for i in range(n):
        for j in range(i + 1):
            total = 0.0
            for r in range(count):
                total += At[r, i] * At[r, j]
            G[i, j] = total
            G[j, i] = total
            L[i, j] = total
            L[j, i] = total
    if cholesky_in_place(L, n):
        det = 1.0
        for i in range(n):
            det *= L[i, i] * L[i, i]
        return det, True
    return determinant_fallback(G), False


@kernel
def determinant_fallback(G: FloatArray) -> float:
    """``np.linalg.det(G)``, where
    [`gram_cholesky`][hybridkit.compiled.linear_algebra.gram_cholesky] finds ``G`` not
    positive definite: LAPACK's factorisation allocates, so it is a kernel of its own and
    its allocation-free caller borrows its arrays."""
    determinant: float = np.linalg.det(G)
    return determinant


@kernel(allocates=False)
def smallest_largest_eigenvalues(G: FloatArray, work: FloatArray) -> tuple[float, float]:
    """Least and greatest eigenvalue of the symmetric ``G`` by cyclic Jacobi rotations
    (``work`` is an ``n x n`` scratch array)."""
    n = G.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = G[i, j]
    for _ in range(60):
        off = 0.0
        scale = 0.0
        for i in range(n):
            scale += work[i, i] * work[i, i]
            for j in range(i + 1, n):
                off += work[i, j] * work[i, j]
        if off <= 1e-36 * scale or off == 0.0:
            break
        for p in range(n - 1):
            for r in range(p + 1, n):
                apr = work[p, r]
                if apr == 0.0:
                    continue
                theta = (work[r, r] - work[p, p]) / (2.0 * apr)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akr = work[k, p], work[k, r]
                    work[k, p] = c * akp - s * akr
                    work[k, r] = s * akp + c * akr
                for k in range(n):
                    apk, ark = work[p, k], work[r, k]
                    work[p, k] = c * apk - s * ark
                    work[r, k] = s * apk + c * ark
    least = work[0, 0]
    greatest = work[0, 0]
    for i in range(1, n):
        least = min(least, work[i, i])
        greatest = max(greatest, work[i, i])
    return least, greatest


@kernel(allocates=False)
def pseudo_inverse_apply(
    Bt: FloatArray,
    count: int,
    right: FloatArray,
    rcond: float,
    G: FloatArray,
    result: FloatArray,
    unit: BoolArray,
    column: FloatArray,
) -> None:
    r"""$\tilde B^\dagger$ of the first ``count`` rows of ``Bt`` (the active rows)
    applied to the first ``count`` entries of ``right`` into ``result`` ``(n_phi,)``;
    ``G`` ``(m, m)``, ``unit`` (booleans, ``m``) and ``column`` (``m``) are scratch.

    Through ``B~^T (B~ B~^T)^{-1}`` when every Cholesky pivot of the Gram matrix (a unit
    pivot for a zero row) exceeds ``WELL_CONDITIONED`` times its largest diagonal entry,
    else by the SVD pseudo-inverse (``np.linalg.pinv``), as the numpy path does.
    """
    n_phi = Bt.shape[1]
    largest = 0.0
    for i in range(count):
        for j in range(i + 1):
            total = 0.0
            for c in range(n_phi):
                total += Bt[i, c] * Bt[j, c]
            G[i, j] = total
            G[j, i] = total
        largest = max(largest, G[i, i])
    for i in range(count):
        unit[i] = G[i, i] == 0.0
        if unit[i]:
            G[i, i] = 1.0
    well = cholesky_in_place(G, count)
    if well:
        for i in range(count):
            if not unit[i] and not G[i, i] * G[i, i] > WELL_CONDITIONED * largest:
                well = False
                break
    if well:
        for i in range(count):
            column[i] = right[i]
        cholesky_solve(G, count, column)
        for j in range(n_phi):
            total = 0.0
            for i in range(count):
                total += Bt[i, j] * column[i]
            result[j] = total
        return
    pseudo_inverse_fallback(Bt, count, right, rcond, result)


@kernel
def pseudo_inverse_fallback(
    Bt: FloatArray, count: int, right: FloatArray, rcond: float, result: FloatArray
) -> None:
    """The SVD pseudo-inverse (``np.linalg.pinv``) of the first ``count`` rows of ``Bt``
    applied to ``right`` into ``result``, where
    [`pseudo_inverse_apply`][hybridkit.compiled.linear_algebra.pseudo_inverse_apply]
    finds the Gram matrix ill-conditioned: the SVD allocates, so it is a kernel of its
    own."""
    inverse = np.linalg.pinv(np.ascontiguousarray(Bt[:count]), rcond)
    for j in range(Bt.shape[1]):
        total = 0.0
        for i in range(count):
            total += inverse[j, i] * right[i]
        result[j] = total


@kernel(allocates=False)
def pack_rows(
    mask: FloatArray,
    A: FloatArray,
    B: FloatArray,
    At: FloatArray,
    Bt: FloatArray,
    active_rows: IntArray,
) -> int:
    """Eq. (2)'s active rows: the rows of ``A``, ``B`` where ``mask > 0.5`` packed first
    into ``At``, ``Bt``, their indices into ``active_rows``; returns their count."""
    count = 0
    for r in range(mask.shape[0]):
        if mask[r] > 0.5:
            active_rows[count] = r
            for c in range(A.shape[1]):
                At[count, c] = A[r, c]
            for c in range(B.shape[1]):
                Bt[count, c] = B[r, c]
            count += 1
    return count
