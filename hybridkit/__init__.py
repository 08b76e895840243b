"""hybridkit: switched kinematic constraint systems.

Robots whose set of active velocity (Pfaffian) constraints changes at run time, after
Tanaka & Matsuno, "Control of snake robots with switching constraints". See
``docs/architecture.md`` for which module implements which equation.

Everything a robot package needs is importable from here (and the exceptions from
[`hybridkit.errors`][hybridkit.errors]); the submodules are the implementation.
"""

from hybridkit.backend import (
    BackgroundCompilation,
    compile_in_background,
    predict,
    predict_batch,
    runs_compiled,
    warm_up,
)
from hybridkit.command_line import (
    add_command,
    command_parser,
    named_file,
    output_folder,
    positive_seconds,
    prepare_output,
    run_command,
    udp_port,
    verbosity,
)
from hybridkit.compiled import CompiledController, CompiledTerm, kernel
from hybridkit.configuration import (
    Setting,
    check_setting,
    read_table,
    setting,
    settings_of,
    settings_table,
)
from hybridkit.control.pseudo_inverse import (
    ControlStep,
    DampedPseudoInverseController,
    PseudoInverseController,
)
from hybridkit.control.reference import LinearReference, Reference, RetimedReference
from hybridkit.control.switching import SwitchingController
from hybridkit.control.transitions import (
    FixedTransition,
    InstantTransition,
    RowTransitions,
    TransitionModel,
)
from hybridkit.costs import (
    Cost,
    ExpressionCost,
    InverseDeterminantCost,
    JointLimitBarrierCost,
    ObstacleClearanceCost,
    SumCost,
    ZeroCost,
)
from hybridkit.guards import (
    CommonSupportGuard,
    DeterminantGuard,
    FlowGuard,
    GuardViolation,
    JointLimitGuard,
    ObstacleClearanceGuard,
    SelfCollisionGuard,
    SupportPolygonGuard,
    SwitchGuard,
    pair_clearances,
)
from hybridkit.kernels.guard_margin import CompiledGuardMargin, compiled_guard_margin
from hybridkit.kinematics.batch import BatchKinematics
from hybridkit.kinematics.geometry import (
    box_corners,
    convex_clearances,
    segment_distances,
    segment_pair_distances,
)
from hybridkit.kinematics.mode import ModeKinematics, evaluate_mode
from hybridkit.kinematics.support_polygon import support_margin
from hybridkit.modes.graph import ModeGraph, SwitchGraph, Transition
from hybridkit.modes.lazy_graph import LazyModeGraph
from hybridkit.modes.space import Mode, ModeSpace, modes_within_changes
from hybridkit.parameters import LinearMotion, ParameterSource, PredictionPolicy
from hybridkit.prediction.outcome import Prediction
from hybridkit.prediction.settings import MAX_PREDICTION_STEPS, PredictionSettings
from hybridkit.records.csv_io import read_csv, write_csv
from hybridkit.records.decision_record import DecisionRecord
from hybridkit.records.mcap_log import McapRunWriter
from hybridkit.records.result import SimulationResult
from hybridkit.records.scene import Disc, RobotScene
from hybridkit.records.sweep import (
    SweepProgress,
    SweepRun,
    local_client,
    read_sweep,
    run_sweep,
    spawn_seeds,
)
from hybridkit.records.sweep import grid as sweep_grid
from hybridkit.running.command_line_kernels import CommandLineKernels, add_backend_option
from hybridkit.running.hybrid_loop import Channel, Plant, Recorder, RecordSinks, run_hybrid_loop
from hybridkit.running.live_parameters import LiveParameters
from hybridkit.running.pose_sources import (
    OdometryPoseSource,
    PoseSample,
    PoseSource,
    SimulatedPoseSource,
    checked_pose,
    odometry_increment,
)
from hybridkit.running.realtime import (
    Actuators,
    RealTimePlant,
    RealTimeRun,
    RealTimeSettings,
    run_realtime,
)
from hybridkit.running.simulation import MAX_SAMPLES, OdePlant, SimulationSettings, simulate
from hybridkit.scheduling import (
    AheadOfTimeScheduler,
    Decision,
    DecisionContext,
    ExhaustiveScheduler,
    FixedScheduler,
    LocalSearchScheduler,
    ModeScheduler,
    PathSpeeds,
    PlannedScheduler,
    PrunedExactScheduler,
    RandomScheduler,
)
from hybridkit.stop_signals import StopSignals
from hybridkit.stop_signals import in_force as stop_signals_in_force
from hybridkit.symbolic import (
    EXPORT_FORMATS,
    CompilationCache,
    CompiledModel,
    CompiledScalarFunction,
    ExportedFunction,
    KinematicModel,
    compile_recipe,
    compile_scalar_function,
    compile_scalar_recipe,
    export_model,
    source_hash,
)
from hybridkit.system import (
    BACKENDS,
    Backend,
    BackendReport,
    HybridSystem,
    LoopEvaluation,
    LoopSample,
)
from hybridkit.validation import (
    FloatArray,
    as_vector,
    finite_float,
    non_negative_float,
    positive_float,
)

__version__ = "0.1.0"

__all__ = [
    "BACKENDS",
    "EXPORT_FORMATS",
    "MAX_PREDICTION_STEPS",
    "MAX_SAMPLES",
    "Actuators",
    "AheadOfTimeScheduler",
    "Backend",
    "BackendReport",
    "BackgroundCompilation",
    "BatchKinematics",
    "Channel",
    "CommandLineKernels",
    "CommonSupportGuard",
    "CompilationCache",
    "CompiledController",
    "CompiledGuardMargin",
    "CompiledModel",
    "CompiledScalarFunction",
    "CompiledTerm",
    "ControlStep",
    "Cost",
    "DampedPseudoInverseController",
    "Decision",
    "DecisionContext",
    "DecisionRecord",
    "DeterminantGuard",
    "Disc",
    "ExhaustiveScheduler",
    "ExportedFunction",
    "ExpressionCost",
    "FixedScheduler",
    "FixedTransition",
    "FloatArray",
    "FlowGuard",
    "GuardViolation",
    "HybridSystem",
    "InstantTransition",
    "InverseDeterminantCost",
    "JointLimitBarrierCost",
    "JointLimitGuard",
    "KinematicModel",
    "LazyModeGraph",
    "LinearMotion",
    "LinearReference",
    "LiveParameters",
    "LocalSearchScheduler",
    "LoopEvaluation",
    "LoopSample",
    "McapRunWriter",
    "Mode",
    "ModeGraph",
    "ModeKinematics",
    "ModeScheduler",
    "ModeSpace",
    "ObstacleClearanceCost",
    "ObstacleClearanceGuard",
    "OdePlant",
    "OdometryPoseSource",
    "ParameterSource",
    "PathSpeeds",
    "PlannedScheduler",
    "Plant",
    "PoseSample",
    "PoseSource",
    "Prediction",
    "PredictionPolicy",
    "PredictionSettings",
    "PrunedExactScheduler",
    "PseudoInverseController",
    "RandomScheduler",
    "RealTimePlant",
    "RealTimeRun",
    "RealTimeSettings",
    "RecordSinks",
    "Recorder",
    "Reference",
    "RetimedReference",
    "RobotScene",
    "RowTransitions",
    "SelfCollisionGuard",
    "Setting",
    "SimulatedPoseSource",
    "SimulationResult",
    "SimulationSettings",
    "StopSignals",
    "SumCost",
    "SupportPolygonGuard",
    "SweepProgress",
    "SweepRun",
    "SwitchGraph",
    "SwitchGuard",
    "SwitchingController",
    "Transition",
    "TransitionModel",
    "ZeroCost",
    "__version__",
    "add_backend_option",
    "add_command",
    "as_vector",
    "box_corners",
    "check_setting",
    "checked_pose",
    "command_parser",
    "compile_in_background",
    "compile_recipe",
    "compile_scalar_function",
    "compile_scalar_recipe",
    "compiled_guard_margin",
    "convex_clearances",
    "evaluate_mode",
    "export_model",
    "finite_float",
    "kernel",
    "local_client",
    "modes_within_changes",
    "named_file",
    "non_negative_float",
    "odometry_increment",
    "output_folder",
    "pair_clearances",
    "positive_float",
    "positive_seconds",
    "predict",
    "predict_batch",
    "prepare_output",
    "read_csv",
    "read_sweep",
    "read_table",
    "run_command",
    "run_hybrid_loop",
    "run_realtime",
    "run_sweep",
    "runs_compiled",
    "segment_distances",
    "segment_pair_distances",
    "setting",
    "settings_of",
    "settings_table",
    "simulate",
    "source_hash",
    "spawn_seeds",
    "stop_signals_in_force",
    "support_margin",
    "sweep_grid",
    "udp_port",
    "verbosity",
    "warm_up",
    "write_csv",
]
