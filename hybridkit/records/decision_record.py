"""The saved summary of one decision of eq. (13):
[`DecisionRecord`][hybridkit.records.decision_record.DecisionRecord]."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from hybridkit.guards.base import GuardViolation
from hybridkit.scheduling.decision import Decision


@dataclass(frozen=True)
class DecisionRecord:
    """The saved summary of one [`Decision`][hybridkit.scheduling.decision.Decision].

    Attributes:
        time: Switching instant [s].
        from_mode, to_mode: Mode numbers before and after.
        candidates: Number of candidates considered.
        feasible: Number of feasible candidates.
        cost: Objective of the chosen mode (NaN if none was minimised).
        elapsed_s: Wall time of the decision [s].
        fallback: Whether the current mode was kept for want of a feasible one.
        rejected_by: Candidates rejected, per guard name.
        costs: Mode number -> predicted objective, for every feasible candidate.
        rejections: Mode number -> the guard that rejected it, for every other candidate.
        bounded: Mode numbers cut by branch and bound (partial cost above a complete one).
        late: Whether a decision computed ahead of time missed its instant, so the
            current mode was kept.
        path_speed: The path's clock rate a planner chose for the interval (1, the
            path as given, where the scheduler plans no motion).
        lateral_rate: How fast a planner moved the reference off the path over the
            interval (0 where it plans no motion).
    """

    time: float
    from_mode: int
    to_mode: int
    candidates: int
    feasible: int
    cost: float
    elapsed_s: float
    fallback: bool
    rejected_by: dict[str, int] = field(default_factory=dict)
    costs: dict[int, float] = field(default_factory=dict)
    rejections: dict[int, GuardViolation] = field(default_factory=dict)
    bounded: tuple[int, ...] = ()
    late: bool = False
    path_speed: float = 1.0
    lateral_rate: float = 0.0

    @classmethod
    def from_decision(cls, decision: Decision) -> DecisionRecord:
        """Summarise a decision, keeping every candidate's cost or rejection."""
        return cls(
            decision.time,
            decision.current.number,
            decision.chosen.number,
            len(decision.candidates),
            len(decision.costs),
            float(decision.chosen_cost),
            decision.elapsed_s,
            decision.fallback,
            decision.rejected_by,
            {mode.number: float(cost) for mode, cost in decision.costs.items()},
            {mode.number: violation for mode, violation in decision.rejections.items()},
            tuple(mode.number for mode in decision.bounded),
            decision.late,
            float(decision.path_speed),
            float(decision.lateral_rate),
        )

    def explain(self, mode_number: int) -> str:
        """Why mode ``mode_number`` was or was not chosen at this decision, in one line."""
        chosen = f"mode {self.to_mode} was chosen at t = {self.time:.6g} s"
        if mode_number == self.to_mode:
            how = f"least predicted cost {self.cost:.6g}" if self.costs else "fallback or no search"
            if self.late:
                how = "the decision computed ahead of time was late: the current mode was kept"
            return f"{chosen} ({how})"
        if mode_number in self.costs:
            return (
                f"mode {mode_number}: predicted cost {self.costs[mode_number]:.6g} > "
                f"{self.cost:.6g}; {chosen}"
            )
        if mode_number in self.rejections:
            return f"mode {mode_number}: rejected, {self.rejections[mode_number]}; {chosen}"
        if mode_number in self.bounded:
            return (
                f"mode {mode_number}: cut by branch and bound (its partial cost passed a "
                f"complete one); {chosen}"
            )
        return f"mode {mode_number}: not a candidate; {chosen}"

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (mode numbers as string keys, violations as dicts)."""
        record = asdict(self)
        record["costs"] = {str(k): v for k, v in self.costs.items()}
        record["rejections"] = {str(k): asdict(v) for k, v in self.rejections.items()}
        record["bounded"] = list(self.bounded)
        return record

    @classmethod
    def from_json(cls, record: dict[str, Any]) -> DecisionRecord:
        """The inverse of
        [`to_json`][hybridkit.records.decision_record.DecisionRecord.to_json]."""
        values = dict(record)
        values["costs"] = {int(k): float(v) for k, v in values.get("costs", {}).items()}
        values["rejections"] = {
            int(k): GuardViolation(**v) for k, v in values.get("rejections", {}).items()
        }
        values["bounded"] = tuple(int(v) for v in values.get("bounded", ()))
        return cls(**values)
