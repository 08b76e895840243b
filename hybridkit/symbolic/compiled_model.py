"""The compiled, numeric form of a
[`KinematicModel`][hybridkit.symbolic.model.KinematicModel].

[`compile_model`][hybridkit.symbolic.compiled_model.compile_model] derives eq. (1),
generates one Python module (scalar and batch functions, see
[`hybridkit.symbolic.codegen`][hybridkit.symbolic.codegen]) plus the model's metadata,
and keeps it in a [`CompilationCache`][hybridkit.symbolic.cache.CompilationCache]. A
[`CompiledModel`][hybridkit.symbolic.compiled_model.CompiledModel] is rebuilt from that
source alone, which is also how it pickles (for process pools and Dask workers).
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike

from hybridkit.errors import (
    DimensionError,
    ModelDefinitionError,
    NonFiniteValueError,
    ParameterError,
)
from hybridkit.symbolic.cache import CompilationCache, cache_key, load_namespace
from hybridkit.symbolic.codegen import (
    MODULE_HEADER,
    Flavour,
    Output,
    TrigonometricTable,
    eliminate_common_subexpressions,
    print_function,
)
from hybridkit.symbolic.differentiation import jacobian
from hybridkit.validation import FloatArray, as_vector

if TYPE_CHECKING:
    from hybridkit.symbolic.model import KinematicModel


def generate_model_source(model: KinematicModel) -> str:
    """Derive ``model`` and return the source of its compiled module."""
    derived = model.derive()
    q = [("q", model.q)]
    support = [p for c in model.constraints for p in c.support_points]
    support_rows = [i for i, c in enumerate(model.constraints) for _ in c.support_points]
    dimension = _dimension(model)
    metadata = {
        "name": model.name,
        "w_names": [str(s) for s in model.w],
        "phi_names": [str(s) for s in model.phi],
        "constraint_names": [c.name for c in model.constraints],
        "point_names": list(model.points),
        "support_point_rows": support_rows,
        "dimension": dimension,
        "has_bodies": bool(model.bodies),
        "collision_body_names": [c.name for c in model.collision_bodies],
        "collision_radii": [c.radius for c in model.collision_bodies],
        "collision_shapes": [c.shape for c in model.collision_bodies],
        "collision_contact_rows": [
            -1 if c.contact is None else [k.name for k in model.constraints].index(c.contact)
            for c in model.collision_bodies
        ],
        "collision_pairs": [list(pair) for pair in model.collision_pairs()],
    }
    parts = [MODULE_HEADER, f"METADATA = {metadata!r}\n\n"]
    A, B = Output.from_array(derived.A), Output.from_array(derived.B)
    dA = Output.from_array(derived.dA_dq)
    support_out = Output.from_array(sp.Matrix(support) if support else sp.zeros(0, dimension))
    points_out = Output.from_array(
        sp.Matrix([list(p) for p in model.points.values()])
        if model.points
        else sp.zeros(0, dimension)
    )
    cog = model.center_of_gravity() if model.bodies else (sp.Integer(0),) * dimension
    cog_out = Output.from_array(list(cog))
    ends = [list(c.start) for c in model.collision_bodies] + [
        list(c.end) for c in model.collision_bodies
    ]  # starts, then ends: (2 S, dimension)
    ends_matrix = sp.Matrix(ends) if ends else sp.zeros(0, dimension)
    segments_out = Output.from_array(ends_matrix)
    indices = [(i, k) for i, row in enumerate(ends) for k in range(len(row))]
    derivatives = jacobian([ends[i][k] for i, k in indices], model.q)
    ends_jacobian = {
        (i, k, v): row[v]
        for (i, k), row in zip(indices, derivatives, strict=True)
        for v in range(len(model.q))
    }
    segment_jacobian_out = Output(
        (len(ends), dimension, len(model.q)), {k: d for k, d in ends_jacobian.items() if d != 0}
    )
    functions = {
        "matrices": [A, B],
        "matrices_with_derivative": [A, B, dA],
        "support_points": [support_out],
        "center_of_gravity": [cog_out],
        "points": [points_out],
        "collision_ends": [segments_out],
        "collision_ends_with_jacobian": [segments_out, segment_jacobian_out],
    }
    eliminated = {
        name: eliminate_common_subexpressions(q, outputs) for name, outputs in functions.items()
    }
    table = TrigonometricTable.of([eliminated[name] for name in KERNEL_FUNCTIONS])
    kernels = [table.table_kernel(q)]
    for name, outputs in functions.items():
        flavours: tuple[Flavour, ...] = ("scalar", "batch")
        for flavour in flavours:
            function_name = name if flavour == "scalar" else f"{name}_{flavour}"
            text = print_function(function_name, q, outputs, eliminated[name], flavour)
            parts.append(text + "\n")
        if name in KERNEL_FUNCTIONS:
            kernels.append(
                print_function(
                    f"{name}_kernel", q, outputs, eliminated[name], "kernel", False, table
                )
            )
    parts.append(f"TRIG_ARGUMENTS = {table.names()!r}\n")
    parts.append(f"KERNEL_SOURCE = {''.join(kernels)!r}\n")
    return "".join(parts)


KERNEL_FUNCTIONS = (
    "matrices",
    "matrices_with_derivative",
    "support_points",
    "center_of_gravity",
    "collision_ends",
)
"""The functions also generated as allocation-free kernels (``<name>_kernel(q, trig,
out...)``) for numba ([`hybridkit.kernels`][hybridkit.kernels]), kept as text in the
module's ``KERNEL_SOURCE``. They read their sines and cosines from ``trig``, the table
``trig_table_kernel(q, trig)`` computes once per state for all of them
([`TrigonometricTable`][hybridkit.symbolic.codegen.TrigonometricTable], ``trig`` of
``2 len(trig_arguments)`` entries, zeroed once). A kernel writes only its outputs'
entries that can be non-zero: pass arrays that hold zeros in the others (zeroed once,
written only by the kernel), as
[`evaluation_workspace`][hybridkit.kernels.workspace.evaluation_workspace]'s are."""


def _dimension(model: KinematicModel) -> int:
    for constraint in model.constraints:
        for point in constraint.support_points:
            return len(point)
    for body in model.bodies:
        return len(body.center_of_gravity)
    for point in model.points.values():
        return len(point)
    return 2


def compile_model(model: KinematicModel, cache: CompilationCache | None = None) -> CompiledModel:
    """Return the compiled model, generating its code only if ``cache`` lacks it."""
    store = cache if cache is not None else CompilationCache.default()
    key = cache_key(model.declaration_text())
    source = store.get(key)
    if source is None:
        source = generate_model_source(model)
        store.put(key, source)
    return CompiledModel(source, key)


def compile_recipe(
    recipe: str, build: Callable[[], KinematicModel], cache: CompilationCache | None = None
) -> CompiledModel:
    """The compiled model that ``build()`` declares, without calling it when ``recipe`` is known.

    ``recipe`` must determine the declaration completely: name the builder, give its
    parameters and a hash of its source
    ([`hybridkit.symbolic.source_hash`][hybridkit.symbolic.cache.source_hash]). A warm
    start then skips building the sympy declaration, which for a 20-link snake costs
    longer than loading the generated code.
    """
    store = cache if cache is not None else CompilationCache.default()
    known = store.lookup_recipe(recipe)
    if known is not None:
        return CompiledModel(known.source, known.key)
    compiled = compile_model(build(), store)
    store.put_recipe(recipe, {"key": compiled.key})
    return compiled


Matrices = tuple[FloatArray, FloatArray]
MatricesWithDerivative = tuple[FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class GeneratedFunctions:
    """The generated functions of a model, unchecked, for hot loops.

    Each takes ``q`` already checked: a finite float ndarray of length ``n_q``, or
    ``(n_q, N)`` for the ``*_batch`` forms, whose results gain a leading axis ``N``.

    Attributes:
        matrices: ``q -> (A, B)`` of eq. (1).
        matrices_batch: The same for ``N`` configurations.
        matrices_with_derivative: ``q -> (A, B, dA/dq)``, ``dA/dq`` of shape ``(m, n_w, n_q)``.
        matrices_with_derivative_batch: The same for ``N`` configurations.
        support_points: ``q -> (P, dimension)`` support points.
        support_points_batch: The same for ``N`` configurations.
        center_of_gravity: ``q -> (dimension,)``.
        center_of_gravity_batch: The same for ``N`` configurations.
        points: ``q -> (len(point_names), dimension)`` named points.
        points_batch: The same for ``N`` configurations.
        collision_ends: ``q -> (2 S, dimension)``: the start points of the ``S``
            collision bodies, then their end points.
        collision_ends_batch: The same for ``N`` configurations.
        collision_ends_with_jacobian: ``q -> (ends, d ends / dq)``, the Jacobian of shape
            ``(2 S, dimension, n_q)``.
        collision_ends_with_jacobian_batch: The same for ``N`` configurations.
    """

    matrices: Callable[[FloatArray], Matrices]
    matrices_batch: Callable[[FloatArray], Matrices]
    matrices_with_derivative: Callable[[FloatArray], MatricesWithDerivative]
    matrices_with_derivative_batch: Callable[[FloatArray], MatricesWithDerivative]
    support_points: Callable[[FloatArray], FloatArray]
    support_points_batch: Callable[[FloatArray], FloatArray]
    center_of_gravity: Callable[[FloatArray], FloatArray]
    center_of_gravity_batch: Callable[[FloatArray], FloatArray]
    points: Callable[[FloatArray], FloatArray]
    points_batch: Callable[[FloatArray], FloatArray]
    collision_ends: Callable[[FloatArray], FloatArray]
    collision_ends_batch: Callable[[FloatArray], FloatArray]
    collision_ends_with_jacobian: Callable[[FloatArray], tuple[FloatArray, FloatArray]]
    collision_ends_with_jacobian_batch: Callable[[FloatArray], tuple[FloatArray, FloatArray]]


class CompiledModel:
    """Fast numeric evaluation of a kinematic model's eq. (1) and geometry.

    Args:
        source: The generated module source (from
            [`generate_model_source`][hybridkit.symbolic.compiled_model.generate_model_source]).
        key: Its cache key, kept for messages and reproducibility.

    Attributes:
        name: The model's name.
        w_names: The controlled coordinates' names, in order.
        phi_names: The actuated coordinates' names, in order.
        constraint_names: One per row of ``A`` and ``B``.
        point_names: The named points, in order.
        support_point_rows: For each support point, the constraint row it belongs to.
        collision_body_names: The collision bodies, in order.
        collision_radii: Their radii [m] (a box's half width), ``(S,)``.
        collision_shapes: ``"capsule"`` or ``"box"`` for each.
        collision_contact_rows: For each, the constraint row whose activity means it
            touches the ground, or -1.
        collision_pairs: The index pairs ``(P, 2)`` that may not touch.
    """

    def __init__(self, source: str, key: str) -> None:
        self.source = source
        self.key = key
        namespace = load_namespace(source, f"<hybridkit model {key}>")
        metadata: dict[str, Any] = ast.literal_eval(repr(namespace["METADATA"]))
        self.name: str = metadata["name"]
        self.w_names: tuple[str, ...] = tuple(metadata["w_names"])
        self.phi_names: tuple[str, ...] = tuple(metadata["phi_names"])
        self.constraint_names: tuple[str, ...] = tuple(metadata["constraint_names"])
        self.point_names: tuple[str, ...] = tuple(metadata["point_names"])
        self.support_point_rows = np.asarray(metadata["support_point_rows"], dtype=int)
        self.dimension: int = metadata["dimension"]
        self._has_bodies: bool = metadata["has_bodies"]
        self.collision_body_names: tuple[str, ...] = tuple(metadata["collision_body_names"])
        self.collision_radii = np.asarray(metadata["collision_radii"], dtype=float)
        self.collision_pairs = np.asarray(metadata["collision_pairs"], dtype=int).reshape(-1, 2)
        shapes = metadata.get("collision_shapes", ["capsule"] * len(self.collision_body_names))
        self.collision_shapes: tuple[str, ...] = tuple(shapes)
        contacts = metadata.get("collision_contact_rows", [-1] * len(self.collision_body_names))
        self.collision_contact_rows = np.asarray(contacts, dtype=int)
        functions: dict[str, Any] = {
            name: namespace[name] for name in GeneratedFunctions.__dataclass_fields__
        }
        self.unchecked = GeneratedFunctions(**functions)
        """The generated functions, which check nothing (see
        [`GeneratedFunctions`][hybridkit.symbolic.compiled_model.GeneratedFunctions])."""
        self.kernel_source: str = str(namespace.get("KERNEL_SOURCE", ""))
        """The plain-Python kernels of
        [`KERNEL_FUNCTIONS`][hybridkit.symbolic.compiled_model.KERNEL_FUNCTIONS] and
        ``trig_table_kernel``, for numba to compile."""
        self.trig_arguments: tuple[str, ...] = tuple(
            str(name)
            for name in namespace.get("TRIG_ARGUMENTS", ())  # type: ignore[attr-defined]
        )
        """The arguments of the kernels' table of sines and cosines, as text
        ([`TrigonometricTable.names`][hybridkit.symbolic.codegen.TrigonometricTable.names]):
        entry ``2 i`` is the sine of argument ``i``, ``2 i + 1`` its cosine."""

    def __reduce__(self) -> tuple[Any, ...]:
        return (CompiledModel, (self.source, self.key))

    def export(self, *arguments: object, **keywords: object) -> None:
        """A compiled model holds numeric code only; the symbolic declaration exports.

        Raises:
            ParameterError: always, saying to call ``KinematicModel.export`` (the model
                before ``compile()``).
        """
        raise ParameterError(
            f"CompiledModel {self.name!r} holds the generated numeric code only: export the "
            "declaration instead, KinematicModel.export(format, folder) (the model before "
            ".compile()), or hybridkit.export_model"
        )

    def __repr__(self) -> str:
        return (
            f"CompiledModel({self.name!r}, w={len(self.w_names)}, phi={len(self.phi_names)}, "
            f"constraints={len(self.constraint_names)})"
        )

    @property
    def n_w(self) -> int:
        """Number of controlled coordinates."""
        return len(self.w_names)

    @property
    def n_phi(self) -> int:
        """Number of actuated coordinates."""
        return len(self.phi_names)

    @property
    def n_q(self) -> int:
        """Number of generalised coordinates."""
        return self.n_w + self.n_phi

    @property
    def n_constraints(self) -> int:
        """Number of constraint rows (rows of ``A`` and ``B``)."""
        return len(self.constraint_names)

    def check_q(self, q: Any) -> FloatArray:
        """``q`` as a finite float vector of length ``n_q``, or a clear error."""
        return as_vector("q", q, self.n_q)

    def constraint_matrices(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(A(q), B(q))`` of eq. (1), all rows."""
        return self.unchecked.matrices(self.check_q(q))

    def constraint_matrices_with_derivative(
        self, q: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(A, B, dA/dq)``; ``dA/dq`` has shape ``(m, n_w, n_q)``."""
        return self.unchecked.matrices_with_derivative(self.check_q(q))

    def constraint_matrices_batch(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(A, B)`` for many configurations: ``q`` is ``(n_q, N)``, results ``(N, m, .)``."""
        array = np.asarray(q, dtype=float)
        if array.ndim != 2 or array.shape[0] != self.n_q:
            raise DimensionError("q", f"({self.n_q}, N)", array.shape)
        if not np.isfinite(array).all():
            raise NonFiniteValueError("q", "an array with NaN or infinity")
        return self.unchecked.matrices_batch(array)

    def support_points(self, q: ArrayLike) -> FloatArray:
        """All support points [m], shape ``(P, dimension)``; see ``support_point_rows``."""
        return self.unchecked.support_points(self.check_q(q))

    def center_of_gravity(self, q: ArrayLike) -> FloatArray:
        """The mass-weighted centre of gravity of all bodies [m]."""
        if not self._has_bodies:
            raise ModelDefinitionError([f"model {self.name!r} declares no bodies"])
        return self.unchecked.center_of_gravity(self.check_q(q))

    def points(self, q: ArrayLike) -> FloatArray:
        """The named points [m], shape ``(len(point_names), dimension)``."""
        return self.unchecked.points(self.check_q(q))

    def collision_segments(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The collision bodies' segment starts and ends [m], each ``(S, dimension)``."""
        ends = self.unchecked.collision_ends(self.check_q(q))
        count = len(self.collision_body_names)
        return ends[:count], ends[count:]
