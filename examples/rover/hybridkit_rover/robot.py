r"""The wheel-legged rover: a chassis, six legs that swing in yaw, a passive wheel on each.

Conventions:

- $w = (x, y, \theta)$: the chassis centre and heading, the controlled coordinates;
- leg $i$ is hinged at hip $h_i$ (fixed in the chassis) and points along the absolute
  angle $\alpha_i = \theta + \beta_i + \phi_i$, $\beta_i$ its neutral angle and $\phi_i$
  its actuated yaw joint; its wheel touches the ground at $p_i = h_i + L (\cos\alpha_i,
  \sin\alpha_i)$;
- the wheel rolls along the leg and does not slide across it, $(-\sin\alpha_i,
  \cos\alpha_i) \cdot \dot p_i = 0$: one row of eq. (1) per leg, and a unit no-slip
  direction, so ``det(A~^T A~)`` is in m² (``docs/modelling.md``);
- modes are the sets of wheels on the ground, at least three (42 modes of 6 legs);
- each leg is a capsule from hip to wheel (radius ``leg_radius``) for clearance checks,
  and a point mass at its middle; the chassis is a mass at its centre.

A grounded leg cannot choose how it moves: with every wheel down, ``B`` is square and
eq. (5) fixes every joint rate, so the legs drift as the chassis moves until one reaches
its limit. A lifted leg is free: the null-space term of eq. (5) swings it back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from hybridkit import (
    CompilationCache,
    CompiledModel,
    FloatArray,
    KinematicModel,
    ModeSpace,
    compile_recipe,
    positive_float,
    source_hash,
)
from hybridkit.errors import ParameterError

MIN_GROUNDED = 3


@dataclass(frozen=True)
class Leg:
    """A hip at ``(x, y)`` in the chassis frame [m] and the leg's neutral angle [deg]."""

    x: float
    y: float
    neutral_deg: float


DEFAULT_LEGS = (
    Leg(0.2, 0.15, 60.0),
    Leg(0.0, 0.15, 90.0),
    Leg(-0.2, 0.15, 120.0),
    Leg(0.2, -0.15, -60.0),
    Leg(0.0, -0.15, -90.0),
    Leg(-0.2, -0.15, -120.0),
)
"""Three legs a side, splayed 30 deg fore and aft: a splay is needed, since six legs
perpendicular to the chassis would all roll sideways and leave ``y`` uncontrolled."""


@dataclass(frozen=True)
class RoverGeometry:
    """Legs, leg length and radius [m], masses [kg]; the defaults are the example's."""

    legs: tuple[Leg, ...] = DEFAULT_LEGS
    leg_length: float = 0.15
    leg_radius: float = 0.02
    chassis_mass: float = 4.0
    leg_mass: float = 0.3

    def __post_init__(self) -> None:
        for name in ("leg_length", "leg_radius", "chassis_mass", "leg_mass"):
            positive_float(name, getattr(self, name))
        if len(self.legs) < 4:
            raise ParameterError(f"a rover needs at least 4 legs, got {len(self.legs)}")


def build_model(geometry: RoverGeometry) -> KinematicModel:
    """The symbolic declaration of the rover (see the module docstring)."""
    x, y, theta = sp.symbols("x y theta")
    phi = sp.symbols(f"phi_1:{len(geometry.legs) + 1}")
    model = KinematicModel(f"rover-{len(geometry.legs)}", w=(x, y, theta), phi=phi)
    c, s = sp.cos(theta), sp.sin(theta)
    model.add_body("chassis", [x, y], geometry.chassis_mass)
    for i, leg in enumerate(geometry.legs):
        hip = sp.Matrix([x + c * leg.x - s * leg.y, y + s * leg.x + c * leg.y])
        angle = theta + sp.Float(math.radians(leg.neutral_deg)) + phi[i]
        wheel = hip + sp.Float(geometry.leg_length) * sp.Matrix([sp.cos(angle), sp.sin(angle)])
        normal = [-sp.sin(angle), sp.cos(angle)]
        model.add_no_slip_constraint(f"wheel_{i + 1}", list(wheel), normal, [list(wheel)])
        model.add_body(f"leg_{i + 1}", list((hip + wheel) / 2), geometry.leg_mass)
        model.add_collision_body(
            f"leg_{i + 1}", list(hip), list(wheel), geometry.leg_radius, contact=f"wheel_{i + 1}"
        )
        model.add_point(f"hip_{i + 1}", list(hip))
        model.add_point(f"wheel_{i + 1}", list(wheel))
    return model


def rover_mode_space(legs: int) -> ModeSpace:
    """The sets of wheels on the ground, at least three."""
    return ModeSpace(
        legs,
        min_active=MIN_GROUNDED,
        row_labels=tuple(str(i + 1) for i in range(legs)),
        label_prefix="wheels down ",
    )


@dataclass(frozen=True)
class Rover:
    """The compiled rover.

    Args:
        geometry: Its legs and dimensions.
        cache: Compilation cache for the generated code (the default one if None).
    """

    geometry: RoverGeometry = field(default_factory=RoverGeometry)
    cache: CompilationCache | None = field(default=None, compare=False, repr=False)
    model: CompiledModel = field(init=False, repr=False, compare=False)
    modes: ModeSpace = field(init=False, repr=False)

    def __post_init__(self) -> None:
        geometry = self.geometry
        recipe = f"hybridkit-rover model {geometry!r} {source_hash(build_model)}"
        model = compile_recipe(recipe, lambda: build_model(geometry), self.cache)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "modes", rover_mode_space(len(geometry.legs)))

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        state["cache"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)

    def hips_and_wheels(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Hip and wheel positions [m], each ``(legs, 2)``."""
        points = self.model.points(self.model.check_q(q))
        return points[0::2], points[1::2]

    def chassis_corners(self, q: FloatArray) -> FloatArray:
        """The chassis outline through the hips, ``(5, 2)`` (closed) [m]."""
        x, y, theta = self.model.check_q(q)[:3]
        xs = [leg.x for leg in self.geometry.legs]
        ys = [abs(leg.y) for leg in self.geometry.legs]
        corners = np.array(
            [[max(xs), max(ys)], [min(xs), max(ys)], [min(xs), -max(ys)], [max(xs), -max(ys)]]
        )
        rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        outline = corners @ rotation.T + [x, y]
        return np.vstack([outline, outline[:1]])
