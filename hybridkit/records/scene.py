"""What Foxglove's 3D panel draws of a planar robot:
[`RobotScene`][hybridkit.records.scene.RobotScene].

From a [`CompiledModel`][hybridkit.symbolic.compiled_model.CompiledModel] alone: the
frame ``world``, the robot's base frame in it (``x``, ``y`` and heading taken from
``q``), and one frame per collision body in the base frame (its origin at the body's
start, its ``x`` axis along the body), as ``foxglove.FrameTransforms``; each body drawn
in its own frame as a ``foxglove.SceneUpdate`` cube (sent again when the mode changes,
and once a second for a viewer that seeks), a body declared with ``contact=`` (a wheel,
a foot) green while its constraint is active and grey while lifted; and
[`Disc`][hybridkit.records.scene.Disc] s at positions a run's channels record (an
obstacle), in ``world``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hybridkit.errors import ParameterError
from hybridkit.modes.space import ModeSpace
from hybridkit.records import foxglove
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray, positive_float

WORLD = "world"
TOUCHING: foxglove.Color = (0.15, 0.7, 0.25, 1.0)
LIFTED: foxglove.Color = (0.6, 0.6, 0.6, 0.6)
BODY: foxglove.Color = (0.2, 0.4, 0.85, 0.8)


@dataclass(frozen=True)
class Disc:
    """An upright cylinder drawn where two of a run's channels put it.

    Args:
        name: Its entity id (``"obstacle"``).
        x_channel: The channel holding its centre's x [m].
        y_channel: The channel holding its centre's y [m].
        radius: Its radius [m].
        height: How tall it is drawn [m].
        rgba: Its colour.
    """

    name: str
    x_channel: str
    y_channel: str
    radius: float
    height: float = 0.1
    rgba: foxglove.Color = (0.85, 0.2, 0.2, 0.8)

    def __post_init__(self) -> None:
        for key in ("name", "x_channel", "y_channel"):
            if not isinstance(getattr(self, key), str) or not getattr(self, key):
                raise ParameterError(
                    f"Disc {key} must be a non-empty string, got {getattr(self, key)!r}"
                )
        positive_float("radius", self.radius)
        positive_float("height", self.height)
        if len(self.rgba) != 4 or not all(0.0 <= float(c) <= 1.0 for c in self.rgba):
            raise ParameterError(f"Disc rgba must be 4 numbers in [0, 1], got {self.rgba!r}")


@dataclass(frozen=True)
class BodyBox:
    """One collision body as drawn: a box in ``world``.

    Attributes:
        name: The body's name (its frame).
        x, y: The centre of its segment [m].
        yaw: The segment's direction [rad].
        segment: The segment's length [m].
        length: The box's length along the segment (a capsule's caps included) [m].
        width: Its width (twice the body's radius) [m].
        contact: ``"touching"`` or ``"lifted"`` for a body declared with ``contact=``,
            ``""`` for any other.
    """

    name: str
    x: float
    y: float
    yaw: float
    segment: float
    length: float
    width: float
    contact: str

    @property
    def rgba(self) -> foxglove.Color:
        """Green touching, grey lifted, blue for a body without contact."""
        return {"touching": TOUCHING, "lifted": LIFTED}.get(self.contact, BODY)


@dataclass(frozen=True)
class RobotScene:
    """Foxglove's view of a planar robot (see the module doc).

    Args:
        model: The robot's compiled model (planar: its points have two coordinates).
        modes: Its mode space: a mode number's active rows say which bodies touch.
        base: The indices in ``q`` of the base frame's ``x``, ``y`` and heading.
        base_frame: The base frame's name (``"head"`` for the snake).
        discs: What else to draw from the run's channels.
        body_height: How tall the bodies are drawn [m].
        rate: At most this many scene samples per second [Hz] are written.
    """

    model: CompiledModel
    modes: ModeSpace
    base: tuple[int, int, int] = (0, 1, 2)
    base_frame: str = "base"
    discs: tuple[Disc, ...] = ()
    body_height: float = 0.03
    rate: float = 20.0
    _contacts: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.model.dimension != 2:
            raise ParameterError(
                f"RobotScene draws planar models; {self.model.name!r} has points of "
                f"{self.model.dimension} coordinates"
            )
        if len(self.base) != 3 or not all(0 <= i < self.model.n_q for i in self.base):
            raise ParameterError(
                f"base must be 3 indices into q (0..{self.model.n_q - 1}) of x, y and "
                f"heading, got {self.base!r}"
            )
        if not (self.rate > 0 and math.isfinite(self.rate)):
            raise ParameterError(f"rate must be a positive number [Hz], got {self.rate!r}")
        object.__setattr__(
            self, "_contacts", tuple(int(r) for r in self.model.collision_contact_rows)
        )

    @property
    def body_names(self) -> tuple[str, ...]:
        """The collision bodies' frame names, in the model's order."""
        return self.model.collision_body_names

    def body_poses(self, q: FloatArray) -> FloatArray:
        """Each body frame's ``(x, y, yaw)`` in ``world``, shape ``(S, 3)``."""
        starts, ends = self.model.collision_segments(q)
        along = ends - starts
        yaw = np.where(
            np.hypot(along[:, 0], along[:, 1]) > 0.0, np.arctan2(along[:, 1], along[:, 0]), 0.0
        )
        return np.column_stack([starts, yaw])

    def transforms(self, nanoseconds: int, q: FloatArray) -> dict[str, Any]:
        """``foxglove.FrameTransforms``: ``world -> base -> every body``."""
        x, y, heading = (float(q[i]) for i in self.base)
        cos, sin = math.cos(heading), math.sin(heading)
        chain = [foxglove.frame_transform(nanoseconds, WORLD, self.base_frame, x, y, heading)]
        for name, (bx, by, yaw) in zip(self.body_names, self.body_poses(q), strict=True):
            dx, dy = bx - x, by - y  # the body's origin in the base frame
            chain.append(
                foxglove.frame_transform(
                    nanoseconds,
                    self.base_frame,
                    name,
                    cos * dx + sin * dy,
                    -sin * dx + cos * dy,
                    float(yaw) - heading,
                )
            )
        return {"transforms": chain}

    def head_pose(self, nanoseconds: int, q: FloatArray) -> dict[str, Any]:
        """``foxglove.PoseInFrame`` of the base frame in ``world``."""
        x, y, heading = (float(q[i]) for i in self.base)
        return foxglove.pose_in_frame(nanoseconds, WORLD, x, y, heading)

    def body_boxes(self, q: FloatArray, mode: int) -> list[BodyBox]:
        """Every collision body as the box it is drawn as, in ``world``, with its contact
        in ``mode`` (a mode number)."""
        active = set(self.modes.mode(int(mode)).rows)
        starts, ends = self.model.collision_segments(q)
        along = ends - starts
        lengths = np.hypot(along[:, 0], along[:, 1])
        boxes = []
        for name, start, step, length, radius, shape, row in zip(
            self.body_names,
            starts,
            along,
            lengths,
            self.model.collision_radii,
            self.model.collision_shapes,
            self._contacts,
            strict=True,
        ):
            yaw = math.atan2(float(step[1]), float(step[0])) if length > 0.0 else 0.0
            long = float(length) + (2.0 * float(radius) if shape == "capsule" else 0.0)
            contact = "" if row < 0 else ("touching" if row in active else "lifted")
            boxes.append(
                BodyBox(
                    name,
                    float(start[0] + step[0] / 2),
                    float(start[1] + step[1] / 2),
                    yaw,
                    float(length),
                    long,
                    2.0 * float(radius),
                    contact,
                )
            )
        return boxes

    def bodies(self, nanoseconds: int, q: FloatArray, mode: int) -> dict[str, Any]:
        """``foxglove.SceneUpdate`` of every body, each drawn in its own frame (so that it
        follows ``/tf``) and coloured by contact in ``mode`` (a mode number)."""
        entities = []
        for box in self.body_boxes(q, mode):
            metadata = {"contact": box.contact} if box.contact else {}
            cube = foxglove.cube(
                (box.segment / 2, 0.0), 0.0, (box.length, box.width, self.body_height), box.rgba
            )
            entities.append(
                foxglove.entity(nanoseconds, box.name, box.name, cubes=[cube], metadata=metadata)
            )
        return foxglove.scene_update(entities)

    def discs_at(self, nanoseconds: int, channels: Mapping[str, float]) -> dict[str, Any]:
        """``foxglove.SceneUpdate`` of every disc whose channels are finite, in ``world``."""
        entities = []
        for disc in self.discs:
            x, y = channels.get(disc.x_channel, math.nan), channels.get(disc.y_channel, math.nan)
            if math.isfinite(x) and math.isfinite(y):
                cylinder = foxglove.cylinder((x, y), disc.radius, disc.height, disc.rgba)
                entities.append(
                    foxglove.entity(
                        nanoseconds, WORLD, disc.name, cylinders=[cylinder], frame_locked=False
                    )
                )
        return foxglove.scene_update(entities)
