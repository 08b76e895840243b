"""The wheeled snake robot of Tanaka & Matsuno on hybridkit.

- [`robot`][hybridkit_snake.robot]: the n-link model (section 2) and its modes (eq.
  (4));
- [`cost`][hybridkit_snake.cost]: the cost of eq. (9);
- [`obstacle`][hybridkit_snake.obstacle]: the moving obstacle, clearance and collision;
- [`scenario`][hybridkit_snake.scenario]: scenario files (section 4's values ship as
  ``paper``);
- [`experiment`][hybridkit_snake.experiment]: guards (10)-(12), schedulers, runs;
- [`summary`][hybridkit_snake.summary], [`plots`][hybridkit_snake.plots],
  [`arguments`][hybridkit_snake.arguments], [`cli`][hybridkit_snake.cli]: outputs and
  the ``hybridkit-snake`` command;
- [`hardware`][hybridkit_snake.hardware]: section 5, the Dynamixel bus, Table 1 lifting,
  eq. (14), motion capture and the hardware run.
"""

from hybridkit_snake.experiment import Experiment, SnakeRun, build_experiment, run_experiment
from hybridkit_snake.robot import SnakeRobot
from hybridkit_snake.scenario import Scenario, load_scenario, parse_scenario

__all__ = [
    "Experiment",
    "Scenario",
    "SnakeRobot",
    "SnakeRun",
    "build_experiment",
    "load_scenario",
    "parse_scenario",
    "run_experiment",
]
