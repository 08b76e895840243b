r"""Cost functions :math:`V(q)` and their exact gradients (eqs. (5), (8), (9)).

The null-space term of eq. (5) needs :math:`\eta = (\partial V/\partial\phi)^T`; the
mode search of eq. (13) integrates :math:`V` along predictions.

- :mod:`~hybridkit.costs.base`: :class:`Cost`, the base class: a cost defines
  ``value_and_gradient`` and inherits the rest;
- :mod:`~hybridkit.costs.inverse_determinant`: :math:`b/\det(\tilde A^T\tilde A)`, the
  singularity term of eq. (9);
- :mod:`~hybridkit.costs.expression`: a compiled sympy expression :math:`f(q, p(t))`, such
  as the obstacle term of eq. (9);
- :mod:`~hybridkit.costs.joint_barrier`: a barrier at the joint limits;
- :mod:`~hybridkit.costs.clearance`: an obstacle term on the surface clearance of the
  model's collision bodies (the obstacle's radius counts);
- :mod:`~hybridkit.costs.sum`: a sum of terms;
- :mod:`~hybridkit.costs.zero`: no sub-task.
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
