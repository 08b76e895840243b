"""Desired trajectories $w_d(t)$ of the controlled coordinates (eqs. (5), (7)), and a
path followed at another speed (what a planner chooses with the mode)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from hybridkit.errors import ParameterError
from hybridkit.validation import FloatArray, as_vector


@runtime_checkable
class Reference(Protocol):
    """A desired trajectory and its time derivative."""

    def value(self, t: float) -> FloatArray:
        """``w_d(t)``."""
        ...

    def rate(self, t: float) -> FloatArray:
        """``dw_d/dt (t)``."""
        ...


@dataclass(frozen=True, init=False)
class LinearReference:
    """``w_d(t) = start + rate * t`` (the paper's section 4 uses ``[0.005 t, 0, pi]``)."""

    start: FloatArray
    velocity: FloatArray

    def __init__(self, start: ArrayLike, velocity: ArrayLike) -> None:
        start_vector = as_vector("start", start)
        object.__setattr__(self, "start", start_vector)
        object.__setattr__(self, "velocity", as_vector("velocity", velocity, start_vector.size))

    def value(self, t: float) -> FloatArray:
        """``start + velocity * t``."""
        result: FloatArray = self.start + self.velocity * t
        return result

    def rate(self, t: float) -> FloatArray:
        """``velocity``."""
        return self.velocity

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, LinearReference)
            and np.array_equal(self.start, other.start)
            and np.array_equal(self.velocity, other.velocity)
        )

    def __hash__(self) -> int:
        return hash((self.start.tobytes(), self.velocity.tobytes()))


@dataclass(frozen=True)
class RetimedReference:
    r"""A path followed at another speed: $w_d(t) = p(s(t))$, $\dot w_d(t) = r\,\dot p(s(t))$
    with the path's own clock $s(t) = s_0 + r\,(t - t_0)$.

    A planner ([`PlannedScheduler`][hybridkit.scheduling.planned.PlannedScheduler])
    chooses, at each switching instant, how fast the head moves along its path over the
    next interval: ``speed`` 1 is the path as given, 0 waits, -1 backs along it. Eq. (7)
    holds for it as for any reference: it is the desired trajectory of that interval.

    Args:
        path: The nominal reference $p$; its time is the path's clock.
        start_time: $t_0$ [s], where this interval starts.
        start_progress: $s_0$ [s of the path's clock], how far along the path $t_0$ is.
        speed: $r$, the path's clock rate over the interval (1 = nominal).
        path_start: Where the path's clock is held when backing [s]: there ``w_d``
            stops and ``w'_d`` is zero.
        path_end: Where it is held when going on [s] (likewise).

    Raises:
        ParameterError: for a non-finite time, progress or speed, a ``path_end`` before
            ``path_start``, or a ``path`` that is no
            [`Reference`][hybridkit.control.reference.Reference].
    """

    path: Reference
    start_time: float
    start_progress: float
    speed: float
    path_start: float = -math.inf
    path_end: float = math.inf

    def __post_init__(self) -> None:
        if not isinstance(self.path, Reference):
            raise ParameterError(
                f"path is a {type(self.path).__name__}, which lacks value(t) and rate(t)"
            )
        for name in ("start_time", "start_progress", "speed", "path_start", "path_end"):
            value = getattr(self, name)
            finite = name not in ("path_start", "path_end")
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or math.isnan(value)
                or (finite and not math.isfinite(value))
            ):
                raise ParameterError(f"{name} = {value!r}, expected a finite number")
            object.__setattr__(self, name, float(value))
        if not self.path_end >= self.path_start:
            raise ParameterError(
                f"path_end = {self.path_end!r} s is before path_start = {self.path_start!r} s"
            )

    def _unheld(self, t: float) -> float:
        return self.start_progress + self.speed * (t - self.start_time)

    def progress(self, t: float) -> float:
        """$s(t)$: where on the path's clock the reference is at ``t``, held inside
        ``[path_start, path_end]``."""
        return min(max(self._unheld(t), self.path_start), self.path_end)

    def value(self, t: float) -> FloatArray:
        """$p(s(t))$."""
        return self.path.value(self.progress(t))

    def rate(self, t: float) -> FloatArray:
        """$r\\,\\dot p(s(t))$, zero where the path's clock is held at an end."""
        s = self._unheld(t)
        held = (s >= self.path_end and self.speed > 0.0) or (
            s <= self.path_start and self.speed < 0.0
        )
        scale = 0.0 if held else self.speed
        result: FloatArray = scale * np.asarray(self.path.rate(self.progress(t)), dtype=float)
        return result


def path_and_progress(reference: Reference, t: float) -> tuple[Reference, float]:
    """The nominal path of ``reference`` and how far along it ``t`` is: a
    [`RetimedReference`][hybridkit.control.reference.RetimedReference]'s path and
    $s(t)$, else ``reference`` itself at ``t`` (a path followed as given)."""
    if isinstance(reference, RetimedReference):
        return reference.path, reference.progress(t)
    return reference, float(t)
