r"""Cost functions :math:`V(q)` and their exact gradients (eqs. (5), (8), (9)).

The null-space term of eq. (5) needs :math:`\eta = (\partial V/\partial\phi)^T`; the
mode search of eq. (13) integrates :math:`V` along predictions. Terms:

- :class:`InverseDeterminantCost`, :math:`b / \det(\tilde A^T \tilde A)` (the singularity
  term of eq. (9)), with its gradient from Jacobi's formula
  :math:`\partial \det M/\partial q_k = \det M \,\mathrm{tr}(M^{-1}\partial M/\partial q_k)`,
  :math:`\partial M/\partial q_k = 2\,\mathrm{sym}(\tilde A^T \partial\tilde A/\partial q_k)`;
- :class:`ExpressionCost`, any compiled sympy expression :math:`f(q, p(t))` (the obstacle
  term of eq. (9)), with its symbolic gradient;
- :class:`SumCost`, a sum of terms.

Every cost can produce its *prediction* (:meth:`Cost.predicted`): the same cost with
its time-varying parameters predicted from what is known at :math:`t_k`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from hybridkit.batch_kinematics import BatchKinematics
from hybridkit.errors import DimensionError, ParameterError, SingularConfigurationError
from hybridkit.kinematics import ModeKinematics
from hybridkit.parameter_sources import ParameterSource, PredictionPolicy, predicted_source
from hybridkit.symbolic.compiled_function import CompiledScalarFunction
from hybridkit.validation import FloatArray, finite_float


@runtime_checkable
class Cost(Protocol):
    """A scalar cost of the configuration, mode and time."""

    @property
    def needs_derivative(self) -> bool:
        """Whether :meth:`value_and_gradient` reads ``kinematics.dA_tilde_dq``."""
        ...

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """``V``."""
        ...

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``(V, dV/dq)``; the gradient has one entry per coordinate of ``q``."""
        ...

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """``(V, dV/dq)`` of ``M`` candidates at once: shapes ``(M,)`` and ``(M, n_q)``."""
        ...

    def predicted(self, t_now: float, policy: PredictionPolicy) -> Cost:
        """This cost with its parameters predicted from ``t_now`` on."""
        ...


@dataclass(frozen=True)
class InverseDeterminantCost:
    """``weight / det(A~^T A~)``: the paper's ``b`` term of eq. (9)."""

    weight: float

    def __post_init__(self) -> None:
        if finite_float("weight", self.weight) < 0:
            raise ParameterError(f"weight must be >= 0, got {self.weight!r}")

    @property
    def needs_derivative(self) -> bool:
        """True: the gradient needs ``dA~/dq``."""
        return True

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

    def predicted(self, t_now: float, policy: PredictionPolicy) -> InverseDeterminantCost:
        """Itself: the term does not depend on time."""
        return self


@dataclass(frozen=True)
class ExpressionCost:
    """A compiled expression ``f(q, p)`` with ``p`` read from a parameter source.

    Args:
        function: From :func:`hybridkit.symbolic.compile_scalar_function`.
        parameters: Supplies ``p(t)``; must give ``function.n_parameters`` values.
        weight: A factor on value and gradient (so one compiled expression serves
            every weight).
    """

    function: CompiledScalarFunction
    parameters: ParameterSource
    weight: float = 1.0

    def __post_init__(self) -> None:
        finite_float("weight", self.weight)
        size = np.asarray(self.parameters.at(0.0)).shape
        if size != (self.function.n_parameters,):
            raise DimensionError(
                f"parameters of {self.function.name!r}", f"({self.function.n_parameters},)", size
            )

    @property
    def needs_derivative(self) -> bool:
        """False: the gradient is compiled with the expression."""
        return False

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """``weight * f(q, p(t))``."""
        return self.weight * self.function.value(kinematics.q, self.parameters.at(t))

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``weight * (f, df/dq)`` at ``(q, p(t))``."""
        value, gradient = self.function.value_and_gradient(kinematics.q, self.parameters.at(t))
        return self.weight * value, self.weight * gradient

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """``weight * (f, df/dq)`` for ``M`` configurations."""
        parameters = np.repeat(self.parameters.at(t)[:, None], batch.q.shape[0], axis=1)
        values, gradients = self.function.value_and_gradient_batch(batch.q.T, parameters)
        return self.weight * values, self.weight * gradients

    def predicted(self, t_now: float, policy: PredictionPolicy) -> ExpressionCost:
        """The same expression with its parameters predicted from ``t_now``."""
        return ExpressionCost(
            self.function, predicted_source(self.parameters, t_now, policy), self.weight
        )


@dataclass(frozen=True)
class SumCost:
    """The sum of several cost terms."""

    terms: tuple[Cost, ...]

    def __init__(self, terms: Sequence[Cost]) -> None:
        object.__setattr__(self, "terms", tuple(terms))

    @property
    def needs_derivative(self) -> bool:
        """Whether any term needs ``dA~/dq``."""
        return any(term.needs_derivative for term in self.terms)

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """The sum of the terms' values."""
        return float(sum(term.value(kinematics, t) for term in self.terms))

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """The sums of values and gradients."""
        total, gradient = 0.0, np.zeros(kinematics.q.size)
        for term in self.terms:
            value, term_gradient = term.value_and_gradient(kinematics, t)
            total += value
            gradient = gradient + term_gradient
        return total, gradient

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """The sums of the terms' batched values and gradients."""
        values, gradients = np.zeros(batch.q.shape[0]), np.zeros(batch.q.shape)
        for term in self.terms:
            term_values, term_gradients = term.value_and_gradient_batch(batch, t)
            values = values + term_values
            gradients = gradients + term_gradients
        return values, gradients

    def predicted(self, t_now: float, policy: PredictionPolicy) -> SumCost:
        """The sum of the terms' predictions."""
        return SumCost([term.predicted(t_now, policy) for term in self.terms])


@dataclass(frozen=True)
class ZeroCost:
    """``V = 0``: no sub-task (the null-space term of eq. (5) vanishes)."""

    @property
    def needs_derivative(self) -> bool:
        """False."""
        return False

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """0."""
        return 0.0

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``(0, 0)``."""
        return 0.0, np.zeros(kinematics.q.size)

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """Zeros."""
        return np.zeros(batch.q.shape[0]), np.zeros(batch.q.shape)

    def predicted(self, t_now: float, policy: PredictionPolicy) -> ZeroCost:
        """Itself."""
        return self
