r"""A cost term given as a compiled sympy expression $f(q, p(t))$.

The obstacle term of eq. (9), $a\sum_i 1/d_i$, is one: the link centres are expressions
of $q$, the obstacle centre is the run-time parameter vector $p$.
[`compile_scalar_function`][hybridkit.symbolic.compiled_function.compile_scalar_function]
differentiates it symbolically, so the gradient $\eta$ of eq. (5) is exact. Its compiled
form is the expression's own generated kernel (``function.kernel_source``), weighted by
the glue.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm, NoCompiledForm
from hybridkit.costs.base import Cost
from hybridkit.errors import DimensionError, ParameterError
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.parameters import ParameterSource, PredictionPolicy, predicted_source
from hybridkit.symbolic.compiled_function import CompiledScalarFunction
from hybridkit.validation import FloatArray, finite_float

_NO_PARAMETERS = np.zeros(0)


@dataclass(frozen=True)
class ExpressionCost(Cost):
    """A compiled expression ``weight * f(q, p)``, ``p`` read from a parameter source.

    Args:
        function: From
            [`hybridkit.symbolic.compile_scalar_function`][hybridkit.symbolic.compiled_function.compile_scalar_function].
        parameters: Supplies ``p(t)`` with ``function.n_parameters`` values; may be None
            when the function has no parameters.
        weight: A factor on value and gradient (so one compiled expression serves
            every weight).
    """

    function: CompiledScalarFunction
    parameters: ParameterSource | None = None
    weight: float = 1.0

    def __post_init__(self) -> None:
        finite_float("weight", self.weight)
        if self.parameters is None:
            if self.function.n_parameters:
                raise ParameterError(
                    f"function {self.function.name!r} has {self.function.n_parameters} "
                    "parameters: give a ParameterSource that supplies them"
                )
            return
        declared = getattr(self.parameters, "size", None)  # a live source: no value yet
        size = (declared,) if isinstance(declared, int) else np.shape(self.parameters.at(0.0))
        if size != (self.function.n_parameters,):
            raise DimensionError(
                f"parameters of {self.function.name!r}", f"({self.function.n_parameters},)", size
            )

    def compiled_terms(self) -> tuple[CompiledTerm, ...]:
        """The generated expression, ``constants = [weight]``, with its parameter source.

        Raises:
            NoCompiledForm: when the function was compiled without a kernel.
        """
        if not self.function.kernel_source:
            raise NoCompiledForm(
                f"the expression {self.function.name!r} was compiled without a kernel"
            )
        return (
            CompiledTerm(
                None, np.array([self.weight]), expression=self.function, parameters=self.parameters
            ),
        )

    def _at(self, t: float) -> FloatArray:
        return _NO_PARAMETERS if self.parameters is None else self.parameters.at(t)

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """``weight * f(q, p(t))``."""
        return self.weight * self.function.value(kinematics.q, self._at(t))

    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``weight * (f, df/dq)`` at ``(q, p(t))``."""
        value, gradient = self.function.value_and_gradient(kinematics.q, self._at(t))
        return self.weight * value, self.weight * gradient

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """``weight * (f, df/dq)`` for ``M`` configurations."""
        parameters = np.repeat(self._at(t)[:, None], batch.q.shape[0], axis=1)
        values, gradients = self.function.value_and_gradient_batch(batch.q.T, parameters)
        return self.weight * values, self.weight * gradients

    def predicted(self, t_now: float, policy: PredictionPolicy) -> ExpressionCost:
        """The same expression with its parameters predicted from ``t_now``."""
        if self.parameters is None:
            return self
        return ExpressionCost(
            self.function, predicted_source(self.parameters, t_now, policy), self.weight
        )
