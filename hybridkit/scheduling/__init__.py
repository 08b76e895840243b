"""Mode scheduling: choosing $\\sigma_k$ at each switching instant (eqs. (3), (13)).

- [`decision`][hybridkit.scheduling.decision]: the
  [`ModeScheduler`][hybridkit.scheduling.decision.ModeScheduler] protocol and the
  [`Decision`][hybridkit.scheduling.decision.Decision] record;
- [`fixed`][hybridkit.scheduling.fixed]: one mode throughout;
- [`random_switching`][hybridkit.scheduling.random_switching]: seeded random allowed
  switches;
- [`exhaustive`][hybridkit.scheduling.exhaustive]: the full search of eq. (13), the
  reference;
- [`pruned`][hybridkit.scheduling.pruned]: the same minimiser by lattice pruning and
  batched prediction;
- [`local`][hybridkit.scheduling.local]: the same objective over a neighbourhood of the
  current mode and seeded random candidates, for large mode spaces;
- [`planned`][hybridkit.scheduling.planned]: the same objective over (mode, path speed)
  pairs, the head's motion planned with the wheels;
- [`ahead`][hybridkit.scheduling.ahead]: any of them, computed one switching period
  ahead in a worker, so a robot's loop never waits for a decision.
"""

from hybridkit.scheduling.ahead import AheadOfTimeScheduler
from hybridkit.scheduling.decision import Decision, DecisionContext, ModeScheduler
from hybridkit.scheduling.exhaustive import ExhaustiveScheduler
from hybridkit.scheduling.fixed import FixedScheduler
from hybridkit.scheduling.local import LocalSearchScheduler
from hybridkit.scheduling.planned import PathSpeeds, PlannedScheduler
from hybridkit.scheduling.pruned import PrunedExactScheduler
from hybridkit.scheduling.random_switching import RandomScheduler

__all__ = [
    "AheadOfTimeScheduler",
    "Decision",
    "DecisionContext",
    "ExhaustiveScheduler",
    "FixedScheduler",
    "LocalSearchScheduler",
    "ModeScheduler",
    "PathSpeeds",
    "PlannedScheduler",
    "PrunedExactScheduler",
    "RandomScheduler",
]
