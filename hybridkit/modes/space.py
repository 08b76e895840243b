"""Modes (sets of active constraint rows) and the mode space they are drawn from.

A [`Mode`][hybridkit.modes.space.Mode] is the paper's discrete mode number $\\sigma$ of
eq. (3): the rows of ``A``, ``B`` that are active (a grounded wheel) give ``A~``, ``B~``
of eq. (2).

A [`ModeSpace`][hybridkit.modes.space.ModeSpace] is described by rules (minimum and
maximum number of active rows, rows that are always or never active) and numbers its
modes 1..N: more active rows first, then lexicographic order of the sorted active rows.
Counting, numbering ([`ModeSpace.number_of`][hybridkit.modes.space.ModeSpace.number_of])
and lookup ([`ModeSpace.mode`][hybridkit.modes.space.ModeSpace.mode]) use the
combinatorial number system, so a 30-row space (about 5e8 modes) works without listing
it.
"""

from __future__ import annotations

import operator
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from itertools import combinations
from math import comb

from hybridkit.errors import ParameterError, UnknownModeError


@dataclass(frozen=True)
class Mode:
    """One mode: its number, its active constraint rows and a readable label.

    Attributes:
        number: 1-based number in its mode space.
        active: Indices (0-based) of the active rows of ``A`` and ``B``.
        label: What the mode means to a person ("grounded 2,3,5").
    """

    number: int
    active: frozenset[int]
    label: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "active", frozenset(self.active))
        bad = [r for r in self.active if isinstance(r, bool) or not isinstance(r, int) or r < 0]
        if bad:
            raise ParameterError(
                f"mode {self.number!r}: active rows must be integers >= 0, got {sorted(bad)!r}"
            )

    @property
    def rows(self) -> tuple[int, ...]:
        """The active rows, sorted: the row selection giving ``A~``, ``B~`` (eq. (2))."""
        return tuple(sorted(self.active))

    def __str__(self) -> str:
        return f"mode {self.number} ({self.label})"


@dataclass(frozen=True)
class ModeSpace:
    """All modes of a system with ``n_rows`` constraint rows allowed by the rules.

    Args:
        n_rows: Number of constraint rows (rows of ``A``).
        min_active: Fewest active rows a mode may have.
        max_active: Most active rows (``n_rows`` if None).
        always_active: Rows active in every mode.
        never_active: Rows active in no mode.
        row_labels: A short label per row, used in mode labels (row numbers if empty).
        label_prefix: Text before the active rows' labels ("grounded ").
    """

    n_rows: int
    min_active: int = 0
    max_active: int | None = None
    always_active: frozenset[int] = frozenset()
    never_active: frozenset[int] = frozenset()
    row_labels: tuple[str, ...] = ()
    label_prefix: str = "active "

    def __post_init__(self) -> None:
        if self.n_rows < 1:
            raise ParameterError(f"n_rows must be >= 1, got {self.n_rows}")
        object.__setattr__(self, "always_active", frozenset(self.always_active))
        object.__setattr__(self, "never_active", frozenset(self.never_active))
        bad = sorted(r for r in self.always_active | self.never_active if not 0 <= r < self.n_rows)
        if bad:
            raise ParameterError(f"rows {bad} are outside 0..{self.n_rows - 1}")
        if self.always_active & self.never_active:
            raise ParameterError(
                f"rows {sorted(self.always_active & self.never_active)} are both always "
                "and never active"
            )
        if self.row_labels and len(self.row_labels) != self.n_rows:
            raise ParameterError(
                f"row_labels has {len(self.row_labels)} entries, expected {self.n_rows}"
            )
        if self.count == 0:
            raise ParameterError(
                f"the rules admit no mode: {self.n_rows} rows, between {self.min_active} and "
                f"{self.upper} active, always {sorted(self.always_active)}, never "
                f"{sorted(self.never_active)}"
            )

    @property
    def upper(self) -> int:
        """The largest admissible number of active rows."""
        return self.n_rows if self.max_active is None else self.max_active

    @cached_property
    def free_rows(self) -> tuple[int, ...]:
        """Rows that are active in some modes and lifted in others."""
        return tuple(
            r for r in range(self.n_rows) if r not in self.always_active | self.never_active
        )

    def _sizes(self) -> range:
        fixed = len(self.always_active)
        low = max(self.min_active, fixed)
        high = min(self.upper, fixed + len(self.free_rows))
        return range(high, low - 1, -1)

    @property
    def count(self) -> int:
        """Number of modes (eq. (4) for the snake)."""
        f, a = len(self.free_rows), len(self.always_active)
        return sum(comb(f, s - a) for s in self._sizes())

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[Mode]:
        number = 0
        for size in self._sizes():
            for chosen in combinations(self.free_rows, size - len(self.always_active)):
                number += 1
                yield self._make(number, frozenset(chosen) | self.always_active)

    def contains(self, active: Iterable[int]) -> bool:
        """Whether the rules admit this active set."""
        rows = frozenset(active)
        return (
            all(0 <= r < self.n_rows for r in rows)
            and self.always_active <= rows
            and not rows & self.never_active
            and self.min_active <= len(rows) <= self.upper
        )

    def number_of(self, active: Iterable[int]) -> int:
        """The mode number of an active set.

        Raises:
            UnknownModeError: if the rules do not admit ``active``.
        """
        rows = frozenset(active)
        if not self.contains(rows):
            raise UnknownModeError(sorted(rows), self._description())
        free = self.free_rows
        position = {r: i for i, r in enumerate(free)}
        chosen = sorted(position[r] for r in rows - self.always_active)
        f, k, a = len(free), len(chosen), len(self.always_active)
        offset = sum(comb(f, s - a) for s in self._sizes() if s > k + a)
        rank, previous = 0, -1
        for i, c in enumerate(chosen):
            for skipped in range(previous + 1, c):
                rank += comb(f - 1 - skipped, k - 1 - i)
            previous = c
        return offset + rank + 1

    def includes(self, mode: object) -> bool:
        """Whether ``mode`` is one of this space's modes (its rows admitted, its number theirs)."""
        return isinstance(mode, Mode) and _belongs(self, mode)

    def require(self, mode: Mode, what: str = "mode") -> Mode:
        """``mode`` if it belongs to this space.

        Raises:
            UnknownModeError: naming ``what`` and the space, e.g. for a mode of another robot.
        """
        if not self.includes(mode):
            if isinstance(mode, int) and not isinstance(mode, bool):
                raise UnknownModeError(
                    mode,
                    f"{what}: a Mode, not a number; pass modes.mode({mode}) (this space has "
                    f"modes 1..{self.count})",
                )
            raise UnknownModeError(mode, f"{what}: a mode of this space, {self._description()}")
        return mode

    def mode(self, number: int) -> Mode:
        """The mode with this number (any integer type: ``numpy.int64`` from a result too).

        Raises:
            UnknownModeError: if ``number`` is not in ``1..count``.
        """
        try:
            number = operator.index(number) if not isinstance(number, bool) else -1
        except TypeError:
            raise UnknownModeError(number, f"a mode number in 1..{self.count}") from None
        if not 1 <= number <= self.count:
            raise UnknownModeError(number, f"a mode number in 1..{self.count}")
        free, a = self.free_rows, len(self.always_active)
        remaining = number - 1
        for size in self._sizes():
            block = comb(len(free), size - a)
            if remaining < block:
                return self._make(number, self._unrank(remaining, size - a) | self.always_active)
            remaining -= block
        raise UnknownModeError(number, f"a mode number in 1..{self.count}")  # pragma: no cover

    def _unrank(self, rank: int, k: int) -> frozenset[int]:
        free = self.free_rows
        f = len(free)
        chosen: list[int] = []
        start = 0
        for i in range(k):
            for c in range(start, f):
                block = comb(f - 1 - c, k - 1 - i)
                if rank < block:
                    chosen.append(free[c])
                    start = c + 1
                    break
                rank -= block
        return frozenset(chosen)

    def from_active(self, active: Iterable[int]) -> Mode:
        """The [`Mode`][hybridkit.modes.space.Mode] with this active set."""
        rows = frozenset(active)
        return self._make(self.number_of(rows), rows)

    def label_of(self, active: Iterable[int]) -> str:
        """The label of an active set: the prefix and the rows' labels."""
        labels = self.row_labels or tuple(str(r) for r in range(self.n_rows))
        return self.label_prefix + ",".join(labels[r] for r in sorted(active))

    def _make(self, number: int, active: frozenset[int]) -> Mode:
        return Mode(number, active, self.label_of(active))

    def _description(self) -> str:
        return (
            f"an active set of rows 0..{self.n_rows - 1} with {self.min_active}..{self.upper} "
            f"rows, including {sorted(self.always_active)}, excluding {sorted(self.never_active)}"
        )


@lru_cache(maxsize=1 << 16)
def _belongs(space: ModeSpace, mode: Mode) -> bool:
    """Whether ``mode`` is a mode of ``space``; cached, as a decision asks it of every
    candidate several times."""
    return space.contains(mode.active) and space.number_of(mode.active) == mode.number


def modes_within_changes(space: ModeSpace, mode: Mode, changes: int) -> list[Mode]:
    """The modes of ``space`` reached from ``mode`` by toggling at most ``changes`` rows.

    ``mode`` itself is included. Toggled rows are drawn from the space's free rows.
    """
    return list(_within_changes(space, mode, changes))


@lru_cache(maxsize=1 << 12)
def _within_changes(space: ModeSpace, mode: Mode, changes: int) -> tuple[Mode, ...]:
    """[`modes_within_changes`][hybridkit.modes.space.modes_within_changes], cached: a
    local search asks it of the mode in force at every decision (ranking each neighbour
    costs about a millisecond at n = 20)."""
    free = space.free_rows
    found: list[Mode] = []
    for k in range(changes + 1):
        for toggled in combinations(free, k):
            active = mode.active.symmetric_difference(toggled)
            if space.contains(active):
                found.append(space.from_active(active))
    return tuple(found)
