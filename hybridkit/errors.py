"""The hybridkit exception hierarchy.

Every exception raised on purpose by hybridkit derives from
[`HybridkitError`][hybridkit.errors.HybridkitError] and, where one fits, from the
matching builtin, so ``except ValueError`` keeps working for callers who do not know
hybridkit. Each message names the offending value and what was expected.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


class HybridkitError(Exception):
    """Root of every error hybridkit raises on purpose."""


class DimensionError(HybridkitError, ValueError):
    """An array has the wrong shape.

    Args:
        name: What the array is (``"q"``, ``"K"`` ...).
        expected: The expected shape, written out (``"(8,)"``).
        got: The shape that was given.
    """

    def __init__(self, name: str, expected: str, got: tuple[int, ...]) -> None:
        self.name = name
        self.expected = expected
        self.got = got
        super().__init__(f"{name} has shape {got}, expected {expected}")


class NonFiniteValueError(HybridkitError, ValueError):
    """An input contains NaN or infinity."""

    def __init__(self, name: str, value: object) -> None:
        self.name = name
        self.value = value
        super().__init__(f"{name} must be finite, got {value!r}")


class ParameterError(HybridkitError, ValueError):
    """A parameter is outside its allowed range (a negative gain, a zero period ...)."""


class DefinitionError(HybridkitError, ValueError):
    """A definition with problems; ``problems`` lists every one, so one check reports all.

    Subclasses name what is defined (``subject``).
    """

    subject = "definition"

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        lines = "\n".join(f"  - {problem}" for problem in self.problems)
        super().__init__(f"the {self.subject} has {len(self.problems)} problem(s):\n{lines}")


class ModelDefinitionError(DefinitionError):
    """A symbolic model declaration is incomplete or inconsistent."""

    subject = "model"


class UnknownModeError(HybridkitError, KeyError):
    """A mode number or active set is not part of the mode space or mode graph."""

    def __init__(self, given: object, expected: str) -> None:
        self.given = given
        self.expected = expected
        super().__init__(f"unknown mode {given!r}: expected {expected}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return str(self.args[0])


class SingularConfigurationError(HybridkitError, ArithmeticError):
    """The controlled coordinates are not determined by the active constraints.

    Raised by the plain pseudo-inverse controller when ``A~`` loses full column rank,
    i.e. ``det(A~^T A~)`` is (numerically) zero (the singular configuration of the
    paper's section 3).
    """

    def __init__(self, mode: object, determinant: float, sigma_min: float) -> None:
        self.mode = mode
        self.determinant = determinant
        self.sigma_min = sigma_min
        super().__init__(
            f"singular configuration in {mode}: "
            f"det(A~^T A~) = {determinant:.3e}, smallest singular value of A~ = "
            f"{sigma_min:.3e}; expected A~ of full column rank"
        )


class NoFeasibleModeError(HybridkitError, RuntimeError):
    """No candidate mode satisfies its guards, and the current mode cannot (or may not)
    be kept.

    Attributes:
        time: The switching instant [s].
        current: The mode in force (a [`Mode`][hybridkit.modes.space.Mode]).
        violations: Each candidate mode and the
            [`GuardViolation`][hybridkit.guards.base.GuardViolation] that rejected it.
    """

    def __init__(
        self,
        time: float,
        current: object,
        violations: Mapping[Any, object],
        why_not_current: str = "violates its own guards too",
    ) -> None:
        self.time = time
        self.current = current
        self.violations = dict(violations)
        lines = "\n".join(f"  - {mode}: {violation}" for mode, violation in self.violations.items())
        super().__init__(
            f"no feasible mode at t = {time:.6g} s (current {current} {why_not_current}); "
            f"violated guard of each candidate:\n{lines}"
        )


class NonFiniteStateError(HybridkitError, FloatingPointError):
    """A simulation produced NaN or infinity in the state or the input."""

    def __init__(self, quantity: str, step: int, time: float, value: object) -> None:
        self.quantity = quantity
        self.step = step
        self.time = time
        self.value = value
        super().__init__(f"non-finite {quantity} at step {step} (t = {time:.6g} s): {value!r}")


class ResultFormatError(HybridkitError, ValueError):
    """A saved simulation result cannot be read back."""


class IntegrationError(HybridkitError, RuntimeError):
    """The ODE integrator gave up on an interval (step size underflow and the like)."""


class ConfigurationError(HybridkitError, ValueError):
    """A configuration file (a scenario) has a missing, unknown or invalid key.

    Attributes:
        key: The dotted key (``"controller.K"``), or the table name.
    """

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{key}: {problem}")


class HardwareError(HybridkitError, RuntimeError):
    """A fault on the robot or its bus; the robot has been (or must be) stopped.

    Attributes:
        reason: One line saying why, suitable as the last line a user sees.
        run: What the real-time loop recorded up to the stop (a
            [`RealTimeRun`][hybridkit.running.realtime.RealTimeRun]), or None when the
            loop never ran.
    """

    def __init__(self, reason: str, run: object = None) -> None:
        self.reason = reason
        self.run = run
        super().__init__(reason)


class PoseError(HardwareError):
    """The head pose is stale or not finite, so the loop cannot close."""


class MeasurementError(HardwareError):
    """A live measurement (an obstacle from motion capture) is missing, stale or not
    finite, so the controller cannot use it."""


class StopRequestedError(HardwareError):
    """The process was asked to stop (Ctrl-C, SIGTERM, SIGHUP)."""


class MissingDependencyError(HybridkitError, ImportError):
    """A feature needs a package its install left out (an extra): the message says which
    and how to install it (``pip install 'hybridkit[sweep]'``)."""


class SweepDatasetError(HybridkitError, OSError):
    """A sweep's folder belongs to another sweep, is being written by one, or cannot be
    written (the rows written before are kept)."""


class SystemDefinitionError(DefinitionError):
    """A [`HybridSystem`][hybridkit.system.HybridSystem] is incomplete or
    inconsistent."""

    subject = "hybrid system"


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run, carrying what the run recorded up to then.

    It is a ``KeyboardInterrupt``, deliberately outside
    [`HybridkitError`][hybridkit.errors.HybridkitError]: a script stops as Ctrl-C always
    stops it, and ``except Exception`` never swallows it, while a program that wants the
    partial run catches this class.

    Attributes:
        reason: ``"interrupted by Ctrl-C at t = ... s"``.
        result: The [`SimulationResult`][hybridkit.records.result.SimulationResult] so
            far (its ``stopped_by`` is ``reason``), or None where the loop has none to
            give.
    """

    def __init__(self, reason: str, result: object = None) -> None:
        self.reason = reason
        self.result = result
        super().__init__(reason)


class HybridkitWarning(UserWarning):
    """Root of the warnings hybridkit issues."""


class CacheIntegrityWarning(HybridkitWarning):
    """A compiled-model cache file failed its checksum (or could not be read); it is
    regenerated."""


class KernelCompileWarning(HybridkitWarning):
    """A background compile of a system's kernels failed
    ([`hybridkit.backend.compile_in_background`][hybridkit.backend.compile_in_background]);
    the process goes on with numpy."""


class SweepDataWarning(HybridkitWarning):
    """A file of a sweep's folder is not a readable row of its run and was left out."""


class TrackingResidualWarning(HybridkitWarning):
    """Eq. (5) cannot make ``w`` follow ``w_d`` exactly: ``A~ v`` is not in the range of
    ``B~`` (a constraint row without an actuated coordinate, say)."""


class PredictionDivergedWarning(HybridkitWarning):
    """A candidate's fixed-step prediction of eq. (13) diverged; it was not ranked."""
