r"""The per-mode pseudo-inverse controller of eq. (5).

.. math::

    u = \tilde B^\dagger \tilde A\,\{\dot w_d - K (w - w_d)\}
        + (I - \tilde B^\dagger \tilde B)\, k_n \eta, \qquad \eta = (\partial V/\partial\phi)^T

With ``A~`` of full column rank the closed loop is eq. (7),
:math:`\dot e = -K e` for :math:`e = w - w_d`, whatever the null-space term; with
:math:`k_n < 0` the null-space term decreases :math:`V` (eq. (8)).

:class:`PseudoInverseController` is the plain law: it refuses a singular configuration
(``A~`` losing column rank) with :class:`~hybridkit.errors.SingularConfigurationError`.
:class:`DampedPseudoInverseController` replaces :math:`\tilde B^\dagger` by the damped
(singularity-robust) inverse :math:`\tilde B^T(\tilde B\tilde B^T + \lambda^2 I)^{-1}` and
reports, rather than refuses, a singular ``A~``; it must be chosen explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from hybridkit.errors import DimensionError, ParameterError, SingularConfigurationError
from hybridkit.kinematics import ModeKinematics
from hybridkit.validation import FloatArray, finite_float, positive_float


@dataclass(frozen=True)
class ControlStep:
    """One evaluation of eq. (5).

    Attributes:
        u: Joint velocities, the paper's ``u = phi'`` [rad/s].
        tracking: The first term of eq. (5).
        null_space: The second term of eq. (5).
        det: ``det(A~^T A~)``.
        sigma_min: Smallest singular value of ``A~``.
    """

    u: FloatArray
    tracking: FloatArray
    null_space: FloatArray
    det: float
    sigma_min: float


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
        error = w - w_d
        feedback = self._gain * error if isinstance(self._gain, float) else self._gain @ error
        B_inverse = self._inverse(B)
        tracking = B_inverse @ (A @ (w_d_rate - feedback))
        null_space = self.k_n * (eta - B_inverse @ (B @ eta))
        return ControlStep(
            tracking + null_space, tracking, null_space, kinematics.det, kinematics.sigma_min
        )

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
        error = w - w_d
        feedback = self._gain * error if isinstance(self._gain, float) else self._gain @ error
        B_inverse = self._inverse_batch(B_tilde)
        task = A_tilde @ (w_d_rate - feedback)  # (M, m)
        tracking = (B_inverse @ task[:, :, None])[:, :, 0]
        projected = (B_inverse @ (B_tilde @ eta[:, :, None]))[:, :, 0]
        result: FloatArray = tracking + self.k_n * (eta - projected)
        return result

    def _inverse_batch(self, B: FloatArray) -> FloatArray:
        result: FloatArray = np.linalg.pinv(B, rcond=self.rcond)
        return result

    def null_space_projector(self, B_tilde: FloatArray) -> FloatArray:
        """``I - B~^+ B~`` as used by :meth:`compute`."""
        result: FloatArray = np.eye(B_tilde.shape[1]) - self._inverse(B_tilde) @ B_tilde
        return result

    def _inverse(self, B: FloatArray) -> FloatArray:
        result: FloatArray = np.linalg.pinv(B, rcond=self.rcond)
        return result

    def _check_singular(self, kinematics: ModeKinematics) -> None:
        A = kinematics.A_tilde
        largest = kinematics.sigma_max
        if A.shape[0] < A.shape[1] or kinematics.sigma_min <= self.rcond * max(largest, 1e-300):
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

    def __post_init__(self) -> None:
        super().__post_init__()
        positive_float("damping", self.damping)

    def _inverse(self, B: FloatArray) -> FloatArray:
        rows = B.shape[0]
        result: FloatArray = B.T @ np.linalg.solve(
            B @ B.T + self.damping**2 * np.eye(rows), np.eye(rows)
        )
        return result

    def _inverse_batch(self, B: FloatArray) -> FloatArray:
        rows = B.shape[1]
        gram = B @ np.swapaxes(B, 1, 2) + self.damping**2 * np.eye(rows)
        result: FloatArray = np.swapaxes(B, 1, 2) @ np.linalg.inv(gram)
        return result

    def _check_singular(self, kinematics: ModeKinematics) -> None:
        return None
