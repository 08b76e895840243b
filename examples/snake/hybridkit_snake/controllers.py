"""The paper's controller against the constrained one, on the instant and lagging plants.

[`paper_controller`][hybridkit_snake.controllers.paper_controller] turns a scenario's
controller into the paper's own (no joint limits, no self-collision guard, eq. (9) on
link centres, switches assumed instant, no smoothing, the current mode kept when none is
admissible, a horizon of one switching period);
[`controller_variants`][hybridkit_snake.controllers.controller_variants] pairs both
controllers with both plants, the runs ``hybridkit-snake compare --controllers`` makes.
"""

from __future__ import annotations

from dataclasses import replace

from hybridkit_snake.scenario import PlantSection, Scenario

LAGGING_PLANT = "pitch_servo"
"""The lagging plant of the comparison: the pitch joints under Table 1 and eq. (14)."""


def paper_controller(scenario: Scenario) -> Scenario:
    """``scenario`` with the paper's controller (see the module doc)."""
    return replace(
        scenario,
        robot=replace(scenario.robot, joint_limit=None, self_collision=False),
        controller=replace(
            scenario.controller,
            transition_aware=False,
            smoothing=0.0,
            obstacle_term="center",
            joint_barrier=0.0,
            infeasible="keep",
            horizon=None,
        ),
    )


def on_plant(scenario: Scenario, transition: str) -> Scenario:
    """``scenario`` with ``[plant] transition = transition``."""
    return replace(scenario, plant=PlantSection(transition))  # type: ignore[arg-type]


def controller_variants(scenario: Scenario) -> list[tuple[str, str, Scenario]]:
    """``(controller, plant, scenario)`` for the paper's and the scenario's own
    controller on the instant plant and on the lagging one, in that order."""
    variants = []
    for plant in ("instant", LAGGING_PLANT):
        for label, chosen in (("paper", paper_controller(scenario)), ("constrained", scenario)):
            variants.append((label, plant, on_plant(chosen, plant)))
    return variants
