"""Foxglove's message schemas in their JSON encoding: what its 3D panel draws.

Foxglove recognises a channel by its schema *name* (``foxglove.FrameTransforms``,
``foxglove.PoseInFrame``, ``foxglove.SceneUpdate``) and reads JSON messages whose fields
follow the published schemas (https://docs.foxglove.dev/docs/sdk/schemas): times are
``{"sec", "nsec"}``, poses ``{"position": {x, y, z}, "orientation": {x, y, z, w}}``,
colours ``{r, g, b, a}`` in [0, 1]. The builders here write those fields for planar
robots (every pose in the ground plane ``z = 0``, turned about ``z``);
[`SCHEMAS`][hybridkit.records.foxglove.SCHEMAS] holds a JSON schema for each, declaring
the fields used, for the MCAP schema records.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

FRAME_TRANSFORMS = "foxglove.FrameTransforms"
POSE_IN_FRAME = "foxglove.PoseInFrame"
SCENE_UPDATE = "foxglove.SceneUpdate"

Color = tuple[float, float, float, float]
"""``(r, g, b, a)``, each in [0, 1]."""


def _object(**properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": properties}


_NUMBER: dict[str, Any] = {"type": "number"}
_STRING: dict[str, Any] = {"type": "string"}
_TIME = _object(sec={"type": "integer", "minimum": 0}, nsec={"type": "integer", "minimum": 0})
_VECTOR3 = _object(x=_NUMBER, y=_NUMBER, z=_NUMBER)
_QUATERNION = _object(x=_NUMBER, y=_NUMBER, z=_NUMBER, w=_NUMBER)
_POSE = _object(position=_VECTOR3, orientation=_QUATERNION)
_COLOR = _object(r=_NUMBER, g=_NUMBER, b=_NUMBER, a=_NUMBER)
_FRAME_TRANSFORM = _object(
    timestamp=_TIME,
    parent_frame_id=_STRING,
    child_frame_id=_STRING,
    translation=_VECTOR3,
    rotation=_QUATERNION,
)
_PRIMITIVE = _object(pose=_POSE, size=_VECTOR3, color=_COLOR)
_CYLINDER = _object(
    pose=_POSE, size=_VECTOR3, bottom_scale=_NUMBER, top_scale=_NUMBER, color=_COLOR
)
_ENTITY = _object(
    timestamp=_TIME,
    frame_id=_STRING,
    id=_STRING,
    lifetime=_TIME,
    frame_locked={"type": "boolean"},
    metadata={"type": "array", "items": _object(key=_STRING, value=_STRING)},
    cubes={"type": "array", "items": _PRIMITIVE},
    spheres={"type": "array", "items": _PRIMITIVE},
    cylinders={"type": "array", "items": _CYLINDER},
)

SCHEMAS: dict[str, dict[str, Any]] = {
    FRAME_TRANSFORMS: {
        "title": FRAME_TRANSFORMS,
        **_object(transforms={"type": "array", "items": _FRAME_TRANSFORM}),
    },
    POSE_IN_FRAME: {
        "title": POSE_IN_FRAME,
        **_object(timestamp=_TIME, frame_id=_STRING, pose=_POSE),
    },
    SCENE_UPDATE: {
        "title": SCENE_UPDATE,
        **_object(
            deletions={
                "type": "array",
                "items": _object(timestamp=_TIME, type=_NUMBER, id=_STRING),
            },
            entities={"type": "array", "items": _ENTITY},
        ),
    },
}
"""A JSON schema of each Foxglove message written, by its schema name."""


def timestamp(nanoseconds: int) -> dict[str, int]:
    """Foxglove's ``time``: whole seconds and the nanoseconds past them."""
    seconds, rest = divmod(int(nanoseconds), 1_000_000_000)
    return {"sec": seconds, "nsec": rest}


def planar_pose(x: float, y: float, yaw: float) -> dict[str, dict[str, float]]:
    """Foxglove's ``Pose`` of a point ``(x, y)`` [m] in the plane ``z = 0``, turned by
    ``yaw`` [rad] about ``z``."""
    return {
        "position": {"x": float(x), "y": float(y), "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
    }


def frame_transform(
    nanoseconds: int, parent: str, child: str, x: float, y: float, yaw: float
) -> dict[str, Any]:
    """Foxglove's ``FrameTransform``: frame ``child`` at ``(x, y)``, turned by ``yaw``, in
    ``parent``."""
    pose = planar_pose(x, y, yaw)
    return {
        "timestamp": timestamp(nanoseconds),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": pose["position"],
        "rotation": pose["orientation"],
    }


def pose_in_frame(nanoseconds: int, frame: str, x: float, y: float, yaw: float) -> dict[str, Any]:
    """Foxglove's ``PoseInFrame``."""
    return {"timestamp": timestamp(nanoseconds), "frame_id": frame, "pose": planar_pose(x, y, yaw)}


def color(rgba: Color) -> dict[str, float]:
    """Foxglove's ``Color``."""
    r, g, b, a = (float(c) for c in rgba)
    return {"r": r, "g": g, "b": b, "a": a}


def cube(center: Sequence[float], yaw: float, size: Sequence[float], rgba: Color) -> dict[str, Any]:
    """A ``CubePrimitive`` of ``size`` ``(x, y, z)`` [m] standing on the ground, centred
    above ``center`` ``(x, y)``."""
    sx, sy, sz = (float(s) for s in size)
    pose = planar_pose(center[0], center[1], yaw)
    pose["position"]["z"] = sz / 2  # standing on the ground
    return {
        "pose": pose,
        "size": {"x": sx, "y": sy, "z": sz},
        "color": color(rgba),
    }


def cylinder(center: Sequence[float], radius: float, height: float, rgba: Color) -> dict[str, Any]:
    """An upright ``CylinderPrimitive`` of ``radius`` and ``height`` [m] standing on the
    ground at ``center`` ``(x, y)``."""
    pose = planar_pose(center[0], center[1], 0.0)
    pose["position"]["z"] = height / 2
    diameter = 2.0 * float(radius)
    return {
        "pose": pose,
        "size": {"x": diameter, "y": diameter, "z": float(height)},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": color(rgba),
    }


def entity(
    nanoseconds: int,
    frame: str,
    identifier: str,
    *,
    cubes: Sequence[dict[str, Any]] = (),
    cylinders: Sequence[dict[str, Any]] = (),
    metadata: dict[str, str] | None = None,
    frame_locked: bool = True,
) -> dict[str, Any]:
    """A ``SceneEntity`` in ``frame``, until replaced; following the frame as it moves
    (``frame_locked``), or staying where it was drawn."""
    return {
        "timestamp": timestamp(nanoseconds),
        "frame_id": frame,
        "id": identifier,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
        "arrows": [],
        "cubes": list(cubes),
        "spheres": [],
        "cylinders": list(cylinders),
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }


def scene_update(entities: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A ``SceneUpdate`` replacing ``entities`` (by id), deleting none."""
    return {"deletions": [], "entities": list(entities)}
