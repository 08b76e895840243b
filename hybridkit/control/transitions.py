r"""Mode transitions that take time: when a commanded row is physically on or off.

The paper assumes "the time required to lift and ground wheels is infinitesimal"
(section 2); its experiment (section 5) measured about 1 s for a pitch joint to reach
its target, and its conclusion names the transition time as future work. Here a
[`TransitionModel`][hybridkit.control.transitions.TransitionModel] says how long a
constraint row takes to follow a command: to come **on** (a wheel put down: its no-slip
row holds once the wheel is down) and to go **off** (a wheel lifted: its row holds until
the wheel is up).

[`RowTransitions`][hybridkit.control.transitions.RowTransitions] is the state that
follows the
commands: the rows on now and the changes under way, each with the instant it completes.
    A plant holds one for its physical rows; a transition-aware controller holds one for
    the rows it believes active
    ([`hybridkit.control.switching`][hybridkit.control.switching]).

- [`InstantTransition`][hybridkit.control.transitions.InstantTransition]: the paper's
  assumption, every change at the command;
- [`FixedTransition`][hybridkit.control.transitions.FixedTransition]: fixed delays on
  and off. The off delay may not be shorter than the on delay ("make before break"), so
  the rows on at any instant always include every row of the commanded mode or every row
  of the previous one: a wheel is never lifted before the wheels being put down are
  down.

A robot's actuator model can compute the delays (the snake's pitch joints under Table 1
and eq. (14): ``hybridkit_snake.transitions``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass

from hybridkit.errors import ParameterError
from hybridkit.validation import non_negative_float


class TransitionModel(ABC):
    """How long a constraint row takes to follow a command (see the module doc)."""

    @abstractmethod
    def on_delay(self, row: int) -> float:
        """Seconds from the command until row ``row`` holds (a wheel is down)."""

    @abstractmethod
    def off_delay(self, row: int) -> float:
        """Seconds from the command until row ``row`` stops holding (a wheel is up)."""

    def is_instant(self, rows: int) -> bool:
        """Whether every one of ``rows`` rows changes at the command itself."""
        return all(self.on_delay(r) == 0.0 and self.off_delay(r) == 0.0 for r in range(rows))

    def longest(self, rows: int) -> float:
        """The longest delay over ``rows`` rows [s]."""
        return max((max(self.on_delay(r), self.off_delay(r)) for r in range(rows)), default=0.0)


@dataclass(frozen=True)
class InstantTransition(TransitionModel):
    """Every row follows its command at once: the paper's assumption (section 2)."""

    def on_delay(self, row: int) -> float:
        """0."""
        return 0.0

    def off_delay(self, row: int) -> float:
        """0."""
        return 0.0


@dataclass(frozen=True)
class FixedTransition(TransitionModel):
    """Every row comes on ``on`` seconds and goes off ``off`` seconds after its command.

    Args:
        on: The delay until a row holds (a wheel is down) [s], >= 0.
        off: The delay until a row stops holding (a wheel is up) [s]; ``on`` if None.

    Raises:
        ParameterError: for a negative or non-finite delay, or ``off < on`` (a wheel
            would be up before the wheels being put down are down).
    """

    on: float
    off: float | None = None

    def __post_init__(self) -> None:
        non_negative_float("on", self.on)
        if self.off is None:
            object.__setattr__(self, "off", self.on)
        non_negative_float("off", self.off_delay(0))
        if self.off_delay(0) < self.on:
            raise ParameterError(
                f"off = {self.off!r} s is shorter than on = {self.on!r} s: a row would go off "
                "before the rows commanded on with it hold (make before break needs off >= on)"
            )

    def on_delay(self, row: int) -> float:
        """``on``."""
        return self.on

    def off_delay(self, row: int) -> float:
        """``off``."""
        return float(self.off if self.off is not None else self.on)


@dataclass(frozen=True)
class PendingChange:
    """A row on its way on or off, and when it gets there [s]."""

    time: float
    row: int
    on: bool


@dataclass(frozen=True)
class RowTransitions:
    """The rows on now and the changes under way (see the module doc).

    Attributes:
        active: The rows on, before the pending changes.
        pending: The changes under way, by completion time.
    """

    active: frozenset[int]
    pending: tuple[PendingChange, ...] = ()

    @classmethod
    def settled(cls, rows: Iterable[int]) -> RowTransitions:
        """Exactly ``rows`` on, nothing under way."""
        return cls(frozenset(rows))

    def at(self, t: float) -> frozenset[int]:
        """The rows on at ``t``: ``active`` with every change complete by ``t``."""
        rows = set(self.active)
        for change in self.pending:
            if change.time <= t:
                (rows.add if change.on else rows.discard)(change.row)
        return frozenset(rows)

    def settle(self, t: float) -> RowTransitions:
        """The same state with the changes complete by ``t`` applied."""
        done = [c for c in self.pending if c.time <= t]
        if not done:
            return self
        return RowTransitions(self.at(t), tuple(c for c in self.pending if c.time > t))

    def command(self, target: Iterable[int], t: float, model: TransitionModel) -> RowTransitions:
        """The state after commanding exactly ``target`` on at ``t``.

        A row already where the command wants it drops any change under way (a wheel
        being lifted that is commanded down again stays down); a change already under
        way in the commanded direction keeps its completion time.
        """
        now = self.settle(t)
        wanted = frozenset(target)
        under_way = {c.row: c for c in now.pending}
        pending: list[PendingChange] = []
        for row in sorted(now.active ^ wanted):
            on = row in wanted
            existing = under_way.get(row)
            if existing is not None and existing.on == on:
                pending.append(existing)
            else:
                delay = model.on_delay(row) if on else model.off_delay(row)
                pending.append(PendingChange(t + delay, row, on))
        settled = RowTransitions(now.active, tuple(sorted(pending, key=lambda c: (c.time, c.row))))
        return settled.settle(t)

    def change_times(self, t_start: float, t_end: float) -> tuple[float, ...]:
        """The instants in ``(t_start, t_end)`` at which the rows on change."""
        return tuple(sorted({c.time for c in self.pending if t_start < c.time < t_end}))
