r"""The base class of every cost $V(q)$ (eqs. (5), (8), (9), (13)).

A cost defines one method,
[`Cost.value_and_gradient`][hybridkit.costs.base.Cost.value_and_gradient], for one
candidate mode at one configuration; the base class supplies the rest:

- [`Cost.value`][hybridkit.costs.base.Cost.value] (the value of
  [`Cost.value_and_gradient`][hybridkit.costs.base.Cost.value_and_gradient]);
- [`Cost.value_and_gradient_batch`][hybridkit.costs.base.Cost.value_and_gradient_batch],
  which the batched prediction of eq. (13) calls for ``M`` candidates at once (a loop
  over the scalar method; a cost overrides it with a vectorised form where speed
  matters);
- [`Cost.predicted`][hybridkit.costs.base.Cost.predicted] (the cost itself: no
  time-varying parameters);
- [`Cost.needs_derivative`][hybridkit.costs.base.Cost.needs_derivative] (False: the
  gradient does not read ``dA~/dq``);
- [`Cost.compiled_terms`][hybridkit.costs.base.Cost.compiled_terms] (None: no compiled
  form, the numpy path runs). A cost with a compiled form returns its kernel and
  constants ([`hybridkit.compiled.forms`][hybridkit.compiled.forms]).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from hybridkit.compiled.forms import CompiledTerm, own_form
from hybridkit.errors import SingularConfigurationError
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.parameters import PredictionPolicy
from hybridkit.validation import FloatArray


class Cost(ABC):
    """A scalar cost of the configuration, the mode and the time (see the module doc)."""

    @property
    def needs_derivative(self) -> bool:
        """Whether [`value_and_gradient`][hybridkit.costs.base.Cost.value_and_gradient]
        reads ``kinematics.dA_tilde_dq``."""
        return False

    @abstractmethod
    def value_and_gradient(self, kinematics: ModeKinematics, t: float) -> tuple[float, FloatArray]:
        """``(V, dV/dq)`` at ``kinematics.q`` in ``kinematics.mode`` and time ``t``.

        The gradient has one entry per coordinate of ``q``.
        """

    def value(self, kinematics: ModeKinematics, t: float) -> float:
        """``V`` alone."""
        return self.value_and_gradient(kinematics, t)[0]

    def value_and_gradient_batch(
        self, batch: BatchKinematics, t: float
    ) -> tuple[FloatArray, FloatArray]:
        """``(V, dV/dq)`` of ``M`` candidates: shapes ``(M,)`` and ``(M, n_q)``.

        Loops over [`value_and_gradient`][hybridkit.costs.base.Cost.value_and_gradient].
        A candidate whose scalar method raises
        [`SingularConfigurationError`][hybridkit.errors.SingularConfigurationError] gets
        ``V = inf`` and a zero gradient (the predictor rejects it as singular).
        """
        values = np.empty(len(batch))
        gradients = np.empty(batch.q.shape)
        for index in range(len(batch)):
            try:
                values[index], gradients[index] = self.value_and_gradient(batch.candidate(index), t)
            except SingularConfigurationError:
                values[index], gradients[index] = np.inf, 0.0
        return values, gradients

    def compiled_terms(self) -> tuple[CompiledTerm, ...] | None:
        """This cost in compiled form: one
        [`CompiledTerm`][hybridkit.compiled.forms.CompiledTerm] per term (none for a
        cost that adds nothing), or None where it has no compiled form.

        The compiled form must compute what
        [`value_and_gradient`][hybridkit.costs.base.Cost.value_and_gradient] computes;
        the kernels' tests hold the library's own terms to 1e-9 of it.
        """
        return None

    def predicted(self, t_now: float, policy: PredictionPolicy) -> Cost:
        """This cost with its time-varying parameters predicted from ``t_now`` on.

        Itself, for a cost without time-varying parameters.
        """
        return self


COST_METHODS = ("value_and_gradient", "value_and_gradient_batch", "value", "needs_derivative")
"""The methods whose maths a cost's compiled form reproduces."""


def compiled_terms_of(cost: Cost) -> tuple[CompiledTerm, ...]:
    """``cost.compiled_terms()``, or
    [`NoCompiledForm`][hybridkit.compiled.forms.NoCompiledForm] naming the cost (see
    [`own_form`][hybridkit.compiled.forms.own_form])."""
    terms: tuple[CompiledTerm, ...] = own_form(cost, "compiled_terms", COST_METHODS, "cost term")
    return terms
