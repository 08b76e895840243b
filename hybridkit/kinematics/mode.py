"""Eq. (2): the constraint matrices of one mode, evaluated at one configuration.

[`evaluate_mode`][hybridkit.kinematics.mode.evaluate_mode] selects the active rows of
``A(q)``, ``B(q)`` (and, when a cost needs it, of ``dA/dq``) and computes the
singularity measures every consumer reads: ``det(A~^T A~)`` (eq. (12)) and the smallest
singular value of ``A~``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.modes.space import Mode
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class ModeKinematics:
    """``A~``, ``B~`` of eq. (2) for one mode at one configuration.

    Attributes:
        q: The configuration ``(w, phi)``.
        mode: The mode whose active rows were kept.
        A_tilde: Shape ``(m_active, n_w)``.
        B_tilde: Shape ``(m_active, n_phi)``.
        dA_tilde_dq: Shape ``(m_active, n_w, n_q)``, or None when not requested.
        det: ``det(A~^T A~)``.
        sigma_min: Smallest singular value of ``A~`` (0 when ``A~`` has fewer rows than
            columns).
        sigma_max: Largest singular value of ``A~``.
    """

    q: FloatArray
    mode: Mode
    A_tilde: FloatArray
    B_tilde: FloatArray
    dA_tilde_dq: FloatArray | None
    det: float
    sigma_min: float
    sigma_max: float = 0.0


def evaluate_mode(
    model: CompiledModel, q: FloatArray, mode: Mode, with_derivative: bool = False
) -> ModeKinematics:
    """Evaluate eq. (2) for ``mode`` at ``q``.

    ``q`` must already be a finite float array of length ``model.n_q`` (this is the hot
    path;
    [`CompiledModel.check_q`][hybridkit.symbolic.compiled_model.CompiledModel.check_q]
    makes one).
    """
    rows = list(mode.rows)
    dA_tilde: FloatArray | None
    if with_derivative:
        A, B, dA = model.unchecked.matrices_with_derivative(q)
        dA_tilde = dA[rows]
    else:
        A, B = model.unchecked.matrices(q)
        dA_tilde = None
    A_tilde, B_tilde = A[rows], B[rows]
    gram = A_tilde.T @ A_tilde
    det = float(np.linalg.det(gram))
    eigenvalues = np.linalg.eigvalsh(gram)  # squared singular values of A~, ascending
    smallest = float(eigenvalues[0]) if len(rows) >= A.shape[1] else 0.0
    return ModeKinematics(
        q,
        mode,
        A_tilde,
        B_tilde,
        dA_tilde,
        det,
        float(np.sqrt(max(smallest, 0.0))),
        float(np.sqrt(max(float(eigenvalues[-1]), 0.0))),
    )
