"""Desired trajectories $w_d(t)$ of the controlled coordinates (eqs. (5), (7)), and a
path followed at another speed and stepped aside from it (what a planner chooses with
the mode)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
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
    r"""A path followed at another speed, and optionally stepped aside from it:
    $w_d(t) = p(s(t)) + E\,o(t)$, $\dot w_d(t) = r\,\dot p(s(t)) + E\,n\,\dot d(t)$ with
    the path's own clock $s(t) = s_0 + r\,(t - t_0)$.

    A planner ([`PlannedScheduler`][hybridkit.scheduling.planned.PlannedScheduler])
    chooses, at each switching instant, how fast the head moves along its path over the
    next interval: ``speed`` 1 is the path as given, 0 waits, -1 backs along it. Eq. (7)
    holds for it as for any reference: it is the desired trajectory of that interval.

    **Lateral offset.** $o(t)$ is an offset in the plane of ``lateral_axes`` (two
    entries of $w$, $E$ placing them), carried from one interval to the next as a
    vector (``offset``, at $t_0$), so the reference is continuous across decisions. Over
    the interval it moves along the path's left normal $n$ at $s_0$ (the planar part of
    $\dot p(s_0)$ turned by +90 deg) at ``lateral_rate`` $v$ [units of $w$ per s]:
    $o(t) = o_0 + n\,(d(t) - d_0)$, $d_0 = n \cdot o_0$, and the lateral distance
    $d(t) = d_0 + v\,(t - t_0)$ stops where it reaches $\pm$``lateral_limit`` (or
    $d_0$, where that is already beyond it); $\dot d = v$ until then, 0 after. On a
    straight path $n \cdot o$ is the head's distance from the path.

    Args:
        path: The nominal reference $p$; its time is the path's clock.
        start_time: $t_0$ [s], where this interval starts.
        start_progress: $s_0$ [s of the path's clock], how far along the path $t_0$ is.
        speed: $r$, the path's clock rate over the interval (1 = nominal).
        path_start: Where the path's clock is held when backing [s]: there ``w_d``
            stops and ``w'_d`` is zero.
        path_end: Where it is held when going on [s] (likewise).
        offset: $o_0$, the offset at $t_0$ in the plane of ``lateral_axes``.
        lateral_rate: $v$, how fast the offset moves along $n$ over the interval.
        lateral_limit: Where the lateral distance $d$ stops [units of $w$]; > 0.
        lateral_axes: The two entries of $w$ the offset is in (the head's ``x``, ``y``).

    Raises:
        ParameterError: for a non-finite time, progress, speed, offset or lateral rate,
            a ``path_end`` before ``path_start``, a ``lateral_limit`` that is not > 0,
            ``lateral_axes`` that are not two distinct entries, a lateral rate on a path
            whose planar part is at rest at $s_0$ (no normal), or a ``path`` that is no
            [`Reference`][hybridkit.control.reference.Reference].
    """

    path: Reference
    start_time: float
    start_progress: float
    speed: float
    path_start: float = -math.inf
    path_end: float = math.inf
    offset: tuple[float, float] = (0.0, 0.0)
    lateral_rate: float = 0.0
    lateral_limit: float = math.inf
    lateral_axes: tuple[int, int] = (0, 1)
    normal: tuple[float, float] = field(init=False, default=(0.0, 0.0))

    def __post_init__(self) -> None:
        if not isinstance(self.path, Reference):
            raise ParameterError(
                f"path is a {type(self.path).__name__}, which lacks value(t) and rate(t)"
            )
        for name in ("start_time", "start_progress", "speed", "path_start", "path_end"):
            object.__setattr__(
                self,
                name,
                _number(name, getattr(self, name), name not in ("path_start", "path_end")),
            )
        if not self.path_end >= self.path_start:
            raise ParameterError(
                f"path_end = {self.path_end!r} s is before path_start = {self.path_start!r} s"
            )
        self._lateral_checked()

    def _lateral_checked(self) -> None:
        offset = tuple(self.offset)
        if len(offset) != 2:
            raise ParameterError(f"offset = {self.offset!r}, expected 2 numbers (x, y)")
        object.__setattr__(self, "offset", tuple(_number("offset", v, True) for v in offset))
        object.__setattr__(self, "lateral_rate", _number("lateral_rate", self.lateral_rate, True))
        limit = _number("lateral_limit", self.lateral_limit, False)
        if not limit > 0.0:
            raise ParameterError(f"lateral_limit = {limit!r}, expected a number > 0")
        object.__setattr__(self, "lateral_limit", limit)
        axes = lateral_axes_checked(self.lateral_axes)
        object.__setattr__(self, "lateral_axes", axes)
        if self.lateral_rate == 0.0 and self.offset == (0.0, 0.0):
            return  # the path as retimed: no normal needed
        rate = np.asarray(self.path.rate(self.start_progress), dtype=float)
        if max(axes) >= rate.size:
            raise ParameterError(
                f"lateral_axes = {axes!r} names entry {max(axes)} of w, which has "
                f"{rate.size} entries"
            )
        tangent = rate[list(axes)]
        length = float(np.hypot(*tangent))
        if length > 0.0 and math.isfinite(length):
            normal = (-float(tangent[1]) / length, float(tangent[0]) / length)
            object.__setattr__(self, "normal", normal)
        elif self.lateral_rate != 0.0:
            raise ParameterError(
                f"lateral_rate = {self.lateral_rate!r} on a path whose entries {axes} are "
                f"at rest at s = {self.start_progress:g} s: it has no normal to move along"
            )

    def _unheld(self, t: float) -> float:
        return self.start_progress + self.speed * (t - self.start_time)

    def progress(self, t: float) -> float:
        """$s(t)$: where on the path's clock the reference is at ``t``, held inside
        ``[path_start, path_end]``."""
        return min(max(self._unheld(t), self.path_start), self.path_end)

    def _bounds(self) -> tuple[float, float, float]:
        """$d_0$ and where $d$ stops below and above: the limit, or $d_0$ beyond it."""
        nx, ny = self.normal
        d0 = nx * self.offset[0] + ny * self.offset[1]
        return d0, min(-self.lateral_limit, d0), max(self.lateral_limit, d0)

    def _lateral(self, t: float) -> tuple[float, float, bool]:
        """$d_0$, $d(t)$ and whether $d$ is still moving at ``t``."""
        d0, low, high = self._bounds()
        unheld = d0 + self.lateral_rate * (t - self.start_time)
        return d0, min(max(unheld, low), high), low < unheld < high

    def offset_at(self, t: float) -> tuple[float, float]:
        """$o(t)$, the offset at ``t`` (what the next interval starts from)."""
        if self.lateral_rate == 0.0:
            return self.offset
        d0, d, _ = self._lateral(t)
        return (
            self.offset[0] + self.normal[0] * (d - d0),
            self.offset[1] + self.normal[1] * (d - d0),
        )

    def lateral_distance_integral(self, t_start: float, t_end: float) -> float:
        r"""$\int |n \cdot o(t)|\,dt$ from ``t_start`` to ``t_end`` (>= ``start_time``),
        in closed form: $d$ is linear until it stops, then constant."""
        if t_end <= t_start:
            return 0.0
        if self.normal == (0.0, 0.0):  # no offset, or a path at rest: its own length
            return math.hypot(*self.offset) * (t_end - t_start)
        d0, low, high = self._bounds()
        d_start = self._lateral(t_start)[1]
        rate = self.lateral_rate
        stop = math.inf
        if rate > 0.0:
            stop = self.start_time + (high - d0) / rate
        elif rate < 0.0:
            stop = self.start_time + (low - d0) / rate
        moving_end = min(max(stop, t_start), t_end)
        d_moving_end = self._lateral(moving_end)[1]
        total = _linear_abs_integral(d_start, d_moving_end, moving_end - t_start)
        return total + abs(self._lateral(t_end)[1]) * (t_end - moving_end)

    def value(self, t: float) -> FloatArray:
        """$p(s(t)) + E\\,o(t)$."""
        result: FloatArray = np.array(self.path.value(self.progress(t)), dtype=float)
        ox, oy = self.offset_at(t)
        if ox != 0.0 or oy != 0.0:
            result[list(self.lateral_axes)] += (ox, oy)
        return result

    def rate(self, t: float) -> FloatArray:
        """$r\\,\\dot p(s(t)) + E\\,n\\,\\dot d(t)$, the first term zero where the path's
        clock is held at an end, the second once ``d`` stops."""
        s = self._unheld(t)
        held = (s >= self.path_end and self.speed > 0.0) or (
            s <= self.path_start and self.speed < 0.0
        )
        scale = 0.0 if held else self.speed
        result: FloatArray = scale * np.asarray(self.path.rate(self.progress(t)), dtype=float)
        if self.lateral_rate != 0.0 and self._lateral(t)[2]:
            axes = list(self.lateral_axes)
            result[axes] += (self.lateral_rate * self.normal[0], self.lateral_rate * self.normal[1])
        return result


def lateral_axes_checked(axes: object) -> tuple[int, int]:
    """``axes`` as two distinct entries of ``w`` (indices >= 0).

    Raises:
        ParameterError: naming ``axes`` otherwise.
    """
    entries = tuple(axes) if isinstance(axes, (tuple, list)) else ()
    if (
        len(entries) != 2
        or entries[0] == entries[1]
        or not all(isinstance(a, int) and not isinstance(a, bool) and a >= 0 for a in entries)
    ):
        raise ParameterError(f"lateral_axes = {axes!r}, expected two distinct entries of w")
    return entries[0], entries[1]


def _number(name: str, value: object, finite: bool) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or math.isnan(value)
        or (finite and not math.isfinite(value))
    ):
        raise ParameterError(f"{name} = {value!r}, expected a finite number")
    return float(value)


def _linear_abs_integral(start: float, end: float, duration: float) -> float:
    """$\\int |x|$ over ``duration`` of ``x`` moving linearly from ``start`` to ``end``."""
    if duration <= 0.0:
        return 0.0
    if start * end >= 0.0:
        return duration * (abs(start) + abs(end)) / 2.0
    return duration * (start * start + end * end) / (2.0 * abs(end - start))


def path_and_progress(reference: Reference, t: float) -> tuple[Reference, float]:
    """The nominal path of ``reference`` and how far along it ``t`` is: a
    [`RetimedReference`][hybridkit.control.reference.RetimedReference]'s path and
    $s(t)$, else ``reference`` itself at ``t`` (a path followed as given)."""
    if isinstance(reference, RetimedReference):
        return reference.path, reference.progress(t)
    return reference, float(t)


def path_offset(reference: Reference, t: float) -> tuple[float, float]:
    """The lateral offset of ``reference`` from its path at ``t``: a
    [`RetimedReference`][hybridkit.control.reference.RetimedReference]'s
    ``offset_at(t)``, else none."""
    if isinstance(reference, RetimedReference):
        return reference.offset_at(t)
    return (0.0, 0.0)
