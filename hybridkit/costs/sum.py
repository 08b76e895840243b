"""A cost that is the sum of several terms (eq. (9) is one of two)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.costs.base import Cost, compiled_terms_of
from hybridkit.errors import ParameterError
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.parameters import PredictionPolicy
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class SumCost(Cost):
    """The sum of several cost terms.

    Raises:
        ParameterError: if a term is not a [`Cost`][hybridkit.costs.base.Cost].
    """

    terms: tuple[Cost, ...]

    def __init__(self, terms: Sequence[Cost]) -> None:
        terms = tuple(terms)
        for index, term in enumerate(terms):
            if not isinstance(term, Cost):
                raise ParameterError(
                    f"term {index} of SumCost is a {type(term).__name__}, expected a "
                    "hybridkit.Cost (subclass it and define value_and_gradient)"
                )
        object.__setattr__(self, "terms", terms)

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

    def compiled_terms(self) -> tuple[CompiledTerm, ...]:
        """Every term's compiled terms, in order (raises
        [`NoCompiledForm`][hybridkit.compiled.forms.NoCompiledForm] naming a term
        without one)."""
        return tuple(form for term in self.terms for form in compiled_terms_of(term))

    def predicted(self, t_now: float, policy: PredictionPolicy) -> SumCost:
        """The sum of the terms' predictions."""
        return SumCost([term.predicted(t_now, policy) for term in self.terms])
