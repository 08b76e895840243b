"""The base classes of guards, and the record of a violated one.

- a [`SwitchGuard`][hybridkit.guards.base.SwitchGuard] is checked once, at a switching
  instant $t_k$, on the state and the ``(source, target)`` modes, like eq. (10);
- a [`FlowGuard`][hybridkit.guards.base.FlowGuard] is checked along a flow in one mode,
  like eqs. (11) and (12): at every sample of a prediction of eq. (13), and, as a *stop
  guard* of a [`HybridSystem`][hybridkit.system.HybridSystem], along a run.

A guard subclasses one of them, gives itself a ``name`` (unique within a system: results
record margins by name) and defines ``margin``; a flow guard inherits ``margin_batch``
(a loop over ``margin``) and may override it with a vectorised form (a switch guard
likewise, over the targets of one source), and ``explain`` (nothing) and may say which
part of the robot holds the least margin: a run a stop guard ends reports it (``"links 3
and 5"``, ``"phi_2 at its lower limit"``). A flow guard with a compiled form returns it
from ``compiled_form`` ([`hybridkit.compiled.forms`][hybridkit.compiled.forms]); the
predictions of eq. (13) then run compiled. A switch guard is checked once per decision,
for every candidate at once; one with a compiled form (eq. (10)'s) is checked by its
kernel where the system runs compiled, else by ``margin_batch``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hybridkit.compiled.forms import CompiledTerm, NoCompiledForm, own_form
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.modes.space import Mode
from hybridkit.parameters import PredictionPolicy
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class GuardViolation:
    """A guard that failed: its name, its margin, when and where."""

    guard: str
    margin: float
    time: float
    where: str

    def __str__(self) -> str:
        return (
            f"{self.guard} violated, margin {self.margin:.4g} at t = {self.time:.6g} s "
            f"({self.where})"
        )


class SwitchGuard(ABC):
    """A condition on a switch ``source -> target`` at one instant.

    Attributes:
        name: What the guard checks, for reports (``"eq. (10) ..."``).
        shrinks_with_rows: True when a failure for the common rows
            ``source.active & target.active`` holds for every subset of them (eq. (10)
            does): the pruned search then skips those subsets.
    """

    name: str
    shrinks_with_rows: ClassVar[bool] = False

    @abstractmethod
    def margin(self, q: FloatArray, t: float, source: Mode, target: Mode) -> float:
        """Signed margin at the switching instant; >= 0 means allowed."""

    def margin_batch(
        self, q: FloatArray, t: float, source: Mode, targets: tuple[Mode, ...]
    ) -> FloatArray:
        """Margins of the switches ``source -> target`` for every target, ``(M,)``: a
        loop over [`margin`][hybridkit.guards.base.FlowGuard.margin]; a guard overrides
        it with a vectorised form."""
        return np.array([self.margin(q, t, source, target) for target in targets])

    def compiled_form(self) -> CompiledTerm | None:
        """This guard in compiled form (its kernel returns
        [`margin_batch`][hybridkit.guards.base.SwitchGuard.margin_batch] for all the
        targets of one decision, [`hybridkit.compiled.forms`][hybridkit.compiled.forms]),
        or None where it has none (it is then checked in numpy)."""
        return None


class FlowGuard(ABC):
    """A condition on the flow in one mode, checked at each sample.

    Attributes:
        name: What the guard checks, for reports (``"eq. (12) ..."``).
        shrinks_with_rows: True when a failure in a mode holds for every mode whose
            active rows are a subset of its rows (eqs. (11), (12) do).
    """

    name: str
    shrinks_with_rows: ClassVar[bool] = False

    @abstractmethod
    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """Signed margin at one sample; >= 0 means allowed."""

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Margins of ``M`` candidates, ``(M,)``: a loop over
        [`margin`][hybridkit.guards.base.FlowGuard.margin]."""
        return np.array([self.margin(batch.candidate(i), t) for i in range(len(batch))])

    def explain(self, kinematics: ModeKinematics, t: float) -> str:
        """Where the margin is least, for a person ("links 3 and 5"); "" if nothing to add."""
        return ""

    def compiled_form(self) -> CompiledTerm | None:
        """This guard in compiled form (its kernel returns
        [`margin`][hybridkit.guards.base.FlowGuard.margin]), or None where it has none
        (the predictions then run in numpy)."""
        return None

    def predicted(self, t_now: float, policy: PredictionPolicy) -> FlowGuard:
        """This guard with its time-varying parameters (a moving obstacle's centre)
        predicted from ``t_now`` on, as a prediction of eq. (13) checks it; itself for a
        guard without any."""
        return self


FLOW_GUARD_METHODS = ("margin", "margin_batch")
"""The methods whose maths a flow guard's compiled form reproduces."""


SWITCH_GUARD_METHODS = ("margin", "margin_batch")
"""The methods whose maths a switch guard's compiled form reproduces."""


def switch_form_of(guard: SwitchGuard) -> CompiledTerm | None:
    """``guard.compiled_form()``, or None where it has none or where a subclass changed
    its numpy maths below the class that wrote the form (see
    [`own_form`][hybridkit.compiled.forms.own_form]): such a guard is checked in numpy."""
    try:
        form: CompiledTerm = own_form(guard, "compiled_form", SWITCH_GUARD_METHODS, "switch guard")
    except NoCompiledForm:
        return None
    return form


def compiled_form_of(guard: FlowGuard) -> CompiledTerm:
    """``guard.compiled_form()``, or
    [`NoCompiledForm`][hybridkit.compiled.forms.NoCompiledForm] naming the guard (see
    [`own_form`][hybridkit.compiled.forms.own_form])."""
    form: CompiledTerm = own_form(guard, "compiled_form", FLOW_GUARD_METHODS, "flow guard")
    return form
