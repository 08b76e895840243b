"""Eq. (12): $\\det(\\tilde A^T \\tilde A) > c_s$, away from the singular
configuration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.compiled.forms import CompiledTerm
from hybridkit.compiled.marker import kernel
from hybridkit.guards.base import FlowGuard
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.validation import BoolArray, FloatArray, IntArray, positive_float


@dataclass(frozen=True)
class DeterminantGuard(FlowGuard):
    """Eq. (12): ``det(A~^T A~) > c_s``; margin ``det(A~^T A~) - c_s``.

    Args:
        c_s: The minimal admissible determinant, > 0 (the paper's ``c_s``; see
            ``docs/modelling.md`` on how it scales).
        name: For reports and result columns.
    """

    c_s: float
    name: str = "eq. (12) det(A~^T A~) > c_s"

    #: Removing rows can only lower ``det(A~^T A~)`` (the Gram matrix loses a positive
    #: semi-definite term), so a failure holds for every subset of the rows.
    shrinks_with_rows = True

    def __post_init__(self) -> None:
        positive_float("c_s", self.c_s)

    def margin(self, kinematics: ModeKinematics, t: float) -> float:
        """``det(A~^T A~) - c_s``."""
        return kinematics.det - self.c_s

    def margin_batch(self, batch: BatchKinematics, t: float) -> FloatArray:
        """Margins of ``M`` candidates."""
        result: FloatArray = batch.det - self.c_s
        return result

    def compiled_form(self) -> CompiledTerm:
        """[`determinant_kernel`][hybridkit.guards.determinant.determinant_kernel] with
        ``constants
        = [c_s]``."""
        return CompiledTerm(determinant_kernel, np.array([self.c_s]))


@kernel(allocates=False)
def determinant_kernel(
    q: FloatArray,
    det: float,
    mask: FloatArray,
    constants: FloatArray,
    support: FloatArray,
    centre: FloatArray,
    ends: FloatArray,
    work: FloatArray,
    indices: IntArray,
    flags: BoolArray,
) -> float:
    """The compiled form ([`hybridkit.compiled.forms`][hybridkit.compiled.forms], flow
    guard): ``det
    - c_s``."""
    margin: float = det - constants[0]
    return margin
