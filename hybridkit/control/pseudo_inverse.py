r"""The per-mode pseudo-inverse controller of eq. (5).

$$
u = \tilde B^\dagger \tilde A\,\{\dot w_d - K (w - w_d)\}
+ (I - \tilde B^\dagger \tilde B)\, k_n \eta, \qquad \eta = (\partial V/\partial\phi)^T
$$

With ``A~`` of full column rank the closed loop is eq. (7), $\dot e = -K e$ for $e = w -
w_d$, whatever the null-space term; with $k_n < 0$ the null-space term decreases $V$
(eq. (8)).

[`PseudoInverseController`][hybridkit.control.pseudo_inverse.PseudoInverseController] is
the plain
law: it refuses a singular configuration (``A~`` losing column rank) with
    [`SingularConfigurationError`][hybridkit.errors.SingularConfigurationError].
    [`DampedPseudoInverseController`][hybridkit.control.pseudo_inverse.DampedPseudoInverseController]
    replaces $\tilde B^\dagger$ by the damped (singularity-robust) inverse $\tilde
    B^T(\tilde B\tilde B^T + \lambda^2 I)^{-1}$ and reports, rather than refuses, a
    singular ``A~``; it must be chosen explicitly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from hybridkit.compiled.forms import CompiledController
from hybridkit.compiled.linear_algebra import pseudo_inverse_apply, smallest_largest_eigenvalues
from hybridkit.compiled.marker import kernel
from hybridkit.errors import DimensionError, ParameterError, SingularConfigurationError
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.validation import BoolArray, FloatArray, finite_float, positive_float

WELL_CONDITIONED = 1e-8
"""Batched eq. (5) solves through the Gram matrix when every Cholesky pivot of
``B~ B~^T`` exceeds this fraction of its largest diagonal entry (about cond(B~) < 1e4)."""


@dataclass(frozen=True)
class ControlStep:
    """One evaluation of eq. (5).

    Attributes:
        u: Joint velocities, the paper's ``u = phi'`` [rad/s].
        tracking: The first term of eq. (5).
        null_space: The second term of eq. (5).
        det: ``det(A~^T A~)``.
        sigma_min: Smallest singular value of ``A~``.
        residual: ``|B~ u - A~ v|`` with ``v = w'_d - K (w - w_d)``: how far eq. (5)'s
            least-squares answer misses the reference (0 up to rounding when ``A~ v`` is in
            the range of ``B~``; then the closed loop is eq. (7)).
    """

    u: FloatArray
    tracking: FloatArray
    null_space: FloatArray
    det: float
    sigma_min: float
    residual: float = 0.0


def _gain_matrix(K: float | ArrayLike) -> FloatArray | float:
    array = np.asarray(K, dtype=float)
    if array.ndim == 0:
        return positive_float("K", float(array))
    if array.ndim != 2 or array.shape[0] != array.shape[1]:
        raise DimensionError("K", "a scalar or a square matrix", array.shape)
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"K must be finite, got {K!r}")
    eigenvalues = np.linalg.eigvals(array)
    if not np.all(eigenvalues.real > 0):
        raise ParameterError(
            f"K must have eigenvalues with positive real parts (so that e' = -K e converges), "
            f"got eigenvalues {eigenvalues}"
        )
    return array


@dataclass(frozen=True)
class PseudoInverseController:
    """Eq. (5) with the Moore-Penrose pseudo-inverse of ``B~``.

    Args:
        K: Feedback gain: a scalar > 0 or a square matrix whose eigenvalues have
            positive real parts [1/s].
        k_n: Null-space gain; ``k_n < 0`` makes the null-space term decrease ``V``.
        rcond: ``A~`` is singular when ``sigma_min / sigma_max <= rcond``; singular
            values of ``B~`` below ``rcond * sigma_max(B~)`` are treated as zero.
    """

    K: float | FloatArray
    k_n: float
    rcond: float = 1e-10
    _gain: FloatArray | float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_gain", _gain_matrix(self.K))
        finite_float("k_n", self.k_n)
        positive_float("rcond", self.rcond)

    def error_transition(self, tau: float) -> FloatArray:
        """The solution operator of eq. (7): ``e(t + tau) = exp(-K tau) e(t)``."""
        if isinstance(self._gain, float):
            return np.array(np.exp(-self._gain * tau))
        transition: FloatArray = scipy.linalg.expm(-self._gain * tau)
        return transition

    def compute(
        self,
        kinematics: ModeKinematics,
        w: FloatArray,
        w_d: FloatArray,
        w_d_rate: FloatArray,
        eta: FloatArray,
    ) -> ControlStep:
        """Evaluate eq. (5) in ``kinematics.mode``.

        Args:
            kinematics: ``A~``, ``B~`` of the mode at the current configuration.
            w: Controlled coordinates.
            w_d: Desired value of ``w``.
            w_d_rate: Its time derivative.
            eta: ``(dV/dphi)^T``.

        Raises:
            SingularConfigurationError: if ``A~`` is not of full column rank.
        """
        self._check_singular(kinematics)
        A, B = kinematics.A_tilde, kinematics.B_tilde
        task = A @ self.tracking_velocity(w, w_d, w_d_rate)
        B_inverse = self._inverse(B)
        tracking = B_inverse @ task
        null_space = self.k_n * (eta - B_inverse @ (B @ eta))
        u = tracking + null_space
        residual = float(np.linalg.norm(B @ u - task))
        return ControlStep(u, tracking, null_space, kinematics.det, kinematics.sigma_min, residual)

    def tracking_velocity(self, w: FloatArray, w_d: FloatArray, w_d_rate: FloatArray) -> FloatArray:
        """``v = w'_d - K (w - w_d)``, the velocity eq. (5) asks of ``w``; eq. (7) is
        ``w' = v`` when it can be met. Rows of ``(N, n_w)`` arrays are ``N`` instants."""
        error = w - w_d
        feedback = self._gain * error if isinstance(self._gain, float) else error @ self._gain.T
        result: FloatArray = w_d_rate - feedback
        return result

    def compute_batch(
        self,
        A_tilde: FloatArray,
        B_tilde: FloatArray,
        w: FloatArray,
        w_d: FloatArray,
        w_d_rate: FloatArray,
        eta: FloatArray,
    ) -> FloatArray:
        """Eq. (5) for ``M`` candidates with masked ``A~`` ``(M, m, n_w)``, ``B~``
        ``(M, m, n_phi)``, one ``w``, ``w_d``, ``w_d_rate`` and ``eta`` ``(M, n_phi)``.

        Checks no singularity: the caller's flow guards do (eq. (12)).
        """
        task = A_tilde @ self.tracking_velocity(w, w_d, w_d_rate)  # (M, m)
        right = np.stack([task, (B_tilde @ eta[:, :, None])[:, :, 0]], axis=2)  # (M, m, 2)
        solved = self._apply_inverse_batch(B_tilde, right)  # B~^+ [task, B~ eta]
        result: FloatArray = solved[:, :, 0] + self.k_n * (eta - solved[:, :, 1])
        return result

    def _apply_inverse_batch(self, B: FloatArray, right: FloatArray) -> FloatArray:
        r"""$\tilde B^\dagger$ applied to ``right`` ``(M, m, k)``, for masked stacks.

        Where ``B~`` has full row rank, $\tilde B^\dagger = \tilde B^T(\tilde B \tilde
        B^T)^{-1}$; a masked (zero) row gets a unit pivot, so it contributes nothing.
        The Gram matrix squares the condition number, so stacks whose Cholesky pivots
        fall below ``WELL_CONDITIONED`` times the largest diagonal entry (and stacks
        that are not positive definite) use the SVD pseudo-inverse instead.
        """
        rows = B.shape[1]
        gram = B @ np.swapaxes(B, 1, 2)
        diagonal = np.einsum("mii->mi", gram)
        masked = diagonal == 0.0
        regular = gram + masked[:, :, None] * np.eye(rows)
        try:
            pivots = np.einsum("mii->mi", np.linalg.cholesky(regular)) ** 2
        except np.linalg.LinAlgError:
            well = np.zeros(B.shape[0], dtype=bool)
        else:
            scale = diagonal.max(axis=1, keepdims=True)
            well = np.all(masked | (pivots > WELL_CONDITIONED * scale), axis=1)
        result = np.empty((B.shape[0], B.shape[2], right.shape[2]))
        if well.any():
            solved = np.linalg.solve(regular[well], right[well])
            result[well] = np.swapaxes(B[well], 1, 2) @ solved
        if not well.all():
            result[~well] = np.linalg.pinv(B[~well], rcond=self.rcond) @ right[~well]
        return result

    def null_space_projector(self, B_tilde: FloatArray) -> FloatArray:
        """``I - B~^+ B~`` as used by
        [`compute`][hybridkit.control.pseudo_inverse.PseudoInverseController.compute]."""
        result: FloatArray = np.eye(B_tilde.shape[1]) - self._inverse(B_tilde) @ B_tilde
        return result

    def _inverse(self, B: FloatArray) -> FloatArray:
        result: FloatArray = np.linalg.pinv(B, rcond=self.rcond)
        return result

    def singular(self, sigma_min: FloatArray, sigma_max: FloatArray) -> np.ndarray:
        """Whether ``A~`` with these singular values is singular for this law.

        The one criterion every consumer uses (the control step, the predictions of
        eq. (13)): ``sigma_min <= rcond * sigma_max``; ``sigma_min`` is 0 when ``A~`` has
        fewer rows than columns. Works elementwise on arrays.
        """
        result: np.ndarray = np.asarray(sigma_min) <= self.rcond * np.maximum(sigma_max, 1e-300)
        return result

    def compiled_form(self) -> CompiledController | None:
        """Eq. (5) and the singularity criterion in compiled form
        ([`control_kernel`][hybridkit.control.pseudo_inverse.control_kernel],
        [`singular_kernel`][hybridkit.control.pseudo_inverse.singular_kernel])."""
        return CompiledController(
            control_kernel, singular_kernel, float(self.k_n), float(self.rcond)
        )

    def _check_singular(self, kinematics: ModeKinematics) -> None:
        if self.singular(np.array(kinematics.sigma_min), np.array(kinematics.sigma_max)):
            raise SingularConfigurationError(kinematics.mode, kinematics.det, kinematics.sigma_min)


@dataclass(frozen=True)
class DampedPseudoInverseController(PseudoInverseController):
    """Eq. (5) with the damped inverse ``B~^T (B~ B~^T + damping^2 I)^-1``.

    Near a singular ``B~`` the joint velocities stay bounded at the price of tracking
    accuracy; a singular ``A~`` is reported through ``ControlStep.det`` and
    ``sigma_min`` instead of raising.

    Args:
        damping: The damping factor ``lambda`` > 0 [rad/s per unit of ``w`` rate].
    """

    damping: float = 1e-3

    def compiled_form(self) -> CompiledController | None:
        """None: the damped law has no compiled form (its predictions run in numpy)."""
        return None

    def __post_init__(self) -> None:
        super().__post_init__()
        positive_float("damping", self.damping)

    def _inverse(self, B: FloatArray) -> FloatArray:
        rows = B.shape[0]
        result: FloatArray = B.T @ np.linalg.solve(
            B @ B.T + self.damping**2 * np.eye(rows), np.eye(rows)
        )
        return result

    def _apply_inverse_batch(self, B: FloatArray, right: FloatArray) -> FloatArray:
        rows = B.shape[1]
        gram = B @ np.swapaxes(B, 1, 2) + self.damping**2 * np.eye(rows)
        result: FloatArray = np.swapaxes(B, 1, 2) @ np.linalg.solve(gram, right)
        return result

    def singular(self, sigma_min: FloatArray, sigma_max: FloatArray) -> np.ndarray:
        """Never: the damped law stays bounded at a singular ``A~`` (it reports it)."""
        return np.zeros(np.shape(sigma_min), dtype=bool)


CONTROLLER_METHODS = (
    "compute",
    "compute_batch",
    "tracking_velocity",
    "singular",
    "_inverse",
    "_apply_inverse_batch",
)
"""The methods whose maths a controller's compiled form reproduces."""


@kernel(allocates=False)
def singular_kernel(count: int, det: float, G: FloatArray, rcond: float, work: FloatArray) -> bool:
    """The compiled criterion of
    [`PseudoInverseController.singular`][hybridkit.control.pseudo_inverse.PseudoInverseController.singular]:
    ``sigma_min(A~) <= rcond sigma_max(A~)``, from ``G = A~^T A~`` of ``count`` rows."""
    n_w = G.shape[0]
    if count < n_w:
        return True
    trace = 0.0
    for i in range(n_w):
        trace += G[i, i]
    # lambda_min >= det / lambda_max^(n - 1) >= det / trace^(n - 1): clear of the criterion
    if det > 0.0 and det / trace ** (n_w - 1) > 4.0 * rcond * rcond * trace:
        return False
    least, greatest = smallest_largest_eigenvalues(G, work)
    sigma_min = math.sqrt(max(least, 0.0))
    sigma_max = math.sqrt(max(greatest, 0.0))
    singular: bool = sigma_min <= rcond * max(sigma_max, 1e-300)
    return singular


@kernel(allocates=False)
def control_kernel(
    At: FloatArray,
    Bt: FloatArray,
    count: int,
    v: FloatArray,
    gradient: FloatArray,
    k_n: float,
    rcond: float,
    right: FloatArray,
    G: FloatArray,
    unit: BoolArray,
    packed: FloatArray,
    u: FloatArray,
) -> None:
    """Eq. (5) compiled, ``u = B~^+ A~ v + k_n (eta - B~^+ B~ eta) = k_n eta + B~^+ (A~
    v - k_n B~ eta)`` (one solve), with ``eta`` the phi-part of the gradient and ``v``
    the tracking input
    ([`PseudoInverseController.tracking_velocity`][hybridkit.control.pseudo_inverse.PseudoInverseController.tracking_velocity])."""
    n_w, n_phi = At.shape[1], Bt.shape[1]
    for r in range(count):
        total = 0.0
        for c in range(n_w):
            total += At[r, c] * v[c]
        for c in range(n_phi):
            total -= k_n * Bt[r, c] * gradient[n_w + c]
        right[r] = total
    pseudo_inverse_apply(Bt, count, right, rcond, G, u, unit, packed)
    for i in range(n_phi):
        u[i] += k_n * gradient[n_w + i]
