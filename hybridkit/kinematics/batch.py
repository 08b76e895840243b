"""Eq. (2) for many candidate modes at once, by masking rows instead of removing them.

Zeroing the rows of the lifted constraints keeps every candidate's ``A~``, ``B~`` the same
shape, so a whole set of candidates is evaluated in one numpy call: the zero rows change
neither ``A~^T A~`` (so ``det`` is that of eq. (12)) nor the pseudo-inverse products of
eq. (5) (``pinv`` of a matrix with zero rows is the pseudo-inverse of the rest, with zero
columns in their place).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.modes.space import Mode
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


def row_masks(modes: tuple[Mode, ...] | list[Mode], n_rows: int) -> FloatArray:
    """A ``(M, n_rows)`` array: 1 where a mode's row is active, 0 where lifted."""
    masks = np.zeros((len(modes), n_rows))
    counts = [len(mode.active) for mode in modes]
    rows = np.fromiter(itertools.chain.from_iterable(m.active for m in modes), np.int64)
    masks[np.repeat(np.arange(len(modes)), counts), rows] = 1.0
    return masks


@dataclass(frozen=True)
class BatchKinematics:
    """Masked ``A~``, ``B~`` (and ``dA~/dq``) of ``M`` candidates.

    Attributes:
        modes: The candidates, in order.
        q: Configurations, ``(M, n_q)``.
        masks: Active rows, ``(M, m)``.
        A_tilde: ``(M, m, n_w)``, lifted rows zero.
        B_tilde: ``(M, m, n_phi)``, lifted rows zero.
        dA_tilde_dq: ``(M, m, n_w, n_q)`` or None.
        det: ``det(A~^T A~)``, ``(M,)``.
    """

    modes: tuple[Mode, ...]
    q: FloatArray
    masks: FloatArray
    A_tilde: FloatArray
    B_tilde: FloatArray
    dA_tilde_dq: FloatArray | None
    det: FloatArray

    @cached_property
    def singular_values(self) -> tuple[FloatArray, FloatArray]:
        """Smallest and largest singular values of each ``A~``, ``(M,)`` each.

        From the eigenvalues of ``A~^T A~``; the smallest is 0 for a candidate with
        fewer active rows than columns.
        """
        gram = np.einsum("kmi,kmj->kij", self.A_tilde, self.A_tilde)
        eigenvalues = np.linalg.eigvalsh(gram)
        rows = self.masks.sum(axis=1)
        smallest = np.where(rows >= self.A_tilde.shape[2], eigenvalues[:, 0], 0.0)
        return np.sqrt(np.maximum(smallest, 0.0)), np.sqrt(np.maximum(eigenvalues[:, -1], 0.0))

    def __len__(self) -> int:
        return len(self.modes)

    def candidate(self, index: int) -> ModeKinematics:
        """Candidate ``index`` as the
        [`ModeKinematics`][hybridkit.kinematics.mode.ModeKinematics] of its active
        rows."""
        rows = list(self.modes[index].rows)
        sigma_min, sigma_max = self.singular_values
        return ModeKinematics(
            self.q[index],
            self.modes[index],
            self.A_tilde[index, rows],
            self.B_tilde[index, rows],
            None if self.dA_tilde_dq is None else self.dA_tilde_dq[index, rows],
            float(self.det[index]),
            float(sigma_min[index]),
            float(sigma_max[index]),
        )


def evaluate_batch(
    model: CompiledModel,
    q: FloatArray,
    modes: tuple[Mode, ...],
    masks: FloatArray,
    with_derivative: bool,
) -> BatchKinematics:
    """Evaluate the masked eq. (2) for ``M`` configurations ``q`` (``(M, n_q)``).

    ``masks`` is ``row_masks(modes, model.n_constraints)``, passed in so that a
    prediction computes it once for all its stages.
    """
    dA_tilde: FloatArray | None
    if with_derivative:
        A, B, dA = model.unchecked.matrices_with_derivative_batch(q.T)
        dA_tilde = dA * masks[:, :, None, None]
    else:
        A, B = model.unchecked.matrices_batch(q.T)
        dA_tilde = None
    A_tilde = A * masks[:, :, None]
    B_tilde = B * masks[:, :, None]
    gram = np.einsum("kmi,kmj->kij", A_tilde, A_tilde)
    return BatchKinematics(modes, q, masks, A_tilde, B_tilde, dA_tilde, np.linalg.det(gram))


def select(batch: BatchKinematics, keep: np.ndarray) -> BatchKinematics:
    """The candidates of ``batch`` where ``keep`` is true."""
    return BatchKinematics(
        tuple(mode for mode, kept in zip(batch.modes, keep, strict=True) if kept),
        batch.q[keep],
        batch.masks[keep],
        batch.A_tilde[keep],
        batch.B_tilde[keep],
        None if batch.dA_tilde_dq is None else batch.dA_tilde_dq[keep],
        batch.det[keep],
    )
