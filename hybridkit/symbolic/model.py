r"""Declaring a switched kinematic model and deriving eq. (1) from it.

A [`KinematicModel`][hybridkit.symbolic.model.KinematicModel] holds the generalised
coordinates split into the controlled ``w`` and the actuated ``phi`` (sympy symbols),
and a list of velocity constraints. Each constraint is one row of the Pfaffian form

$$
c_w(q)\,\dot w + c_\phi(q)\,\dot\phi = 0,
$$

given either directly
([`KinematicModel.add_pfaffian_constraint`][KinematicModel.add_pfaffian_constraint]) or
as "point $p(q)$ moves without sliding along direction $n(q)$"
([`KinematicModel.add_no_slip_constraint`][KinematicModel.add_no_slip_constraint], $n
\cdot \dot p = 0$, the passive-wheel constraint). Stacking the rows gives eq. (1) of
Tanaka & Matsuno,

$$
A(q)\,\dot w = B(q)\,\dot\phi, \qquad A = c_w, \quad B = -c_\phi .
$$

A constraint may carry support points (the wheel contacts of a wheel pair): the support
polygon of a mode is the convex hull of the support points of its active rows (eqs.
(10), (11)). Bodies with masses give the centre of gravity; named points are available
to cost functions and plots. Collision bodies are capsules (a segment between two points
of ``q``, widened by a radius): the self-collision guard keeps every pair apart except
those declared allowed to touch
([`KinematicModel.allow_contact`][hybridkit.symbolic.model.KinematicModel.allow_contact],
for links sharing a joint), and the obstacle clearance cost measures from their surface.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

from hybridkit.errors import ModelDefinitionError
from hybridkit.symbolic.constraints import SymbolicConstraints
from hybridkit.symbolic.differentiation import jacobian

if TYPE_CHECKING:
    from pathlib import Path

    from hybridkit.symbolic.cache import CompilationCache
    from hybridkit.symbolic.compiled_model import CompiledModel
    from hybridkit.symbolic.export import ExportedFunction, ExportFormat

SymbolicPoint = tuple[sp.Expr, ...]

RESERVED_COLUMNS = ("t", "mode", "det", "sigma_min", "V")
"""Column names of a [`SimulationResult`][hybridkit.records.result.SimulationResult]
table that no coordinate may take (nor ``u_1``, ``u_2`` ..., ``margin:*`` and
``channel:*``)."""


@dataclass(frozen=True)
class ConstraintDeclaration:
    """One velocity constraint row, as declared.

    Attributes:
        name: Unique name of the row (``"wheel_2"``).
        coefficients: The Pfaffian coefficients over ``(w, phi)``.
        support_points: Points that touch the ground while the row is active.
    """

    name: str
    coefficients: tuple[sp.Expr, ...]
    support_points: tuple[SymbolicPoint, ...]


@dataclass(frozen=True)
class BodyDeclaration:
    """A rigid body's centre of gravity [m] and mass [kg]."""

    name: str
    center_of_gravity: SymbolicPoint
    mass: float


@dataclass(frozen=True)
class CollisionBodyDeclaration:
    """A collision body: the segment ``start -> end`` [m] widened by ``radius`` [m],
    with round ends (``shape = "capsule"``; a disc when the ends coincide) or flat ones
    (``"box"``, planar models: a wheel seen from above). ``paired`` bodies are kept
    apart from every other paired body; the others only from those named by
    [`KinematicModel.check_pair`][hybridkit.symbolic.model.KinematicModel.check_pair]. A
    body with a ``contact`` constraint (a wheel, a foot) touches the ground while that
    constraint is active (drawn so by
    [`RobotScene`][hybridkit.records.scene.RobotScene])."""

    name: str
    start: SymbolicPoint
    end: SymbolicPoint
    radius: float
    shape: str = "capsule"
    paired: bool = True
    contact: str | None = None


class KinematicModel:
    """Builder for a switched kinematic constraint system.

    Args:
        name: A short name, used in messages and cache file names.
        w: Symbols of the controlled coordinates (the paper's ``w``).
        phi: Symbols of the actuated coordinates (the paper's ``phi``).

    Example:
        >>> import sympy as sp
        >>> x, y, th, a = sp.symbols("x y theta a")
        >>> model = KinematicModel("demo", w=[x, y, th], phi=[a])
    """

    def __init__(self, name: str, w: Sequence[sp.Symbol], phi: Sequence[sp.Symbol]) -> None:
        self.name = name
        self.w: tuple[sp.Symbol, ...] = tuple(w)
        self.phi: tuple[sp.Symbol, ...] = tuple(phi)
        self.constraints: list[ConstraintDeclaration] = []
        self.bodies: list[BodyDeclaration] = []
        self.points: dict[str, SymbolicPoint] = {}
        self.collision_bodies: list[CollisionBodyDeclaration] = []
        self.allowed_contacts: list[tuple[str, str]] = []
        self.checked_pairs: list[tuple[str, str]] = []
        self._late_problems: list[str] = []

    @property
    def q(self) -> tuple[sp.Symbol, ...]:
        """All generalised coordinates, ``q = (w, phi)``."""
        return self.w + self.phi

    def add_pfaffian_constraint(
        self,
        name: str,
        coefficients: Sequence[sp.Expr],
        support_points: Sequence[Sequence[sp.Expr]] = (),
    ) -> None:
        """Add the row ``coefficients . q' = 0`` (one coefficient per entry of ``q``)."""
        if len(coefficients) != len(self.q):
            self._late_problems.append(
                f"constraint {name!r} has {len(coefficients)} coefficients, "
                f"expected {len(self.q)} (one per coordinate of q)"
            )
        self.constraints.append(
            ConstraintDeclaration(
                name,
                tuple(sp.sympify(c) for c in coefficients),
                tuple(tuple(sp.sympify(x) for x in p) for p in support_points),
            )
        )

    def add_no_slip_constraint(
        self,
        name: str,
        point: Sequence[sp.Expr],
        direction: Sequence[sp.Expr],
        support_points: Sequence[Sequence[sp.Expr]] = (),
    ) -> None:
        """Add "``point`` has no velocity along ``direction``": ``n(q) . dp/dt = 0``.

        The row's coefficients are ``n^T dp/dq``; ``direction`` need not be a unit vector.
        """
        if len(point) != len(direction):
            self._late_problems.append(
                f"constraint {name!r}: point has {len(point)} components but direction "
                f"has {len(direction)}"
            )
            coefficients: list[sp.Expr] = [sp.Integer(0)] * len(self.q)
        else:
            n = [sp.sympify(x) for x in direction]
            # dp/dq by the code generator's differentiation (symengine where installed:
            # sympy's Matrix.jacobian was an eighth of a cold derivation at n = 20)
            dp = jacobian([sp.sympify(x) for x in point], self.q)
            coefficients = [
                sp.Add(*(n_k * dp_k[j] for n_k, dp_k in zip(n, dp, strict=True)))
                for j in range(len(self.q))
            ]
        self.add_pfaffian_constraint(name, coefficients, support_points)

    def add_body(self, name: str, center_of_gravity: Sequence[sp.Expr], mass: float = 1.0) -> None:
        """Add a rigid body with its centre of gravity [m] and mass [kg]."""
        self.bodies.append(
            BodyDeclaration(name, tuple(sp.sympify(x) for x in center_of_gravity), float(mass))
        )

    def add_point(self, name: str, point: Sequence[sp.Expr]) -> None:
        """Name a point of the robot (a link centre, a joint) for costs and plots."""
        if name in self.points:
            self._late_problems.append(f"point {name!r} is declared twice")
        self.points[name] = tuple(sp.sympify(x) for x in point)

    def add_collision_body(
        self,
        name: str,
        start: Sequence[sp.Expr],
        end: Sequence[sp.Expr],
        radius: float,
        shape: str = "capsule",
        paired: bool = True,
        contact: str | None = None,
    ) -> None:
        """Add a collision body: the segment ``start -> end`` widened by ``radius`` [m].

        Args:
            name: Unique among the bodies.
            start: One end of the body's centre line.
            end: The other (the same point for a disc).
            radius: How far the body reaches from its centre line [m] (a box's half
                width).
            shape: ``"capsule"`` (round ends; any dimension) or ``"box"`` (flat ends;
                planar models only).
            paired: Keep it apart from every other paired body (the self-collision
                guard) unless
                [`allow_contact`][hybridkit.symbolic.model.KinematicModel.allow_contact]
                exempts the pair; with False, only from the bodies
                [`check_pair`][hybridkit.symbolic.model.KinematicModel.check_pair] names
                (a wheel against its neighbour's wheels).
            contact: The constraint whose activity means this body touches the ground
                (a wheel's no-slip constraint), or None.
        """
        self.collision_bodies.append(
            CollisionBodyDeclaration(
                name,
                tuple(sp.sympify(x) for x in start),
                tuple(sp.sympify(x) for x in end),
                float(radius),
                shape,
                bool(paired),
                contact,
            )
        )

    def check_pair(self, first: str, second: str) -> None:
        """Keep the collision bodies ``first`` and ``second`` apart, whether or not they
        are paired with everything (the wheels of adjacent links)."""
        self.checked_pairs.append((first, second))

    def allow_contact(self, first: str, second: str) -> None:
        """Exempt the collision bodies ``first`` and ``second`` from the self-collision
        guard (links that share a joint always touch there)."""
        self.allowed_contacts.append((first, second))

    def collision_pairs(self) -> tuple[tuple[int, int], ...]:
        """The index pairs ``(i, j)``, ``i < j``, of collision bodies that may not
        touch: every two paired bodies not exempted by
        [`allow_contact`][hybridkit.symbolic.model.KinematicModel.allow_contact], then
        the pairs [`check_pair`][hybridkit.symbolic.model.KinematicModel.check_pair]
        names."""
        index = {body.name: i for i, body in enumerate(self.collision_bodies)}
        allowed = {
            frozenset((index[a], index[b]))
            for a, b in self.allowed_contacts
            if a in index and b in index
        }
        paired = [i for i, body in enumerate(self.collision_bodies) if body.paired]
        pairs = [
            (i, j)
            for k, i in enumerate(paired)
            for j in paired[k + 1 :]
            if frozenset((i, j)) not in allowed
        ]
        for a, b in self.checked_pairs:
            if a in index and b in index and index[a] != index[b]:
                pair = (min(index[a], index[b]), max(index[a], index[b]))
                if pair not in pairs:
                    pairs.append(pair)
        return tuple(pairs)

    def validate(self) -> None:
        """Check the whole declaration and report every problem at once.

        Raises:
            ModelDefinitionError: listing each problem.
        """
        problems = list(self._late_problems)
        symbols = set(self.q)
        if not self.w:
            problems.append("w is empty: at least one controlled coordinate is needed")
        if not self.phi:
            problems.append("phi is empty: at least one actuated coordinate is needed")
        for symbol in self.q:
            if not isinstance(symbol, sp.Symbol):
                problems.append(f"coordinate {symbol!r} is not a sympy Symbol")
        if len(symbols) != len(self.q):
            problems.append(f"q = {self.q} repeats a symbol")
        names = [str(symbol) for symbol in self.q]
        for repeated in sorted({n for n in names if names.count(n) > 1}):
            problems.append(
                f"two coordinates are named {repeated!r}: results store coordinates by name"
            )
        reserved = set(RESERVED_COLUMNS) | {f"u_{i + 1}" for i in range(len(self.phi))}
        for name in names:
            if name in reserved or name.startswith(("margin:", "channel:")):
                problems.append(
                    f"coordinate {name!r} is a result column name; rename it (reserved: "
                    f"{', '.join(sorted(RESERVED_COLUMNS))}, u_1..u_{len(self.phi)}, "
                    "margin:*, channel:*)"
                )
        if not self.constraints:
            problems.append("no constraints declared")
        names = [c.name for c in self.constraints]
        for duplicate in sorted({n for n in names if names.count(n) > 1}):
            problems.append(f"constraint name {duplicate!r} is used more than once")
        dimensions: set[int] = set()
        for constraint in self.constraints:
            free = set().union(*(c.free_symbols for c in constraint.coefficients)) - symbols
            if free:
                problems.append(
                    f"constraint {constraint.name!r} uses {sorted(map(str, free))}, "
                    f"which are not coordinates of q"
                )
            if all(c == 0 for c in constraint.coefficients):
                problems.append(f"constraint {constraint.name!r} has all coefficients zero")
            infinite = [
                str(c) for c in constraint.coefficients if c.has(sp.zoo, sp.oo, -sp.oo, sp.nan)
            ]
            if infinite:
                problems.append(
                    f"constraint {constraint.name!r} has non-finite coefficients {infinite} "
                    "(a division by zero in its declaration?)"
                )
            dimensions.update(len(p) for p in constraint.support_points)
        for body in self.bodies:
            dimensions.add(len(body.center_of_gravity))
            if not body.mass > 0:
                problems.append(f"body {body.name!r} has mass {body.mass}, expected > 0")
        dimensions.update(len(p) for p in self.points.values())
        problems.extend(self._collision_problems(symbols, dimensions))
        for constraint in self.constraints:
            for point in constraint.support_points:
                if len(point) != 2:
                    problems.append(
                        f"constraint {constraint.name!r} has a support point with {len(point)} "
                        "coordinates, expected 2: support polygons (eqs. (10), (11)) lie in "
                        "the ground plane"
                    )
                    break
        if len(dimensions) > 1:
            problems.append(
                f"support points, bodies and points mix dimensions {sorted(dimensions)}"
            )
        for label, point in [(f"body {b.name!r}", b.center_of_gravity) for b in self.bodies] + [
            (f"point {n!r}", p) for n, p in self.points.items()
        ]:
            free = set().union(*(x.free_symbols for x in point)) - symbols
            if free:
                problems.append(f"{label} uses {sorted(map(str, free))}, not coordinates of q")
        if problems:
            raise ModelDefinitionError(problems)

    def _collision_problems(self, symbols: set[sp.Symbol], dimensions: set[int]) -> list[str]:
        problems: list[str] = []
        names = [body.name for body in self.collision_bodies]
        for duplicate in sorted({n for n in names if names.count(n) > 1}):
            problems.append(f"collision body name {duplicate!r} is used more than once")
        for body in self.collision_bodies:
            if len(body.start) != len(body.end):
                problems.append(
                    f"collision body {body.name!r}: start has {len(body.start)} coordinates "
                    f"but end has {len(body.end)}"
                )
            dimensions.update({len(body.start), len(body.end)})
            if body.shape not in ("capsule", "box"):
                problems.append(
                    f"collision body {body.name!r} has shape {body.shape!r}, expected "
                    "'capsule' or 'box'"
                )
            elif body.shape == "box" and len(body.start) != 2:
                problems.append(
                    f"collision body {body.name!r} is a box in {len(body.start)} dimensions; "
                    "boxes are planar (2 coordinates)"
                )
            if not (body.radius >= 0 and body.radius < float("inf")):
                problems.append(
                    f"collision body {body.name!r} has radius {body.radius!r}, expected a "
                    "finite number >= 0 [m]"
                )
            constraint_names = [c.name for c in self.constraints]
            if body.contact is not None and body.contact not in constraint_names:
                problems.append(
                    f"collision body {body.name!r} has contact={body.contact!r}, which is not "
                    f"a constraint (declared: {constraint_names})"
                )
            free = set().union(*(x.free_symbols for x in body.start + body.end)) - symbols
            if free:
                problems.append(
                    f"collision body {body.name!r} uses {sorted(map(str, free))}, "
                    "not coordinates of q"
                )
        for method, pairs in (
            ("allow_contact", self.allowed_contacts),
            ("check_pair", self.checked_pairs),
        ):
            for first, second in pairs:
                unknown = [n for n in (first, second) if n not in names]
                if unknown:
                    problems.append(
                        f"{method}({first!r}, {second!r}) names {unknown}, which are not "
                        f"collision bodies (declared: {names})"
                    )
        return problems

    def derive(self) -> SymbolicConstraints:
        """Return the symbolic ``A``, ``B`` of eq. (1) and ``dA/dq``."""
        self.validate()
        n_w = len(self.w)
        rows = [c.coefficients for c in self.constraints]
        A = sp.Matrix([list(row[:n_w]) for row in rows])
        B = -sp.Matrix([list(row[n_w:]) for row in rows])
        m = A.shape[0]
        derivatives = jacobian(list(A), self.q)  # row-major entries of A, by q
        dA_dq = sp.Array(derivatives, (m, n_w, len(self.q)))
        return SymbolicConstraints(A=A, B=B, dA_dq=dA_dq)

    def simplified(self) -> SymbolicConstraints:
        """``A``, ``B`` and ``dA/dq`` in compact trigonometric form, for reading
        ([`hybridkit.symbolic.simplify`][hybridkit.symbolic.simplify]); equal to
        [`derive`][hybridkit.symbolic.model.KinematicModel.derive]'s."""
        from hybridkit.symbolic.simplify import compact_constraints

        return compact_constraints(self.derive(), self.q)

    def export(
        self,
        format: ExportFormat,
        directory: Path | str,
        functions: Sequence[ExportedFunction] = (),
    ) -> tuple[Path, ...]:
        """Write the derived model as ``"latex"``, ``"markdown"``, ``"c"`` or
        ``"python"`` into ``directory``, with optional scalar ``functions`` and their
        gradients; return the files written
        ([`hybridkit.symbolic.export`][hybridkit.symbolic.export])."""
        from hybridkit.symbolic.export import export_model

        return export_model(self, format, directory, functions)

    def center_of_gravity(self) -> SymbolicPoint:
        """The mass-weighted mean of the bodies' centres of gravity."""
        total = sum(b.mass for b in self.bodies)
        dimension = len(self.bodies[0].center_of_gravity)
        return tuple(
            sum(sp.Float(b.mass / total) * b.center_of_gravity[k] for b in self.bodies)
            for k in range(dimension)
        )

    def declaration_text(self) -> str:
        """A canonical text of the whole declaration: the compilation cache key's input.

        Sums and products are written in sympy's canonical order of their arguments
        (``order="none"``: deterministic, from ``Basic.compare``), not sorted again for
        reading, which took most of the text's time (at n = 20, 9 s of a cold
        derivation's 54 s under the profiler)."""

        def srepr(expression: object) -> str:
            return str(sp.srepr(expression, order="none"))

        parts = [
            f"name={self.name}",
            f"w={srepr(self.w)}",
            f"phi={srepr(self.phi)}",
        ]
        for c in self.constraints:
            parts.append(f"constraint {c.name}: {srepr(c.coefficients)} {srepr(c.support_points)}")
        for b in self.bodies:
            parts.append(f"body {b.name}: {srepr(b.center_of_gravity)} {b.mass!r}")
        for name, p in self.points.items():
            parts.append(f"point {name}: {srepr(p)}")
        for capsule in self.collision_bodies:
            parts.append(
                f"collision body {capsule.name}: {srepr(capsule.start)} "
                f"{srepr(capsule.end)} {capsule.radius!r}"
                + (
                    ""
                    if capsule.shape == "capsule" and capsule.paired
                    else f" {capsule.shape} paired={capsule.paired}"
                )
                + ("" if capsule.contact is None else f" contact={capsule.contact}")
            )
        for first, second in self.allowed_contacts:
            parts.append(f"allowed contact {first} {second}")
        for first, second in self.checked_pairs:
            parts.append(f"checked pair {first} {second}")
        return "\n".join(parts)

    def compile(self, cache: CompilationCache | None = None) -> CompiledModel:
        """Derive and compile the model to numpy functions (see
        [`hybridkit.symbolic`][hybridkit.symbolic]).

        Args:
            cache: Where compiled code is kept; the default cache (memory plus the
                folder of
                [`default_cache_directory`][hybridkit.symbolic.cache.default_cache_directory])
                if omitted.
        """
        from hybridkit.symbolic.compiled_model import compile_model

        return compile_model(self, cache)
