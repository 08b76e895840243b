"""The scratch arrays of the candidate loop, allocated once per candidate (or per call of
the closed loop), so that nothing allocates inside the loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridkit.compiled.marker import kernel


@kernel
def evaluation_workspace(rows: int, n_w: int, n_phi: int, n_q: int) -> tuple[Any, ...]:
    """Eqs. (2) and (5) at one configuration: ``A, B, dA, At, Bt, active_rows, G, L, work,
    Gm, unit, packed, right, scratch, column``, zeroed: the model's kernels write only
    the entries of ``A``, ``B``, ``dA`` that can be non-zero
    ([`KERNEL_FUNCTIONS`][hybridkit.symbolic.compiled_model.KERNEL_FUNCTIONS]), and
    nothing else writes them."""
    return (
        np.zeros((rows, n_w)),
        np.zeros((rows, n_phi)),
        np.zeros((rows, n_w, n_q)),
        np.zeros((rows, n_w)),
        np.zeros((rows, n_phi)),
        np.zeros(rows, dtype=np.int64),
        np.zeros((n_w, n_w)),
        np.zeros((n_w, n_w)),
        np.zeros((n_w, n_w)),
        np.zeros((rows, rows)),
        np.zeros(rows, dtype=np.bool_),
        np.zeros(rows),
        np.zeros(rows),
        np.zeros(n_q + n_w * (n_w + 2)),  # a cost term's scratch (hybridkit.compiled.forms)
        np.zeros(n_w),
    )


@kernel
def guard_workspace(
    points: int, bodies: int, dimension: int, n_q: int, n_w: int
) -> tuple[Any, ...]:
    """The flow guards' inputs and scratch
    ([`hybridkit.compiled.forms`][hybridkit.compiled.forms]): ``support, centre, ends,
    work, indices, flags``, zeroed (the model's kernels write only the entries of
    ``support``, ``centre`` and ``ends`` that can be non-zero)."""
    return (
        np.zeros((max(points, 1), dimension)),
        np.zeros(dimension),
        np.zeros((max(2 * bodies, 1), dimension)),
        np.zeros(max(n_q + n_w, 2 * dimension + 16)),
        np.zeros(4 * points + 4, dtype=np.int64),
        np.zeros(max(points, 1), dtype=np.bool_),
    )
