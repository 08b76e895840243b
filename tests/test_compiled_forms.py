"""A term's compiled form, written once beside its numpy form (issue 22): a user's own
cost with a compiled form runs compiled like the library's, and agrees with its numpy
form; a term without one, or a subclass that changed the maths under an inherited form,
is named by the backend report."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest
from models import TRAIN_START, closed_loop_states_agreeing, train_space, train_system

from hybridkit import (
    CompiledTerm,
    Cost,
    DeterminantGuard,
    FlowGuard,
    InverseDeterminantCost,
    JointLimitBarrierCost,
    JointLimitGuard,
    PredictionSettings,
    SumCost,
    kernel,
    predict_batch,
)
from hybridkit.compiled.marker import allocates
from hybridkit.errors import ParameterError
from hybridkit.kernels.compile import REFERENCE_COUNTING, compiled


@kernel
def joint_centring_kernel(
    q, p, constants, count, active_rows, At, det, factored, L, dA, gradient, work
):
    """``w sum_i (phi_i - c_i)^2``: ``constants = [w, c_1, ..., c_nphi]``."""
    weight = constants[0]
    n_phi = constants.shape[0] - 1
    n_w = q.shape[0] - n_phi
    total = 0.0
    for i in range(n_phi):
        offset = q[n_w + i] - constants[1 + i]
        total += offset * offset
        gradient[n_w + i] += 2.0 * weight * offset
    return weight * total


@dataclass(frozen=True)
class JointCentringCost(Cost):
    """A user's quadratic cost pulling the joints towards ``centre``, in numpy and compiled."""

    centre: tuple[float, ...]
    weight: float = 0.5

    def value_and_gradient(self, kinematics, t):
        n_w = kinematics.q.size - len(self.centre)
        offset = kinematics.q[n_w:] - np.array(self.centre)
        gradient = np.zeros(kinematics.q.size)
        gradient[n_w:] = 2.0 * self.weight * offset
        return float(self.weight * offset @ offset), gradient

    def compiled_terms(self):
        return (CompiledTerm(joint_centring_kernel, np.array([self.weight, *self.centre])),)


class PlainCentringCost(JointCentringCost):
    """The same cost with its compiled form forgotten: the numpy path must run."""

    def compiled_terms(self):
        return None


class ScaledCentringCost(JointCentringCost):
    """Changes the numpy maths but inherits the compiled form: it must not compile."""

    def value_and_gradient(self, kinematics, t):
        value, gradient = super().value_and_gradient(kinematics, t)
        return 2.0 * value, 2.0 * gradient


CENTRE = (0.2, -0.3, 0.25, -0.1)


@pytest.fixture(scope="module")
def centring_system(train_model):
    base = train_system(train_model, flow_guards=[DeterminantGuard(0.05)])
    return dataclasses.replace(
        base, cost=SumCost([base.cost, JointCentringCost(CENTRE, weight=0.5)])
    )


def test_a_users_cost_with_a_compiled_form_runs_compiled(centring_system):
    report = centring_system.backend_report()
    assert report.backend == "numba", str(report)
    assert str(report) == "numba (compiled; backend = 'auto')"


def test_a_users_compiled_cost_predicts_what_its_numpy_form_does(centring_system):
    modes = tuple(train_space())
    q0 = np.array(TRAIN_START)
    settings = PredictionSettings(2.0, 0.1)
    numpy = predict_batch(
        dataclasses.replace(centring_system, backend="numpy"), q0, 0.0, modes, settings
    )
    compiled = predict_batch(centring_system, q0, 0.0, modes, settings)
    assert sum(p.feasible for p in numpy) >= 3
    for expected, found in zip(numpy, compiled, strict=True):
        assert found.feasible == expected.feasible, expected.mode
        if expected.feasible:
            assert found.integral == pytest.approx(expected.integral, rel=1e-9, abs=1e-12)
    # the centring term matters: without it the integrals differ by more than 1e-9
    without = dataclasses.replace(centring_system, cost=centring_system.cost.terms[0])
    other = predict_batch(without, q0, 0.0, modes, settings)
    assert max(abs(a.integral - b.integral) for a, b in zip(other, compiled, strict=True)) > 1e-3


def test_a_users_compiled_cost_steers_the_closed_loop_as_its_numpy_form(centring_system):
    assert closed_loop_states_agreeing(centring_system, spread=0.2, seed=7) >= 20


def test_the_kernel_runs_as_plain_python_and_equals_the_numpy_form(centring_system):
    """The compiled form is ordinary Python until numba compiles it: callable as is."""
    from hybridkit import evaluate_mode

    cost = JointCentringCost(CENTRE, weight=0.5)
    model = centring_system.model
    q = np.array(TRAIN_START)
    kinematics = evaluate_mode(model, q, next(iter(train_space())))
    gradient = np.zeros(q.size)
    (form,) = cost.compiled_terms()
    value = form.kernel(q, np.zeros(0), form.constants, 0, None, None, 0.0, False, None, None,
                        gradient, np.zeros(20))  # fmt: skip
    expected_value, expected_gradient = cost.value_and_gradient(kinematics, 0.0)
    assert value == pytest.approx(expected_value, rel=1e-15)
    np.testing.assert_allclose(gradient, expected_gradient, rtol=1e-15)


class Ceiling(FlowGuard):
    name = "theta below 1"

    def margin(self, kinematics, t):
        return 1.0 - float(kinematics.q[2])


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        (
            lambda s: {"cost": PlainCentringCost(CENTRE)},
            "the cost term PlainCentringCost has no compiled form",
        ),
        (
            lambda s: {"cost": ScaledCentringCost(CENTRE)},
            "the cost term ScaledCentringCost overrides value_and_gradient but inherits "
            "JointCentringCost.compiled_terms; define its own compiled_terms",
        ),
        (
            lambda s: {"flow_guards": (Ceiling(),)},
            "the flow guard Ceiling ('theta below 1') has no compiled form",
        ),
        (lambda s: {"backend": "numpy"}, "the system's backend is numpy"),
    ],
    ids=["no form", "stale inherited form", "guard", "numpy"],
)
def test_the_backend_report_names_what_runs_in_numpy(centring_system, change, reason):
    system = dataclasses.replace(centring_system, **change(centring_system))
    report = system.backend_report()
    assert report.backend == "numpy"
    assert report.reason == reason
    if report.requested == "auto":
        with pytest.raises(ParameterError, match=reason.split(" (")[0][:40]):
            predict_batch(
                dataclasses.replace(system, backend="numba"),
                np.array(TRAIN_START),
                0.0,
                tuple(train_space()),
                PredictionSettings(1.0, 0.1),
            )


def test_the_librarys_terms_offer_their_compiled_forms(train_model):
    limits = JointLimitGuard(train_model, 1.2)
    forms = SumCost(
        [InverseDeterminantCost(0.1), JointLimitBarrierCost(limits, 0.01)]
    ).compiled_terms()
    assert [f.kernel.__name__ for f in forms] == [
        "inverse_determinant_kernel",
        "joint_barrier_kernel",
    ]
    np.testing.assert_array_equal(forms[1].constants, [0.01, *limits.lower, *limits.upper])
    assert limits.compiled_form().kernel.__name__ == "joint_limits_kernel"
    with pytest.raises(ParameterError, match="is not marked"):
        CompiledTerm(lambda q: 0.0)


def test_warm_up_announces_a_compile_that_outlasts_its_delay(centring_system, monkeypatch):
    """The announcement comes from a timer while loading goes on, and not at all from a
    load that finishes first (a stub load that waits for it, then one that returns)."""
    import threading

    from hybridkit import backend, warm_up

    announced = threading.Event()

    def slow_load(system):
        assert announced.wait(timeout=60.0)  # finishes only once announced

    monkeypatch.setattr(backend.compiled_prediction, "warm_up", slow_load)
    warm_up(centring_system, announced.set, after=0.0)
    assert announced.is_set()
    quiet = threading.Event()
    monkeypatch.setattr(backend.compiled_prediction, "warm_up", lambda system: None)
    warm_up(centring_system, quiet.set, after=30.0)  # cancelled long before it fires
    assert not quiet.is_set()
    numpy_system = dataclasses.replace(centring_system, backend="numpy")
    warm_up(numpy_system, quiet.set, after=0.0)  # nothing to load: no timer at all
    assert not quiet.is_set()


CALLEE = """from hybridkit import kernel


@kernel
def step(x):
    return x + {increment}
"""

CALLER = """from hybridkit import kernel
from callee import step


@kernel
def twice(x):
    return 2.0 * step(x)
"""


def test_a_kernel_is_compiled_afresh_when_a_callee_in_another_file_changes(tmp_path):
    # numba's cache checks only the caller's own file; the callee's code is compiled into
    # the caller's, so without the callees' hash in its name the second run would read
    # the first callee's machine code from the cache (2 * (1 + 1) = 4, not 6)
    (tmp_path / "caller.py").write_text(CALLER)
    run = (
        "import sys; sys.path.insert(0, sys.argv[1]); "
        "from hybridkit.kernels.compile import compiled; from caller import twice; "
        "print(compiled(twice)(1.0))"
    )
    printed = []
    for increment in (1, 2):
        (tmp_path / "callee.py").write_text(CALLEE.format(increment=increment))
        done = subprocess.run(
            [sys.executable, "-c", run, str(tmp_path)],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")},
        )
        printed.append(done.stdout.strip())
    assert printed == ["4.0", "6.0"]
    cached = sorted(p.name for p in (tmp_path / "numba").rglob("*.nbi"))
    assert sum(name.startswith("caller.twice__") for name in cached) == 2


@kernel
def _scratch_total(n):
    return np.ones(n).sum()  # allocates: a kernel marked as it is by default


@kernel(allocates=False)
def _first_plus_scratch(x):
    return x[1:][0] + _scratch_total(3)


@kernel(allocates=False)
def _allocating_though_marked_free(n):
    return np.zeros(n).sum()


def test_an_allocation_free_kernel_borrows_its_arrays_and_may_call_one_that_allocates():
    """``kernel(allocates=False)`` is compiled without numba's reference counting (what
    a kernel of the default is compiled with, explicitly, so that it never inherits its
    caller's); it may call an allocating kernel, and numba refuses an allocation in it
    with a typing error naming the numpy function."""
    import numba

    assert allocates(_scratch_total)
    assert not allocates(_first_plus_scratch)
    free, allocating = compiled(_first_plus_scratch), compiled(_scratch_total)
    assert free.targetoptions[REFERENCE_COUNTING] is False
    assert allocating.targetoptions[REFERENCE_COUNTING] is True
    assert free(np.array([5.0, 7.0, 9.0])) == 10.0
    with pytest.raises(numba.core.errors.TypingError, match="zeros"):
        compiled(_allocating_though_marked_free)(3)
    with pytest.raises(ParameterError, match=r"allocates=\.\.\.\) must be True or False, got 0"):
        kernel(allocates=0)  # type: ignore[call-overload]
