r"""What a term hands the compiler: its kernel and its constants
([`CompiledTerm`][hybridkit.compiled.forms.CompiledTerm]).

A cost, a guard or a controller offers its compiled form through one method, beside its
numpy form (``Cost.compiled_terms``, ``FlowGuard.compiled_form``,
``SwitchGuard.compiled_form``, ``PseudoInverseController.compiled_form``); None means it
has none, and the numpy path runs
([`hybridkit.HybridSystem.backend_report`][hybridkit.system.HybridSystem.backend_report]
names it). The kernels compose the forms of one system into one candidate loop
([`hybridkit.kernels.module_source`][hybridkit.kernels.module_source]); the constants
are run-time arguments, so one compiled module serves every scene of the same structure.

Each kernel is a function marked by [`kernel`][hybridkit.compiled.marker.kernel], with
one of these signatures (arrays are numpy ``float64`` unless said; ``n_w``, ``n_phi``,
``n_q`` as in the model):

**Cost term** ``kernel(q, p, constants, count, active_rows, A_tilde, det, factored, L,
dA, gradient, work) -> float``: the term's value at ``q`` (its weight included) and its
gradient *added* into ``gradient`` ``(n_q,)``. ``p`` is the term's own slice of the
predicted parameters, ``constants`` its own slice of the constants. The rest describe
the mode at ``q`` (eq. (2)): ``count`` active rows, their indices ``active_rows``
(int64), ``A_tilde`` with the active rows packed first ``(m, n_w)``, ``det`` =
$\det(\tilde A^T\tilde A)$, ``factored`` whether ``L`` ``(n_w, n_w)`` holds its Cholesky
factor, ``dA`` ``(m, n_w, n_q)`` the derivative of ``A`` (filled only when the cost's
``needs_derivative``). ``work`` is scratch of at least ``n_q + n_w (n_w + 2)`` entries.

**Flow guard** ``kernel(q, det, mask, constants, support, centre, ends, work, indices,
flags) -> float``: the guard's margin (>= 0 allowed). ``mask`` ``(m,)`` is 1.0 on the
active rows; ``support`` ``(P, d)`` and ``centre`` ``(d,)`` the support points and the
centre of gravity at ``q`` (filled when the form ``needs_support``), ``ends`` ``(2 N,
d)`` the collision bodies' start then end points (when it ``needs_bodies``); ``work``
(float, at least ``2 d + 16``), ``indices`` (int64, at least ``4 P + 4``) and ``flags``
(bool, at least ``P``) are scratch. A guard that reads time-varying parameters (a moving
obstacle's predicted centre: ``parameter_count`` values from ``parameters``) gets its
slice of them as one more, last argument ``p``.

**Switch guard** ``kernel(q, support, centre, source_mask, target_masks, constants, out,
work, indices, flags) -> None``: the margins of the switches from the mode of
``source_mask`` ``(m,)`` to each mode of ``target_masks`` ``(M, m)`` (1.0 on the active
rows) into ``out`` ``(M,)``, at one configuration ``q``: one call per decision for all
its candidates. ``support``, ``centre``, ``indices`` and ``flags`` as for a flow guard
(the support points filled when the form ``needs_support``), ``work`` at least ``m + 2 d
+ 16`` entries; a switch form reads no collision bodies and no parameters.

A cost term may instead be a generated expression (``expression``, with its parameter
source): the glue calls its generated ``value_and_gradient`` kernel, with the table of
sines and cosines it reads (the model's where that holds them), and weights it by
``constants[0]``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hybridkit.compiled.marker import is_kernel
from hybridkit.errors import ParameterError
from hybridkit.validation import FloatArray


class GeneratedExpression(Protocol):
    """What the glue reads of a generated scalar expression
    ([`CompiledScalarFunction`][hybridkit.symbolic.compiled_function.CompiledScalarFunction])."""

    @property
    def name(self) -> str: ...
    @property
    def key(self) -> str: ...
    @property
    def kernel_source(self) -> str: ...
    @property
    def n_parameters(self) -> int: ...
    @property
    def trig_arguments(self) -> tuple[str, ...]: ...


class ParameterValues(Protocol):
    """A source of an expression's parameters over time
    ([`ParameterSource`][hybridkit.parameters.ParameterSource])."""

    def at(self, t: float) -> Any: ...


@dataclass(frozen=True)
class CompiledTerm:
    """One cost term, flow guard or switch guard in compiled form (see the module doc).

    Attributes:
        kernel: The marked function of the term's signature; None for an expression.
        constants: The values it reads, concatenated (weights, limits, model data); an
            infinite limit is allowed, NaN is not.
        needs_support: A guard reads the support points and the centre of gravity.
        needs_bodies: A guard reads the collision bodies' end points.
        expression: A generated scalar expression to compile instead of a kernel.
        parameters: The expression's (or a guard kernel's) parameter source (None
            without parameters).
        parameter_count: How many parameters a guard kernel reads from ``parameters``
            (0: none; an expression's count is its own).
    """

    kernel: Callable[..., Any] | None
    constants: FloatArray = field(default_factory=lambda: np.zeros(0))
    needs_support: bool = False
    needs_bodies: bool = False
    expression: GeneratedExpression | None = None
    parameters: ParameterValues | None = None
    parameter_count: int = 0

    def __post_init__(self) -> None:
        if (self.kernel is None) == (self.expression is None):
            raise ParameterError("a compiled term has exactly one of kernel and expression")
        if self.kernel is not None and (self.parameter_count > 0) != (self.parameters is not None):
            raise ParameterError(
                f"a compiled kernel term reads parameter_count = {self.parameter_count} "
                "parameters: expected a parameter source exactly when it reads some"
            )
        if self.kernel is not None and not is_kernel(self.kernel):
            name = getattr(self.kernel, "__qualname__", repr(self.kernel))
            raise ParameterError(
                f"the compiled form's kernel {name} is not marked: decorate it with "
                "hybridkit.kernel"
            )
        constants = np.asarray(self.constants, dtype=float).ravel()
        if np.any(np.isnan(constants)):
            raise ParameterError(f"a compiled term's constants must not be NaN, got {constants}")
        object.__setattr__(self, "constants", constants)

    @property
    def name(self) -> str:
        """The kernel's qualified name, or the expression's."""
        if self.expression is not None:
            return f"expression {self.expression.name}"
        return (
            f"{getattr(self.kernel, '__module__', '?')}.{getattr(self.kernel, '__qualname__', '?')}"
        )


@dataclass(frozen=True)
class CompiledController:
    """A controller in compiled form: eq. (5) and its singularity criterion.

    Attributes:
        control: ``control(A_tilde, B_tilde, count, v, gradient, k_n, rcond, right, G,
            unit, packed, u)``: ``u`` of eq. (5) into ``u`` ``(n_phi,)``, from the packed
            active rows, the tracking input ``v`` and the cost's gradient; ``right``,
            ``G``, ``unit``, ``packed`` are scratch.
        singular: ``singular(count, det, G, rcond, work) -> bool``: the criterion, from
            ``G = A~^T A~`` ``(n_w, n_w)``; ``work`` is ``(n_w, n_w)`` scratch.
        k_n: The null-space gain.
        rcond: The singularity threshold.
    """

    control: Callable[..., Any]
    singular: Callable[..., Any]
    k_n: float
    rcond: float


class NoCompiledForm(Exception):  # noqa: N818 - an answer, caught in one place
    """A term has no compiled form; ``reason`` names it (caught where the backend is
    resolved,
    [`hybridkit.HybridSystem.backend_report`][hybridkit.system.HybridSystem.backend_report])."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def own_form(term: object, form_method: str, numpy_methods: tuple[str, ...], kind: str) -> Any:
    """``term.<form_method>()``, or
    [`NoCompiledForm`][hybridkit.compiled.forms.NoCompiledForm] when it returns None, or
    when a subclass changed one of ``numpy_methods`` below the class that wrote the
    compiled form (the form would then compute something else than the numpy path)."""
    cls = type(term)
    form = getattr(term, form_method)()
    if form is None:
        name = getattr(term, "name", None)
        named = f" ({name!r})" if isinstance(name, str) else ""
        raise NoCompiledForm(f"the {kind} {cls.__name__}{named} has no compiled form")
    owner = next(k for k in cls.__mro__ if form_method in vars(k))
    for method in numpy_methods:
        definer = next((k for k in cls.__mro__ if method in vars(k)), None)
        if definer is not None and definer is not owner and issubclass(definer, owner):
            raise NoCompiledForm(
                f"the {kind} {cls.__name__} overrides {method} but inherits "
                f"{owner.__name__}.{form_method}; define its own {form_method}"
            )
    return form
