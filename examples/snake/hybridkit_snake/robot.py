r"""The n-link wheeled snake robot of section 2, built on [`hybridkit`][hybridkit].

Conventions (also in ``docs/snake.md``):

- $w = (x_h, y_h, \theta_h)$: the anterior end of link 1 and link 1's absolute angle;
  $\theta_1 = \theta_h$, $\theta_{i+1} = \theta_i + \phi_i$;
- the body extends from the head along $e_i = (\cos\theta_i, \sin\theta_i)$: link $i$
  runs from joint $P_i$ to $P_{i+1} = P_i + (l_f + l_b) e_i$, with $P_1 = (x_h, y_h)$;
- link $i$'s wheel axle is at $P_i + l_f e_i$, its centre of gravity at $P_i + l_g e_i$,
  its two wheels at $\pm l_w$ along the axle normal $n_i = (-\sin\theta_i,
  \cos\theta_i)$; link 1 has no wheel;
- the wheels of links 2..n do not slide sideways: $n_i \cdot \dot a_i = 0$ for the axle
  centre $a_i$, one row of eq. (1) per wheeled link; ``A`` is $(n-1)\times 3$, ``B`` is
  $(n-1)\times(n-1)$;
- collision bodies: link $i$'s body is the segment $P_i P_{i+1}$ widened by $l_w$ (half
  the wheel track); links sharing a joint may touch; each wheel is a box seen from above
  (its diameter along $e_i$, ``wheel_width`` across, centred at $\pm l_w$ on the axle),
  kept apart from the wheels of the adjacent links, which touch first when a joint bends
  far ([`wheel_contact_bend`][hybridkit_snake.robot.wheel_contact_bend]);
- modes (eq. (4)): the sets of grounded links among 2..n with at least three grounded,
  numbered by [`hybridkit.ModeSpace`][hybridkit.modes.space.ModeSpace] (more grounded
  first, then lexicographic), so mode 1 has links 2..n grounded.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike

from hybridkit import (
    CompilationCache,
    CompiledModel,
    FloatArray,
    KinematicModel,
    Mode,
    ModeSpace,
    SelfCollisionGuard,
    box_corners,
    compile_recipe,
    convex_clearances,
    evaluate_mode,
    pair_clearances,
    positive_float,
    setting,
    source_hash,
)
from hybridkit.errors import ParameterError

MIN_GROUNDED = 3


JOINT_LIMIT_MARGIN = math.radians(5.0)
"""How far short of the bend at which adjacent wheels touch the default joint limit stops."""


@dataclass(frozen=True)
class SnakeGeometry:
    """Link and wheel dimensions [m]; the defaults are the paper's robot (section 5), and
    the only place they are written.

    ``wheel_diameter`` is the paper's 0.058 m. The paper does not give the wheels'
    thickness: ``wheel_width`` = 0.010 m is our assumption (a narrow rubber wheel of that
    diameter). Adjacent links' inner wheels then touch at a bend of 101.7 deg (96.1 deg at
    20 mm, 107.8 deg for infinitely thin wheels).
    """

    l_f: float = setting(0.088, help="joint to axle, forward", above=0.0, unit="m")
    l_b: float = setting(0.088, help="axle to the next joint, backward", above=0.0, unit="m")
    l_g: float = setting(0.088, help="joint to the link's centre of gravity", above=0.0, unit="m")
    l_w: float = setting(
        0.043, help="half the axle: centre line to each wheel", above=0.0, unit="m"
    )
    wheel_diameter: float = setting(0.058, help="wheel diameter (the paper's)", above=0.0, unit="m")
    wheel_width: float = setting(
        0.010, help="wheel thickness (our assumption: the paper gives none)", above=0.0, unit="m"
    )

    def __post_init__(self) -> None:
        for name in ("l_f", "l_b", "l_g", "l_w", "wheel_diameter", "wheel_width"):
            positive_float(name, getattr(self, name))

    @property
    def link_length(self) -> float:
        """``l_f + l_b`` [m]."""
        return self.l_f + self.l_b


def snake_symbols(n_links: int) -> tuple[tuple[sp.Symbol, ...], tuple[sp.Symbol, ...]]:
    """The symbols ``w = (x_h, y_h, theta_h)`` and ``phi = (phi_1, ..., phi_{n-1})``."""
    w = sp.symbols("x_h y_h theta_h")
    phi = sp.symbols(f"phi_1:{n_links}")
    return tuple(w), tuple(phi)


def snake_mode_space(n_links: int) -> ModeSpace:
    """Eq. (4): grounded sets of links 2..n with at least three grounded, numbered."""
    return ModeSpace(
        n_links - 1,
        min_active=MIN_GROUNDED,
        row_labels=tuple(str(link) for link in range(2, n_links + 1)),
        label_prefix="grounded ",
    )


def build_model(n_links: int, geometry: SnakeGeometry) -> KinematicModel:
    """The symbolic declaration of the snake (see the module docstring)."""
    (x_h, y_h, theta_h), phi = snake_symbols(n_links)
    model = KinematicModel(f"snake-{n_links}", w=(x_h, y_h, theta_h), phi=phi)
    theta = theta_h
    joint = sp.Matrix([x_h, y_h])
    width = float(geometry.l_w)
    half = sp.Float(geometry.link_length / 2)
    for i in range(1, n_links + 1):
        if i > 1:
            theta = theta + phi[i - 2]
        e = sp.Matrix([sp.cos(theta), sp.sin(theta)])
        normal = sp.Matrix([-sp.sin(theta), sp.cos(theta)])
        axle = joint + sp.Float(geometry.l_f) * e
        if i > 1:
            wheels = [
                axle + sp.Float(geometry.l_w) * normal,
                axle - sp.Float(geometry.l_w) * normal,
            ]
            model.add_no_slip_constraint(
                f"wheel_{i}", list(axle), list(normal), [list(p) for p in wheels]
            )
        model.add_body(f"link_{i}", list(joint + sp.Float(geometry.l_g) * e))
        model.add_point(f"center_{i}", list(joint + half * e))
        model.add_point(f"joint_{i}", list(joint))
        following = joint + sp.Float(geometry.link_length) * e
        model.add_collision_body(f"link_{i}", list(joint), list(following), width)
        if i > 1:
            model.allow_contact(f"link_{i - 1}", f"link_{i}")
            radius = sp.Float(geometry.wheel_diameter / 2)
            for side, sign in (("left", 1), ("right", -1)):
                centre = axle + sign * sp.Float(geometry.l_w) * normal
                model.add_collision_body(
                    f"wheel_{i}_{side}",
                    list(centre - radius * e),
                    list(centre + radius * e),
                    geometry.wheel_width / 2,
                    shape="box",
                    paired=False,
                    contact=f"wheel_{i}",
                )
        if i > 2:
            for before in ("left", "right"):
                for after in ("left", "right"):
                    model.check_pair(f"wheel_{i - 1}_{before}", f"wheel_{i}_{after}")
        joint = following
    model.add_point(f"joint_{n_links + 1}", list(joint))
    return model


@functools.lru_cache(maxsize=64)
def wheel_contact_bend(geometry: SnakeGeometry) -> float:
    """The bend [rad] of a joint between two wheeled links at which their wheels first
    touch (the inner ones), found by bisection on the wheel boxes' clearance (once per
    geometry: 0.12 s, which every scenario's parse needs, 4000 times for a sweep)."""

    def clearance(bend: float) -> float:
        e1, n1 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        e2 = np.array([math.cos(bend), math.sin(bend)])
        n2 = np.array([-math.sin(bend), math.cos(bend)])
        axles = (-geometry.l_b * e1, geometry.l_f * e2)  # the joint at the origin
        radius, half = geometry.wheel_diameter / 2, geometry.wheel_width / 2
        boxes = [
            [
                box_corners(
                    a + s * geometry.l_w * n - radius * e,
                    a + s * geometry.l_w * n + radius * e,
                    half,
                )
                for s in (1.0, -1.0)
            ]
            for a, e, n in ((axles[0], e1, n1), (axles[1], e2, n2))
        ]
        return min(float(convex_clearances(p, q)) for p in boxes[0] for q in boxes[1])

    low, high = 0.0, math.pi
    if clearance(high) > 0.0:
        return math.pi
    for _ in range(60):
        middle = 0.5 * (low + high)
        if clearance(middle) > 0.0:
            low = middle
        else:
            high = middle
    return low


def default_joint_limit(geometry: SnakeGeometry) -> float:
    """The yaw joints' default limit [rad]:
    [`wheel_contact_bend`][hybridkit_snake.robot.wheel_contact_bend] less
    [`JOINT_LIMIT_MARGIN`][hybridkit_snake.robot.JOINT_LIMIT_MARGIN] (96.7 deg for the
    paper's robot)."""
    return wheel_contact_bend(geometry) - JOINT_LIMIT_MARGIN


def model_recipe(n_links: int, geometry: SnakeGeometry) -> str:
    """What determines [`build_model`][hybridkit_snake.robot.build_model]'s declaration:
    a compilation-cache recipe."""
    return f"hybridkit-snake model {n_links} {geometry!r} {source_hash(build_model, snake_symbols)}"


@dataclass(frozen=True)
class SnakeRobot:
    """An n-link wheeled snake robot (section 2).

    Args:
        n_links: Number of links, >= 4.
        geometry: Link dimensions [m]; the paper's by default.
        cache: Compilation cache for the generated code (the default one if None).
    """

    n_links: int
    geometry: SnakeGeometry = field(default_factory=SnakeGeometry)
    cache: CompilationCache | None = field(default=None, compare=False, repr=False)
    model: CompiledModel = field(init=False, repr=False, compare=False)
    modes: ModeSpace = field(init=False, repr=False)
    _wheel_pairs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.n_links, bool) or not isinstance(self.n_links, int) or self.n_links < 4:
            raise ParameterError(f"n_links must be an integer >= 4, got {self.n_links!r}")
        if not isinstance(self.geometry, SnakeGeometry):
            raise ParameterError(f"geometry must be a SnakeGeometry, got {self.geometry!r}")
        geometry = self.geometry
        model = compile_recipe(
            model_recipe(self.n_links, geometry),
            lambda: build_model(self.n_links, geometry),
            self.cache,
        )
        object.__setattr__(self, "model", model)
        space = snake_mode_space(self.n_links)
        object.__setattr__(self, "modes", space)
        names = model.collision_body_names
        wheels = [names[i].startswith("wheel_") for i, _ in model.collision_pairs]
        object.__setattr__(self, "_wheel_pairs", np.array(wheels, dtype=bool))

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state["cache"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)

    @property
    def l_w(self) -> float:
        """Half the wheel track [m]: the half-width of a link's body."""
        return self.geometry.l_w

    @property
    def n_q(self) -> int:
        """``3 + (n - 1)`` generalised coordinates."""
        return self.n_links + 2

    def configuration(self, head: ArrayLike, joints: ArrayLike) -> FloatArray:
        """``q = (w, phi)`` from the head pose and the joint angles."""
        return self.model.check_q(
            np.concatenate([np.asarray(head, float), np.asarray(joints, float)])
        )

    def grounded_links(self, mode: Mode) -> tuple[int, ...]:
        """The link numbers (2..n) grounded in ``mode``."""
        return tuple(row + 2 for row in mode.rows)

    def mode_of(self, grounded_links: list[int] | tuple[int, ...]) -> Mode:
        """The mode in which exactly ``grounded_links`` (numbers in 2..n) are grounded."""
        return self.modes.from_active(link - 2 for link in grounded_links)

    def constraint_matrices(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``A(q)`` (``(n-1) x 3``) and ``B(q)`` (``(n-1) x (n-1)``) of eq. (1)."""
        return self.model.constraint_matrices(self.model.check_q(q))

    def mode_matrices(self, q: FloatArray, mode: Mode) -> tuple[FloatArray, FloatArray]:
        """``A~``, ``B~`` of eq. (2): the rows of the grounded links."""
        kinematics = evaluate_mode(self.model, self.model.check_q(q), mode)
        return kinematics.A_tilde, kinematics.B_tilde

    def determinant(self, q: FloatArray, mode: Mode) -> float:
        """``det(A~^T A~)`` of ``mode`` at ``q`` (eq. (12))."""
        return evaluate_mode(self.model, self.model.check_q(q), mode).det

    def link_centers(self, q: FloatArray) -> FloatArray:
        """Centre of each link 1..n [m], shape ``(n, 2)`` (the ``d_i`` of eq. (9))."""
        points = self.model.points(self.model.check_q(q))
        return points[0 : 2 * self.n_links : 2]

    def joint_positions(self, q: FloatArray) -> FloatArray:
        """Link end points ``P_1..P_{n+1}`` [m], shape ``(n + 1, 2)``."""
        points = self.model.points(self.model.check_q(q))
        return np.vstack([points[1 : 2 * self.n_links : 2], points[-1:]])

    def wheel_contacts(self, q: FloatArray, mode: Mode) -> FloatArray:
        """Wheel contact points of the grounded links [m], shape ``(2 k, 2)``."""
        points = self.model.support_points(self.model.check_q(q))
        return points[np.isin(self.model.support_point_rows, mode.rows)]

    def self_clearances(self, q: FloatArray) -> FloatArray:
        """Clearance [m] of every checked pair (the widened bodies of non-adjacent links,
        then the wheels of adjacent links), in the order of ``model.collision_pairs``
        (negative where they overlap)."""
        return pair_clearances(
            self.model, self.model.unchecked.collision_ends(self.model.check_q(q))
        )

    def wheel_boxes(self, q: FloatArray) -> FloatArray:
        """The corners of every wheel seen from above, ``(2 (n - 1), 4, 2)`` [m]: links
        2..n, left wheel then right."""
        ends = self.model.unchecked.collision_ends(self.model.check_q(q))
        count = len(self.model.collision_body_names)
        wheels = [i for i, k in enumerate(self.model.collision_shapes) if k == "box"]
        return box_corners(
            ends[wheels], ends[[count + i for i in wheels]], self.geometry.wheel_width / 2
        )

    def link_clearances(self, q: FloatArray) -> FloatArray:
        """[`self_clearances`][hybridkit_snake.robot.SnakeRobot.self_clearances] of the
        link bodies alone (non-adjacent links)."""
        ends = self.model.unchecked.collision_ends(self.model.check_q(q))
        return pair_clearances(self.model, ends, ~self._wheel_pairs)

    def wheel_clearances(self, q: FloatArray) -> FloatArray:
        """[`self_clearances`][hybridkit_snake.robot.SnakeRobot.self_clearances] of the
        wheels alone (adjacent links' wheels)."""
        ends = self.model.unchecked.collision_ends(self.model.check_q(q))
        return pair_clearances(self.model, ends, self._wheel_pairs)

    def link_pair_guard(self) -> SelfCollisionGuard:
        """A self-collision guard over the link bodies alone (non-adjacent links): its
        margin is the least of
        [`link_clearances`][hybridkit_snake.robot.SnakeRobot.link_clearances]."""
        pairs = tuple(int(k) for k in np.flatnonzero(~self._wheel_pairs))
        return SelfCollisionGuard(self.model, "links apart", pairs)

    def wheel_pair_guard(self) -> SelfCollisionGuard:
        """A self-collision guard over the wheels of adjacent links alone: its margin is
        the least of [`wheel_clearances`][hybridkit_snake.robot.SnakeRobot.wheel_clearances]."""
        pairs = tuple(int(k) for k in np.flatnonzero(self._wheel_pairs))
        return SelfCollisionGuard(self.model, "wheels apart", pairs)

    def center_of_gravity(self, q: FloatArray) -> FloatArray:
        """Whole-body centre of gravity [m] (equal link masses)."""
        return self.model.center_of_gravity(self.model.check_q(q))
