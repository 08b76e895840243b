r"""The cost of eq. (9): obstacle proximity and singularity.

$$
V(q) = a \sum_{i=1}^{n} \frac{1}{d_i} + \frac{b}{\det(\tilde A_\sigma^T \tilde A_\sigma)}
$$

with $d_i$ the distance from link $i$'s centre to the obstacle centre $(x_{ob},
y_{ob})$. The first term is a sympy expression compiled with its exact gradient
([`hybridkit.compile_scalar_function`][hybridkit.compile_scalar_function]), the obstacle
centre a run-time parameter; the second is
[`hybridkit.InverseDeterminantCost`][hybridkit.costs.inverse_determinant.InverseDeterminantCost]
(Jacobi's formula).

Its surface form ([`surface_cost`][hybridkit_snake.cost.surface_cost], ``obstacle_term =
"surface"``) replaces $1/d_i$ by $1/c_i$, $c_i$ the gap between the obstacle disc and
link $i$'s widened body
([`hybridkit.ObstacleClearanceCost`][hybridkit.costs.clearance.ObstacleClearanceCost]),
so the obstacle's radius counts.
"""

from __future__ import annotations

import sympy as sp

from hybridkit import (
    CompilationCache,
    CompiledScalarFunction,
    ExpressionCost,
    InverseDeterminantCost,
    KinematicModel,
    ObstacleClearanceCost,
    ParameterSource,
    SumCost,
    compile_scalar_recipe,
    positive_float,
    source_hash,
)
from hybridkit_snake.obstacle import MovingObstacle
from hybridkit_snake.robot import SnakeGeometry, SnakeRobot, build_model, model_recipe


def inverse_distance(
    n_links: int, geometry: SnakeGeometry, declaration: KinematicModel | None = None
) -> tuple[sp.Expr, tuple[sp.Symbol, ...], tuple[sp.Symbol, ...]]:
    r"""$\sum_i 1/d_i$ of eq. (9): the expression, the coordinates ``q`` and the
    parameters ``(x_ob, y_ob)``, the obstacle centre.

    ``declaration`` is [`build_model`][hybridkit_snake.robot.build_model]'s, if already
    built.
    """
    declaration = declaration or build_model(n_links, geometry)
    x_ob, y_ob = sp.symbols("x_ob y_ob")
    total = sp.Integer(0)
    for i in range(1, n_links + 1):
        cx, cy = declaration.points[f"center_{i}"]
        total += 1 / sp.sqrt((cx - x_ob) ** 2 + (cy - y_ob) ** 2)
    return total, declaration.q, (x_ob, y_ob)


def inverse_distance_function(
    robot: SnakeRobot, cache: CompilationCache | None = None
) -> CompiledScalarFunction:
    r"""$\sum_i 1/d_i$ as a compiled function of ``q`` and ``(x_ob, y_ob)``."""
    recipe = "inverse distance " + model_recipe(robot.n_links, robot.geometry)
    recipe += " " + source_hash(inverse_distance_function, inverse_distance)
    return compile_scalar_recipe(
        recipe,
        f"snake-{robot.n_links}-inverse-distance",
        lambda: inverse_distance(robot.n_links, robot.geometry),
        cache,
    )


def paper_cost(
    robot: SnakeRobot,
    obstacle: ParameterSource,
    a: float,
    b: float,
    cache: CompilationCache | None = None,
) -> SumCost:
    """Eq. (9) with weights ``a`` [m] and ``b`` and the obstacle centre from ``obstacle``."""
    positive_float("a", a)
    positive_float("b", b)
    return SumCost(
        [
            ExpressionCost(inverse_distance_function(robot, cache), obstacle, a),
            InverseDeterminantCost(b),
        ]
    )


def surface_cost(robot: SnakeRobot, obstacle: MovingObstacle, a: float, b: float) -> SumCost:
    """Eq. (9) on surface clearance: ``a sum_i 1/c_i + b / det(A~^T A~)``, with ``c_i`` the
    gap [m] between the obstacle disc and link ``i``'s body widened by ``l_w``."""
    positive_float("a", a)
    positive_float("b", b)
    return SumCost(
        [
            ObstacleClearanceCost(robot.model, obstacle.motion, obstacle.radius, a),
            InverseDeterminantCost(b),
        ]
    )
