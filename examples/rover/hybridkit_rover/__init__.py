"""A six-legged wheel-legged rover on hybridkit's public API (see ``examples/rover/README.md``)."""

from hybridkit_rover.experiment import (
    SUMMARY_KEYS,
    RoverExperiment,
    RoverRun,
    build_experiment,
    run_scenario,
    summarize,
)
from hybridkit_rover.robot import DEFAULT_LEGS, Leg, Rover, RoverGeometry, build_model
from hybridkit_rover.scenario import RoverScenario, bundled_scenario, load_scenario, parse_scenario

__all__ = [
    "DEFAULT_LEGS",
    "SUMMARY_KEYS",
    "Leg",
    "Rover",
    "RoverExperiment",
    "RoverGeometry",
    "RoverRun",
    "RoverScenario",
    "build_experiment",
    "build_model",
    "bundled_scenario",
    "load_scenario",
    "parse_scenario",
    "run_scenario",
    "summarize",
]
