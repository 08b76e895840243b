"""Eq. (9) and its gradient."""

from __future__ import annotations

import numpy as np
import pytest
from hybridkit_snake.cost import paper_cost

from hybridkit import CompilationCache, LinearMotion, evaluate_mode


def test_eq_9_value_and_gradient(snake6):
    obstacle = LinearMotion([-0.4, -0.2], [0.01, 0.02])
    cost = paper_cost(snake6, obstacle, a=10.0, b=1.0, cache=CompilationCache(None))
    q = np.array([-0.01, -0.01, 3.24, -0.52, -0.52, 0.52, 0.52, 0.52])
    mode = snake6.mode_of([2, 3, 5, 6])
    t = 3.0
    kinematics = evaluate_mode(snake6.model, q, mode, with_derivative=True)
    value, gradient = cost.value_and_gradient(kinematics, t)
    distances = np.linalg.norm(snake6.link_centers(q) - obstacle.at(t), axis=1)
    A_t, _ = snake6.mode_matrices(q, mode)
    assert value == pytest.approx(
        10.0 * np.sum(1 / distances) + 1.0 / np.linalg.det(A_t.T @ A_t), rel=1e-12
    )
    h = 1e-6
    for k in range(q.size):
        step = np.eye(q.size)[k] * h
        numeric = (
            cost.value(evaluate_mode(snake6.model, q + step, mode), t)
            - cost.value(evaluate_mode(snake6.model, q - step, mode), t)
        ) / (2 * h)
        assert gradient[k] == pytest.approx(numeric, rel=1e-6, abs=1e-6)
