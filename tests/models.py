"""Reference models used as test fixtures.

``trailer_train``: a wheelless tractor (its pose is ``w``) pulling four trailers on
off-axle hitches; each hitch angle is actuated and each trailer's axle may lift. The
last trailer's row is declared as a raw Pfaffian row, the others as no-slip points, so
both declaration paths are exercised. Nothing in it is snake-shaped: hitch offsets,
masses and wheel tracks all differ per trailer.
"""

from __future__ import annotations

import sympy as sp

from hybridkit import CompilationCache, KinematicModel

HITCH_OFFSETS = (0.12, 0.09, 0.15, 0.1)  # hitch behind the previous body's reference point [m]
AXLE_DISTANCES = (0.2, 0.25, 0.18, 0.22)  # axle behind the hitch [m]
TRACKS = (0.05, 0.07, 0.06, 0.08)  # half wheel track [m]
MASSES = (2.0, 1.0, 1.5, 0.7, 1.2)  # tractor, trailers [kg]
TRAILERS = 4


def trailer_train(collision_radius: float | None = None) -> KinematicModel:
    """The declaration of the trailer train (3 controlled, 4 actuated coordinates).

    With ``collision_radius`` it also declares capsule bodies: the tractor from its
    reference point to the first hitch, each trailer from its hitch to its axle;
    bodies sharing a hitch may touch.
    """
    x, y, theta = sp.symbols("x y theta")
    beta = sp.symbols(f"beta_1:{TRAILERS + 1}")
    model = KinematicModel("trailer-train", w=(x, y, theta), phi=beta)
    reference = sp.Matrix([x, y])
    heading = theta
    model.add_body("tractor", list(reference), MASSES[0])
    for i in range(TRAILERS):
        back = sp.Matrix([sp.cos(heading), sp.sin(heading)])
        hitch = reference - HITCH_OFFSETS[i] * back
        if collision_radius is not None and i == 0:
            model.add_collision_body("tractor", list(reference), list(hitch), collision_radius)
        heading = heading + beta[i]
        along = sp.Matrix([sp.cos(heading), sp.sin(heading)])
        normal = sp.Matrix([-sp.sin(heading), sp.cos(heading)])
        axle = hitch - AXLE_DISTANCES[i] * along
        wheels = [list(axle + TRACKS[i] * normal), list(axle - TRACKS[i] * normal)]
        if i < TRAILERS - 1:
            model.add_no_slip_constraint(f"axle_{i + 1}", list(axle), list(normal), wheels)
        else:
            coefficients = normal.T * axle.jacobian(sp.Matrix(model.q))
            model.add_pfaffian_constraint(f"axle_{i + 1}", list(coefficients), wheels)
        model.add_body(f"trailer_{i + 1}", list(axle), MASSES[i + 1])
        model.add_point(f"axle_{i + 1}", list(axle))
        if collision_radius is not None:
            model.add_collision_body(f"trailer_{i + 1}", list(hitch), list(axle), collision_radius)
            model.allow_contact("tractor" if i == 0 else f"trailer_{i}", f"trailer_{i + 1}")
        reference = axle
    return model


def axle_points(model: KinematicModel) -> list[tuple[sp.Expr, ...]]:
    """The symbolic axle centres, in row order."""
    return [model.points[f"axle_{i}"] for i in range(1, TRAILERS + 1)]


def axle_normals(model: KinematicModel) -> list[tuple[sp.Expr, sp.Expr]]:
    """The symbolic axle directions ``n_i`` (the no-slip directions), in row order."""
    theta = model.w[2]
    normals = []
    for i in range(TRAILERS):
        heading = theta + sum(model.phi[: i + 1])
        normals.append((-sp.sin(heading), sp.cos(heading)))
    return normals


def memory_cache() -> CompilationCache:
    """A fresh in-memory cache, so tests never depend on the disk cache."""
    return CompilationCache(None)


TRAIN_START = (0.0, 0.0, 0.0, 0.35, -0.45, 0.5, -0.3)


def train_system(
    model,
    K=1.0,
    k_n=-0.05,
    obstacle_velocity=(0.0, 0.0),
    flow_guards=(),
    stop_guards=(),
    graph=None,
    cost=None,
    controller=None,
):
    """The trailer train tracking a slow straight line while staying clear of a point.

    The mode graph is complete with the eq. (10) switch guard unless ``graph`` is given.
    """
    import numpy as np

    from hybridkit import (
        CommonSupportGuard,
        ExpressionCost,
        HybridSystem,
        InverseDeterminantCost,
        LinearMotion,
        LinearReference,
        ModeGraph,
        PseudoInverseController,
        SumCost,
        compile_scalar_function,
    )

    declaration = trailer_train()
    ox, oy = sp.symbols("o_x o_y")
    inverse_distance = sum(
        1 / sp.sqrt((p[0] - ox) ** 2 + (p[1] - oy) ** 2) for p in axle_points(declaration)
    )
    function = compile_scalar_function(
        "train-obstacle", inverse_distance, declaration.q, (ox, oy), memory_cache()
    )
    obstacle = LinearMotion(np.array([-0.3, 0.4]), np.array(obstacle_velocity))
    if cost is None:
        cost = SumCost([ExpressionCost(function, obstacle, 0.05), InverseDeterminantCost(0.01)])
    reference = LinearReference([0.0, 0.0, 0.0], [0.01, 0.0, 0.0])
    if graph is None:
        graph = ModeGraph.complete(train_space(), [CommonSupportGuard(model)])
    return HybridSystem(
        model,
        train_space(),
        graph,
        controller or PseudoInverseController(K, k_n),
        cost,
        reference,
        tuple(flow_guards),
        tuple(stop_guards),
    )


def train_space():
    from hybridkit import ModeSpace

    return ModeSpace(TRAILERS, min_active=3, label_prefix="axles on ground ")


def closed_loop_states_agreeing(system, spread: float, seed: int, states: int = 30) -> int:
    """The compiled closed loop of the trailer train ``system`` against its numpy path
    at ``states`` random states within ``spread`` of the start, in random modes and
    times: ``u`` and ``w'`` to 1e-9, ``V`` to 1e-12 relative (asserted); returns how many
    states were compared (those where ``A~`` is regular)."""
    import dataclasses

    import numpy as np
    import pytest

    from hybridkit.backend import closed_loop

    loop = closed_loop(system)
    assert loop is not None
    reference = dataclasses.replace(system, backend="numpy")
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(states):
        q = np.array(TRAIN_START) + rng.uniform(-spread, spread, len(TRAIN_START))
        mode = tuple(train_space())[int(rng.integers(0, 4))]
        t = float(rng.uniform(0.0, 5.0))
        fast, value = loop.evaluate(q, t, mode)
        if fast is None:
            continue
        expected = reference.evaluate(q, t, mode)
        np.testing.assert_allclose(fast[3:], expected.control.u, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast[:3], expected.w_rate, rtol=0, atol=1e-9)
        assert value == pytest.approx(expected.cost, rel=1e-12)
        checked += 1
    return checked
