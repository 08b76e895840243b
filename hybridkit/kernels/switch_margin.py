"""A switch guard's compiled form, run for every candidate of a decision in one call.

A decision checks the switch guards of every candidate at the decision instant (eq.
(10)'s common support polygon, one hull per candidate): in numpy that is a vectorised
march over all the candidates' polygons, milliseconds for a ten-link snake's 466 modes.
[`CompiledSwitchMargins`][hybridkit.kernels.switch_margin.CompiledSwitchMargins] runs the
guard's kernel ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], switch guard)
once over all of them, compiled by numba and cached on disk like every kernel, with the
support points and the centre of gravity at ``q`` from the model. A guard without a
compiled form, or one whose form reads the collision bodies or parameters, has none
([`compiled_switch_margins`][hybridkit.kernels.switch_margin.compiled_switch_margins]
returns None) and keeps its numpy ``margin_batch``.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Callable
from typing import Any, TypeGuard

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.errors import ParameterError
from hybridkit.guards.base import SwitchGuard, switch_form_of
from hybridkit.kernels.compile import compiled, dispatchers
from hybridkit.kernels.numba_cache import is_cached, repair
from hybridkit.kinematics.batch import row_masks
from hybridkit.modes.space import Mode
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


class CompiledSwitchMargins:
    """``guard``'s compiled margins of ``source -> target`` for many targets at once.

    Args:
        model: The compiled model the guard belongs to.
        guard: A switch guard whose compiled form reads neither collision bodies nor
            parameters (see
            [`compiled_switch_margins`][hybridkit.kernels.switch_margin.compiled_switch_margins]).
    """

    def __init__(self, model: CompiledModel, guard: SwitchGuard) -> None:
        form = switch_form_of(guard)
        if not runs_alone(form):
            raise ParameterError(f"{guard.name!r} has no compiled switch form that runs alone")
        self.model, self.name = model, guard.name  # not the guard: it may be forgotten
        self.constants = np.ascontiguousarray(form.constants, dtype=float)
        self.needs_support = form.needs_support
        self._function: Any = form.kernel
        self._kernel: Any = None
        points, dimension = len(model.support_point_rows), model.dimension
        self._support = np.zeros((max(points, 1), dimension))
        self._centre = np.zeros(dimension)
        self._work = np.zeros(model.n_constraints + 2 * dimension + 16)
        self._indices = np.zeros(4 * points + 4, dtype=np.int64)
        self._flags = np.zeros(max(points, 1), dtype=np.bool_)

    def dispatcher(self) -> Any:
        """The guard kernel's numba dispatcher (built, not compiled, on first use)."""
        return compiled(self._function)

    def is_cached(self) -> bool:
        """Whether numba's on-disk cache holds the kernel (nothing is compiled)."""
        return is_cached(self.dispatcher())

    def warm_up(self) -> None:
        """Compile (or load) the kernel now, on one dummy switch at ``q = 0``."""
        rows = self.model.n_constraints
        with np.errstate(all="ignore"):
            self._run(np.zeros(self.model.n_q), np.ones(rows), np.ones((1, rows)))

    def __call__(self, q: FloatArray, source: Mode, targets: tuple[Mode, ...]) -> FloatArray:
        """The margins of ``source -> target`` for every target, ``(M,)``."""
        if not targets:
            return np.zeros(0)
        n_rows = self.model.n_constraints
        return self._run(
            np.ascontiguousarray(q, dtype=float),
            row_masks((source,), n_rows)[0],
            row_masks(targets, n_rows),
        )

    def _run(self, q: FloatArray, source_mask: FloatArray, target_masks: FloatArray) -> FloatArray:
        if self._kernel is None:
            self._kernel = self.dispatcher()
            repair([self._kernel, *dispatchers()])  # a damaged cache file: compiled again
        if self.needs_support and len(self.model.support_point_rows):
            self._support[:] = self.model.unchecked.support_points(q)
            self._centre[:] = self.model.unchecked.center_of_gravity(q)
        out = np.zeros(target_masks.shape[0])
        self._kernel(
            q,
            self._support,
            self._centre,
            source_mask,
            target_masks,
            self.constants,
            out,
            self._work,
            self._indices,
            self._flags,
        )
        return out


_RUNNERS: dict[tuple[str, int], tuple[Callable[[], object], CompiledSwitchMargins | None]] = {}


def compiled_switch_margins(
    model: CompiledModel, guard: SwitchGuard
) -> CompiledSwitchMargins | None:
    """The [`CompiledSwitchMargins`][hybridkit.kernels.switch_margin.CompiledSwitchMargins]
    of ``guard`` (built once per guard object, and forgotten with it), or None where its
    compiled form is missing or reads collision bodies or parameters."""
    memo = (model.key, id(guard))
    found = _RUNNERS.get(memo)
    if found is not None and found[0]() is guard:
        return found[1]
    runner = CompiledSwitchMargins(model, guard) if runs_alone(switch_form_of(guard)) else None
    try:
        reference: Callable[[], object] = weakref.ref(guard)
        weakref.finalize(guard, _RUNNERS.pop, memo, None)  # a sweep's guards do not pile up
    except TypeError:  # a guard with __slots__ and no __weakref__: kept, so its id stays
        reference = functools.partial(_same, guard)
    _RUNNERS[memo] = (reference, runner)
    return runner


def _same(guard: SwitchGuard) -> SwitchGuard:
    return guard


def runs_alone(form: CompiledTerm | None) -> TypeGuard[CompiledTerm]:
    """Whether a switch guard's compiled ``form`` can run here: one that reads neither
    collision bodies nor parameters."""
    return form is not None and not form.needs_bodies and form.parameters is None
