"""An independent numeric model of the snake: plain numpy forward kinematics, no sympy."""

from __future__ import annotations

import numpy as np


def forward_kinematics(q: np.ndarray, n: int, l_f=0.088, l_b=0.088, l_g=0.088):
    """Joints P_1..P_{n+1}, axles a_2..a_n, link CoGs and the link angles."""
    x, y, theta_h = q[:3]
    thetas = theta_h + np.concatenate([[0.0], np.cumsum(q[3:])])
    joints = [np.array([x, y])]
    for theta in thetas:
        joints.append(joints[-1] + (l_f + l_b) * np.array([np.cos(theta), np.sin(theta)]))
    joints = np.array(joints)
    e = np.column_stack([np.cos(thetas), np.sin(thetas)])
    axles = joints[:-1] + l_f * e
    cogs = joints[:-1] + l_g * e
    return joints, axles, cogs, thetas


def constraint_matrices(q: np.ndarray, n: int, h: float = 1e-6):
    """A, B from n_i . da_i/dq, the derivative by central finite differences."""
    _, _, _, thetas = forward_kinematics(q, n)
    rows = []
    for i in range(1, n):  # links 2..n
        normal = np.array([-np.sin(thetas[i]), np.cos(thetas[i])])
        row = []
        for k in range(q.size):
            step = np.zeros(q.size)
            step[k] = h
            plus = forward_kinematics(q + step, n)[1][i]
            minus = forward_kinematics(q - step, n)[1][i]
            row.append(normal @ (plus - minus) / (2 * h))
        rows.append(row)
    rows = np.array(rows)
    return rows[:, :3], -rows[:, 3:]
