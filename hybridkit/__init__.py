"""hybridkit: switched kinematic constraint systems.

Robots whose set of active velocity (Pfaffian) constraints changes at run time, after
Tanaka & Matsuno, "Control of snake robots with switching constraints". See
``docs/architecture.md`` for which module implements which equation.
"""

from hybridkit.closed_loop import ClosedLoop, LoopEvaluation
from hybridkit.costs import Cost, ExpressionCost, InverseDeterminantCost, SumCost, ZeroCost
from hybridkit.guards import (
    CommonSupportGuard,
    DeterminantGuard,
    FlowGuard,
    GuardViolation,
    SupportPolygonGuard,
    SwitchGuard,
)
from hybridkit.kinematics import ModeKinematics, evaluate_mode
from hybridkit.lazy_mode_graph import LazyModeGraph
from hybridkit.mode_graph import ModeGraph, SwitchGraph, Transition
from hybridkit.modes import Mode, ModeSpace, modes_within_changes
from hybridkit.parameter_sources import LinearMotion, ParameterSource, PredictionPolicy
from hybridkit.prediction import Prediction, PredictionSettings, predict
from hybridkit.pseudo_inverse import (
    ControlStep,
    DampedPseudoInverseController,
    PseudoInverseController,
)
from hybridkit.reference import LinearReference, Reference
from hybridkit.result import DecisionRecord, SimulationResult
from hybridkit.scheduling import (
    Decision,
    DecisionContext,
    ExhaustiveScheduler,
    FixedScheduler,
    LocalSearchScheduler,
    ModeScheduler,
    PrunedExactScheduler,
    RandomScheduler,
)
from hybridkit.simulation import SimulationSettings, simulate
from hybridkit.support_polygon import support_margin
from hybridkit.symbolic import (
    CompilationCache,
    CompiledModel,
    CompiledScalarFunction,
    KinematicModel,
    compile_recipe,
    compile_scalar_function,
    compile_scalar_recipe,
    source_hash,
)

__version__ = "0.1.0"

__all__ = [
    "ClosedLoop",
    "CommonSupportGuard",
    "CompilationCache",
    "CompiledModel",
    "CompiledScalarFunction",
    "ControlStep",
    "Cost",
    "DampedPseudoInverseController",
    "Decision",
    "DecisionContext",
    "DecisionRecord",
    "DeterminantGuard",
    "ExhaustiveScheduler",
    "ExpressionCost",
    "FixedScheduler",
    "FlowGuard",
    "GuardViolation",
    "InverseDeterminantCost",
    "KinematicModel",
    "LazyModeGraph",
    "LinearMotion",
    "LinearReference",
    "LocalSearchScheduler",
    "LoopEvaluation",
    "Mode",
    "ModeGraph",
    "ModeKinematics",
    "ModeScheduler",
    "ModeSpace",
    "ParameterSource",
    "Prediction",
    "PredictionPolicy",
    "PredictionSettings",
    "PrunedExactScheduler",
    "PseudoInverseController",
    "RandomScheduler",
    "Reference",
    "SimulationResult",
    "SimulationSettings",
    "SumCost",
    "SupportPolygonGuard",
    "SwitchGraph",
    "SwitchGuard",
    "Transition",
    "ZeroCost",
    "__version__",
    "compile_recipe",
    "compile_scalar_function",
    "compile_scalar_recipe",
    "evaluate_mode",
    "modes_within_changes",
    "predict",
    "simulate",
    "source_hash",
    "support_margin",
]
