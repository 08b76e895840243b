"""The moving obstacle of section 4 and the robot's clearance from it.

The obstacle is a disc moving at constant velocity. It collides with the robot when it
touches a link's body (the segment between the link's joints, widened by ``l_w`` on each
side) or a wheel (its box seen from above, whose outer face is ``l_w + wheel_width / 2``
from the link's centre line). ``clearance`` is the least such gap (negative in
contact), computed here from the joints: an independent reference for the model's
collision bodies, which the run's stop guard
([`collision_guard`][hybridkit_snake.obstacle.collision_guard]) and its ``clearance``
channel evaluate (compiled where the system runs compiled). The paper's
$d_{min} = \\min_i d_i$ is measured from the link centres instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hybridkit import (
    FloatArray,
    LinearMotion,
    ObstacleClearanceGuard,
    ParameterSource,
    as_vector,
    positive_float,
    segment_distances,
)
from hybridkit_snake.robot import SnakeRobot


@dataclass(frozen=True, init=False)
class MovingObstacle:
    """A disc of ``radius`` [m] centred at ``start + velocity * t`` [m], or wherever a
    live source measures it
    ([`measured`][hybridkit_snake.obstacle.MovingObstacle.measured]).

    Attributes:
        motion: The centre over time: a
            [`hybridkit.LinearMotion`][hybridkit.parameters.LinearMotion] (the
            scenario's script), or a live source
            ([`hybridkit.LiveParameters`][hybridkit.running.live_parameters.LiveParameters],
            section 5).
        radius: The disc's radius [m].
    """

    motion: ParameterSource
    radius: float

    def __init__(self, start: ArrayLike, velocity: ArrayLike, radius: float) -> None:
        object.__setattr__(
            self,
            "motion",
            LinearMotion(
                as_vector("obstacle start", start, 2), as_vector("obstacle velocity", velocity, 2)
            ),
        )
        object.__setattr__(self, "radius", positive_float("obstacle radius", radius))

    @classmethod
    def measured(cls, source: ParameterSource, radius: float) -> MovingObstacle:
        """The obstacle where ``source`` measures its centre (two values, x and y)."""
        obstacle = cls.__new__(cls)
        object.__setattr__(obstacle, "motion", source)
        object.__setattr__(obstacle, "radius", positive_float("obstacle radius", radius))
        return obstacle

    def center(self, t: float) -> FloatArray:
        """The centre at time ``t``."""
        return self.motion.at(t)


@dataclass(frozen=True)
class Clearance:
    """Distances between the robot and the obstacle at one instant [m]."""

    robot: SnakeRobot
    obstacle: MovingObstacle

    def clearance(self, q: FloatArray, t: float) -> float:
        """Gap between the obstacle disc and the nearest widened link or wheel (negative
        in contact)."""
        centre = self.obstacle.center(t)
        joints = self.robot.joint_positions(q)
        links = segment_distances(centre, joints[:-1], joints[1:]).min() - self.robot.l_w
        return float(min(links, self.wheel_clearance(centre, joints)) - self.obstacle.radius)

    def wheel_clearance(self, point: FloatArray, joints: FloatArray) -> float:
        """The least signed distance [m] from ``point`` to a wheel's box (negative
        inside), in each box's own frame: ``|max(|local| - half extents, 0)|`` outside,
        the largest ``|local| - half extent`` inside (the wheels of links 2..n, from the
        joints: the axle ``l_f`` along the link, the centres ``+-l_w`` on its normal)."""
        geometry = self.robot.geometry
        starts = joints[1:-1]
        edges = joints[2:] - starts  # links 2..n
        length = np.hypot(edges[:, 0], edges[:, 1])
        cos, sin = edges[:, 0] / length, edges[:, 1] / length  # along the link
        # the point from each axle centre (l_f along the link), in the link's frame
        dx = point[0] - starts[:, 0] - geometry.l_f * cos
        dy = point[1] - starts[:, 1] - geometry.l_f * sin
        x = np.abs(dx * cos + dy * sin)
        y = dy * cos - dx * sin
        # per wheel (left side, then right), how far beyond its half extents
        beyond_x = np.tile(x - geometry.wheel_diameter / 2, 2)
        beyond_y = np.abs(np.concatenate([y - geometry.l_w, y + geometry.l_w]))
        beyond_y -= geometry.wheel_width / 2
        inside = np.maximum(beyond_x, beyond_y)
        outside = np.hypot(np.maximum(beyond_x, 0.0), np.maximum(beyond_y, 0.0))
        return float(np.where(inside > 0.0, outside, inside).min())

    def center_distance(self, q: FloatArray, t: float) -> float:
        """The paper's ``d_min``: least distance from a link centre to the obstacle centre."""
        offsets = self.robot.link_centers(q) - self.obstacle.center(t)
        return float(np.sqrt((offsets * offsets).sum(axis=1).min()))  # sqrt is monotone


COLLISION = "collision (obstacle touches a link)"
"""The name of the stop guard that ends a run at the first collision."""


def collision_guard(robot: SnakeRobot, obstacle: MovingObstacle) -> ObstacleClearanceGuard:
    """The stop guard that ends a run at the instant of the first collision: a
    [`hybridkit.ObstacleClearanceGuard`][hybridkit.guards.obstacle_clearance.ObstacleClearanceGuard]
    on the obstacle itself (no safety distance), whose margin over the model's collision
    bodies (each link's widened body, each wheel's box) is
    [`Clearance.clearance`][hybridkit_snake.obstacle.Clearance.clearance] (tested equal to
    rounding), and which runs compiled where the system does."""
    return ObstacleClearanceGuard(robot.model, obstacle.motion, obstacle.radius, name=COLLISION)
