r"""The singularity term of eq. (9): $b / \det(\tilde A^T \tilde A)$.

Its gradient comes from Jacobi's formula, $\partial \det M/\partial q_k = \det M
\,\mathrm{tr}(M^{-1}\partial M/\partial q_k)$ with $M = \tilde A^T \tilde A$ and
$\partial M/\partial q_k = 2\,\mathrm{sym}(\tilde A^T \partial\tilde A/\partial q_k)$.

[`inverse_determinant_kernel`][inverse_determinant_kernel] is its compiled form: the
same formula, with $M^{-1}\tilde A^T = L^{-T} L^{-1} \tilde A^T$ from the Cholesky factor
$L$ of $M$ the candidate loop already holds ($L^{-1}$ formed once per evaluation, so the
rows need no division).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.linear_algebra import lower_triangular_inverse
from hybridkit.compiled.marker import kernel
from hybridkit.costs.base import Cost
from hybridkit.errors import ParameterError, SingularConfigurationError
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.validation import FloatArray, IntArray, non_negative_float


@dataclass(frozen=True)
class InverseDeterminantCost(Cost):
    """``weight / det(A~^T A~)``: the paper's ``b`` term of eq. (9).

    Args:
        weight: The paper's ``b`` >= 0 (see ``docs/modelling.md`` on choosing it).
    """

    weight: float

    def __post_init__(self) -> None:
        non_negative_float("weight", self.weight)

    @property
    def needs_derivative(self) -> bool:
        """True: the gradient needs ``dA~/dq``."""
        return True

    def compiled_terms(self) -> tuple[CompiledTerm, ...]:
        """[`inverse_determinant_kernel`][inverse_determinant_kernel] with ``constants =
        [weight]``."""
        return (CompiledTerm(inverse_determinant_kernel, np.array([self.weight])),)

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """``weight / det(A~^T A~)`` (infinite at a singular configuration)."""
        if kinematics.det <= 0.0:
            return np.inf
        return self.weight / kinematics.det

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """Value and the Jacobi-formula gradient.

        Raises:
            SingularConfigurationError: where ``det(A~^T A~) <= 0``.
        """
        if kinematics.dA_tilde_dq is None:
            raise ParameterError(
                "InverseDeterminantCost needs dA~/dq: evaluate the mode with with_derivative=True"
            )
        A = kinematics.A_tilde
        gram = A.T @ A
        if kinematics.det <= 0.0:
            raise SingularConfigurationError(kinematics.mode, kinematics.det, kinematics.sigma_min)
        # tr(M^-1 dM_k) with dM_k = A^T dA_k + dA_k^T A  ->  2 tr(M^-1 A^T dA_k)
        solved = np.linalg.solve(gram, A.T)  # M^-1 A^T, shape (n_w, m)
        trace = 2.0 * np.einsum("wm,mwk->k", solved, kinematics.dA_tilde_dq)
        value = self.weight / kinematics.det
        return value, -value * trace

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """Values and gradients of ``M`` candidates; a non-positive det gives inf and 0."""
        A = batch.A_tilde
        if batch.dA_tilde_dq is None:
            raise ParameterError("InverseDeterminantCost needs dA~/dq in the batch")
        regular = batch.det > 0.0
        gram = np.einsum("kmi,kmj->kij", A, A)
        gram[~regular] = np.eye(gram.shape[1])
        solved = np.linalg.solve(gram, np.swapaxes(A, 1, 2))  # (M, n_w, m)
        trace = 2.0 * np.einsum("kwm,kmwq->kq", solved, batch.dA_tilde_dq)
        values = np.where(regular, self.weight / np.where(regular, batch.det, 1.0), np.inf)
        gradients = np.where(regular[:, None], -values[:, None] * trace, 0.0)
        return values, gradients


@kernel(allocates=False)
def inverse_determinant_kernel(
    q: FloatArray,
    p: FloatArray,
    constants: FloatArray,
    count: int,
    active_rows: IntArray,
    At: FloatArray,
    det: float,
    factored: bool,
    L: FloatArray,
    dA: FloatArray,
    gradient: FloatArray,
    work: FloatArray,
) -> float:
    """The compiled form ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], cost
    term): ``constants = [weight]``; infinite where ``M`` is not positive definite
    (gradient untouched)."""
    if not (factored and det > 0.0):
        return np.inf
    n_q, n_w = q.shape[0], At.shape[1]
    term: float = constants[0] / det
    trace = work[:n_q]  # tr(M^-1 A^T dA_k) / 1, accumulated row by row
    half = work[n_q : n_q + n_w]  # L^-1 a_r
    column = work[n_q + n_w : n_q + 2 * n_w]  # M^-1 a_r = L^-T L^-1 a_r
    inverse = work[n_q + 2 * n_w : n_q + n_w * (n_w + 2)]  # L^-1, row-major, once
    lower_triangular_inverse(L, n_w, inverse)
    for k in range(n_q):
        trace[k] = 0.0
    for r in range(count):
        for i in range(n_w):
            total = 0.0
            for j in range(i + 1):
                total += inverse[i * n_w + j] * At[r, j]
            half[i] = total
        for i in range(n_w):
            total = 0.0
            for j in range(i, n_w):
                total += inverse[j * n_w + i] * half[j]
            column[i] = total
        row = active_rows[r]
        for w in range(n_w):
            weight = column[w]
            for k in range(n_q):
                trace[k] += weight * dA[row, w, k]
    for k in range(n_q):
        gradient[k] -= term * 2.0 * trace[k]
    return term
