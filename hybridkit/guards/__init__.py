"""Guards: signed margins that decide which switches and predicted flows are allowed.

A guard returns a margin; ``margin >= 0`` means satisfied, and its size says by how
much.

- [`base`][hybridkit.guards.base]: [`SwitchGuard`][hybridkit.guards.base.SwitchGuard]
  (checked once at a switching instant, like eq. (10)) and
  [`FlowGuard`][hybridkit.guards.base.FlowGuard] (checked along a flow in one mode, like
  eqs. (11), (12)), and [`GuardViolation`][hybridkit.guards.base.GuardViolation];
- [`determinant`][hybridkit.guards.determinant]: eq. (12), ``det(A~^T A~) > c_s``;
- [`static_stability`][hybridkit.guards.static_stability]: eqs. (10) and (11), the
  centre of gravity inside the support polygon;
- [`joint_limits`][hybridkit.guards.joint_limits]: every actuated coordinate within its
  bounds;
- [`self_collision`][hybridkit.guards.self_collision]: the model's capsule bodies apart;
- [`obstacle_clearance`][hybridkit.guards.obstacle_clearance]: a moving obstacle kept
  clear of them, where a prediction puts it.
"""

from hybridkit.guards.base import FlowGuard, GuardViolation, SwitchGuard
from hybridkit.guards.determinant import DeterminantGuard
from hybridkit.guards.joint_limits import JointLimitGuard
from hybridkit.guards.obstacle_clearance import ObstacleClearanceGuard
from hybridkit.guards.self_collision import SelfCollisionGuard, pair_clearances
from hybridkit.guards.static_stability import (
    CommonSupportGuard,
    SupportPolygonGuard,
    grounded_support_margin,
)

__all__ = [
    "CommonSupportGuard",
    "DeterminantGuard",
    "FlowGuard",
    "GuardViolation",
    "JointLimitGuard",
    "ObstacleClearanceGuard",
    "SelfCollisionGuard",
    "SupportPolygonGuard",
    "SwitchGuard",
    "grounded_support_margin",
    "pair_clearances",
]
