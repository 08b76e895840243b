r"""Cost parameters measured live, as section 5 measured its obstacle.

The paper's experiment moved the obstacle by hand and measured it with the same
motion-capture system as the head.
[`LiveParameters`][hybridkit.running.live_parameters.LiveParameters] is a
[`ParameterSource`][hybridkit.parameters.ParameterSource] fed by such measurements
as they arrive
([`LiveParameters.push`][hybridkit.running.live_parameters.LiveParameters.push], from a
receiving thread):

- [`LiveParameters.at`][hybridkit.running.live_parameters.LiveParameters.at] is the
  latest measurement, the position eq. (9) uses;
- [`LiveParameters.rate`][hybridkit.running.live_parameters.LiveParameters.rate] is the
  velocity fitted by least squares to the measurements of the last ``window`` seconds,
  which the ``"constant_velocity"`` prediction of eq. (13) extrapolates with (zero from
  a single measurement);
- both refuse, with a [`MeasurementError`][hybridkit.errors.MeasurementError] naming the
  source, a source that has had no measurement, whose latest is older than ``max_age``
  or is not finite. On a robot that error ends the run with the torque off
  ([`hybridkit.run_realtime`][hybridkit.running.realtime.run_realtime]), at the first
  control cycle that reads it.

Unlike a scripted source, its value is the latest estimate *when it is read*: ``t`` (the
run's time) only labels the reading, the age is measured on ``clock``. A system holding
one is not picklable (a lock and a thread feed it): an
[`AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler] over it uses a
worker thread.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from hybridkit.errors import DimensionError, MeasurementError
from hybridkit.validation import FloatArray, positive_float


class LiveParameters:
    """A parameter vector from a live measurement stream (see the module doc).

    Args:
        name: What is measured, for messages (``"obstacle"``).
        size: The number of parameters.
        max_age: The oldest a measurement may be when read [s].
        window: The span of measurements the velocity is fitted to [s].
        clock: The clock measurements are stamped on (the loop's, ``time.monotonic``).
    """

    def __init__(
        self,
        name: str,
        size: int,
        max_age: float,
        window: float = 0.2,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.name = name
        self.size = int(size)
        self.max_age = positive_float("max_age", max_age)
        self.window = positive_float("window", window)
        self.clock = clock
        self._lock = threading.Lock()
        self._samples: deque[tuple[float, FloatArray]] = deque()
        self._note = ""
        self.received = 0

    def report(self, problem: str) -> None:
        """Say why no measurement came (a tracker lost the body, a frame out of order);
        a stale measurement's error adds the latest such report, and the next
        measurement clears it."""
        with self._lock:
            self._note = problem

    def push(self, values: ArrayLike, stamp: float | None = None) -> None:
        """Add a measurement taken at ``stamp`` on ``clock`` (now if None)."""
        vector = np.array(values, dtype=float).reshape(-1)
        if vector.size != self.size:
            raise DimensionError(f"measurement of {self.name}", f"({self.size},)", vector.shape)
        when = self.clock() if stamp is None else float(stamp)
        with self._lock:
            self._samples.append((when, vector))
            self._note = ""
            while self._samples and self._samples[0][0] < when - self.window:
                self._samples.popleft()
            self.received += 1

    def _checked(self) -> list[tuple[float, FloatArray]]:
        with self._lock:
            samples = list(self._samples)
            note = self._note
        since = f"; since then: {note}" if note else ""
        if not samples:
            raise MeasurementError(f"no measurement of the {self.name} has arrived{since}")
        stamp, latest = samples[-1]
        if not np.all(np.isfinite(latest)):
            raise MeasurementError(
                f"the {self.name} was measured as {latest.tolist()} (not finite)"
            )
        age = self.clock() - stamp
        if age > self.max_age:
            raise MeasurementError(
                f"the latest measurement of the {self.name} is {age:.3f} s old (at most "
                f"{self.max_age:.3f} s allowed){since}"
            )
        return samples

    def at(self, t: float) -> FloatArray:
        """The latest measurement (``t`` labels the reading only)."""
        return self._checked()[-1][1].copy()

    def rate(self, t: float) -> FloatArray:
        """The least-squares velocity over the last ``window`` seconds of measurements."""
        samples = [(s, v) for s, v in self._checked() if np.all(np.isfinite(v))]
        if len(samples) < 2:
            return np.zeros(self.size)
        times = np.array([s for s, _ in samples])
        values = np.array([v for _, v in samples])
        centred = times - times.mean()
        spread = float(centred @ centred)
        if not spread > 0.0 or not math.isfinite(spread):
            return np.zeros(self.size)
        result: FloatArray = centred @ (values - values.mean(axis=0)) / spread
        return result
