"""One guard's compiled form evaluated on its own, at one configuration.

The glue's ``guard_margins`` evaluates a system's flow guards together (what a run
records). A run also checks its stop guards at every sample (and ``solve_ivp`` at every
step, as events), and a robot's record may hold channels that are a guard's margin (a
snake's wheel clearance is a self-collision guard over the wheels' pairs): each of those
is one guard, often one whose numpy form costs milliseconds (the polygon clearances of
boxes). [`CompiledGuardMargin`][hybridkit.kernels.guard_margin.CompiledGuardMargin]
runs such a guard's kernel alone, compiled once by numba (and cached on disk like every
kernel), with the inputs the kernel reads: ``q``, ``det``, the active rows, and the
collision bodies' ends, and a guard that reads parameters (a moving obstacle's centre)
its parameter source's values at the instant asked. A guard whose kernel reads the
support polygon, or a guard with no compiled form, has none
([`compiled_guard_margin`][hybridkit.kernels.guard_margin.compiled_guard_margin]
returns None) and keeps its numpy form.
"""

from __future__ import annotations

from typing import Any, TypeGuard

import numpy as np

from hybridkit.compiled.forms import CompiledTerm, NoCompiledForm
from hybridkit.errors import DimensionError, ParameterError
from hybridkit.guards.base import FlowGuard, compiled_form_of
from hybridkit.kernels.compile import compiled
from hybridkit.kernels.model_kernels import collision_ends_writer
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


class CompiledGuardMargin:
    """``guard``'s compiled margin at one configuration (see the module doc).

    Args:
        model: The compiled model the guard belongs to.
        guard: A flow (or stop) guard whose compiled form reads no support polygon.
    """

    def __init__(self, model: CompiledModel, guard: FlowGuard) -> None:
        try:
            form: CompiledTerm | None = compiled_form_of(guard)
        except NoCompiledForm as missing:  # none, or one computing other maths
            raise ParameterError(f"{guard.name!r}: {missing.reason}") from None
        if not runs_alone(form):
            raise ParameterError(f"{guard.name!r} has no compiled form that runs on its own")
        self.model, self.guard = model, guard
        self.constants = np.ascontiguousarray(form.constants, dtype=float)
        self.needs_bodies = form.needs_bodies
        self._function: Any = form.kernel
        self._kernel: Any = None
        self._ends_kernel: Any = None  # the model's compiled collision_ends, on first use
        dimension = model.dimension
        bodies = len(model.collision_body_names)
        self._masks: dict[tuple[int, ...], FloatArray] = {}  # the rows' masks, by rows
        self._support = np.zeros((1, dimension))
        self._centre = np.zeros(dimension)
        self._ends = np.zeros((max(2 * bodies, 1), dimension))
        self._work = np.zeros(max(model.n_q + model.n_w, 2 * dimension + 16))
        self._indices = np.zeros(4, dtype=np.int64)
        self._flags = np.zeros(1, dtype=np.bool_)
        self._parameters, self._parameter_count = form.parameters, form.parameter_count

    def dispatcher(self) -> Any:
        """The guard kernel's numba dispatcher (built, not compiled, on first use)."""
        return compiled(self._function)

    def warm_up(self) -> None:
        """Compile (or load) the kernel now, at ``q = 0`` with zero parameters: a live
        parameter source is not read (it may have no measurement yet)."""
        if self._kernel is None:
            self._kernel = self.dispatcher()
        extra = (np.zeros(self._parameter_count),) if self._parameters is not None else ()
        self._kernel(*self._arguments(np.zeros(self.model.n_q), 0.0, self._mask_of(())), *extra)

    def _mask_of(self, rows: tuple[int, ...]) -> FloatArray:
        """The row mask of ``rows`` (1 where active), made once per rows."""
        mask = self._masks.get(rows)
        if mask is None:
            mask = np.zeros(self.model.n_constraints)
            mask[list(rows)] = 1.0
            self._masks[rows] = mask
        return mask

    def _arguments(
        self, q: FloatArray, det: float, mask: FloatArray, ends: FloatArray | None = None
    ) -> tuple[Any, ...]:
        """The kernel's arguments at ``q`` (contiguous, of the model's length) with the
        row ``mask``, but for the parameters; ``ends`` are the bodies' ends at ``q``
        where already known."""
        if not self.needs_bodies:
            ends = self._ends
        elif ends is None:
            if self._ends_kernel is None:
                self._ends_kernel = collision_ends_writer(self.model)
            self._ends_kernel(q, self._ends)
            ends = self._ends
        return (
            q,
            float(det),
            mask,
            self.constants,
            self._support,
            self._centre,
            ends,
            self._work,
            self._indices,
            self._flags,
        )

    def __call__(
        self,
        q: FloatArray,
        det: float = 0.0,
        rows: tuple[int, ...] = (),
        t: float = 0.0,
        ends: FloatArray | None = None,
    ) -> float:
        """The margin at ``q``, with ``det`` = $\\det(\\tilde A^T \\tilde A)$ and the active
        ``rows`` of the mode (what a guard that depends on them reads), at time ``t``
        (what a guard reading parameters reads them at). ``ends``, the model's
        ``collision_ends(q)`` (C-contiguous floats), may be given where several guards
        read them at one state.

        A parameter that is not finite (a live obstacle's lost measurement) gives a NaN
        margin, as the numpy form's does, which every guard check reads as violated.

        Raises:
            DimensionError: for a ``q`` of the wrong length, or a parameter source
                giving the wrong number of values at ``t``.
        """
        if self._kernel is None:
            self._kernel = self.dispatcher()
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.model.n_q,):  # the kernel would read past a short q
            q = self.model.check_q(q)  # names the value and the length expected
        arguments = self._arguments(q, det, self._mask_of(tuple(rows)), ends)
        source = self._parameters  # a source exactly when it reads some (CompiledTerm)
        if source is None:
            return float(self._kernel(*arguments))
        p = np.ascontiguousarray(source.at(t), dtype=float)
        if p.shape != (self._parameter_count,):
            raise DimensionError(
                f"parameters of guard {self.guard.name!r} at t = {t:g} s",
                f"({self._parameter_count},)",
                p.shape,
            )
        if not np.isfinite(p).all():
            return float("nan")
        return float(self._kernel(*arguments, p))

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_kernel"] = None  # numba dispatchers: rebuilt where it is unpickled
        state["_ends_kernel"] = None
        return state


def compiled_guard_margin(model: CompiledModel, guard: FlowGuard) -> CompiledGuardMargin | None:
    """``guard``'s [`CompiledGuardMargin`][hybridkit.kernels.guard_margin.CompiledGuardMargin],
    or None where its compiled form cannot run on its own (none, or one reading the
    support polygon, or a subclass that changed its numpy maths below its form: see
    [`own_form`][hybridkit.compiled.forms.own_form])."""
    try:
        form = compiled_form_of(guard)
    except NoCompiledForm:
        return None
    return CompiledGuardMargin(model, guard) if runs_alone(form) else None


def runs_alone(form: CompiledTerm | None) -> TypeGuard[CompiledTerm]:
    """Whether a guard's compiled ``form`` can run on its own: a kernel (not a generated
    expression) that reads no support polygon."""
    return form is not None and form.kernel is not None and not form.needs_support
