r"""Cost functions $V(q)$ and their exact gradients (eqs. (5), (8), (9)).

The null-space term of eq. (5) needs $\eta = (\partial V/\partial\phi)^T$; the mode
search of eq. (13) integrates $V$ along predictions.

- [`base`][hybridkit.costs.base]: [`Cost`][hybridkit.costs.base.Cost], the base class: a
  cost defines ``value_and_gradient`` and inherits the rest;
- [`inverse_determinant`][hybridkit.costs.inverse_determinant]: $b/\det(\tilde A^T\tilde
  A)$, the singularity term of eq. (9);
- [`expression`][hybridkit.costs.expression]: a compiled sympy expression $f(q, p(t))$,
  such as the obstacle term of eq. (9);
- [`joint_barrier`][hybridkit.costs.joint_barrier]: a barrier at the joint limits;
- [`clearance`][hybridkit.costs.clearance]: an obstacle term on the surface clearance of
  the model's collision bodies (the obstacle's radius counts);
- [`sum`][hybridkit.costs.sum]: a sum of terms;
- [`zero`][hybridkit.costs.zero]: no sub-task.
"""

from hybridkit.costs.base import Cost
from hybridkit.costs.clearance import ObstacleClearanceCost
from hybridkit.costs.expression import ExpressionCost
from hybridkit.costs.inverse_determinant import InverseDeterminantCost
from hybridkit.costs.joint_barrier import JointLimitBarrierCost
from hybridkit.costs.sum import SumCost
from hybridkit.costs.zero import ZeroCost

__all__ = [
    "Cost",
    "ExpressionCost",
    "InverseDeterminantCost",
    "JointLimitBarrierCost",
    "ObstacleClearanceCost",
    "SumCost",
    "ZeroCost",
]
