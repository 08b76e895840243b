"""What two kernel modules have in common is compiled once (issue 25: compile less): a
model's generated kernels for every structure of it, and the closed loop's kernels for
the prediction and the flow between switches."""

from __future__ import annotations

import re

import numpy as np
import pytest
from compile_events import CompileEvents
from models import train_system

from hybridkit import (
    DeterminantGuard,
    LinearMotion,
    ObstacleClearanceGuard,
    SupportPolygonGuard,
    warm_up,
)
from hybridkit.kernels import loading, model_kernels
from hybridkit.kernels import prediction as compiled_prediction
from hybridkit.kernels.flow import compiled_flow
from hybridkit.symbolic.compiled_model import KERNEL_FUNCTIONS

MODEL_KERNELS = {f"{name}_kernel" for name in KERNEL_FUNCTIONS}


@pytest.fixture
def empty_kernel_cache(tmp_path, monkeypatch):
    """Every generated module written and compiled afresh, in a folder of this test's."""
    monkeypatch.setenv("HYBRIDKIT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(loading, "_LOADED", {})
    monkeypatch.setattr(compiled_prediction, "_MODULES", {})
    monkeypatch.setattr(model_kernels, "_MODULES", {})


def test_the_flow_and_a_second_structure_compile_none_of_what_is_compiled_already(
    capsule_model, empty_kernel_cache
):
    """One empty cache for both (each glue compiles for tens of seconds): the flow after
    the closed loop's prediction, then another structure of the same model."""
    support = SupportPolygonGuard(capsule_model)
    centre = LinearMotion(np.array([0.6, 0.02]), np.array([-0.05, 0.0]))
    obstacle = ObstacleClearanceGuard(capsule_model, centre, 0.05, name="obstacle reached")
    one_guard = train_system(capsule_model, flow_guards=(support,), stop_guards=[obstacle])
    two_guards = train_system(
        capsule_model, flow_guards=(support, DeterminantGuard(0.03)), stop_guards=[obstacle]
    )
    flow = compiled_flow(one_guard)
    assert flow is not None
    with CompileEvents() as predicting:
        warm_up(one_guard, flow=False)
    with CompileEvents() as flowing:
        flow.warm_up()
    with CompileEvents() as second:
        warm_up(two_guards, flow=False)
    closed_loop = {"closed_loop_rate", "_evaluate", "_cost"}
    assert closed_loop <= set(predicting.names)
    assert MODEL_KERNELS & set(predicting.names) >= {
        "matrices_with_derivative_kernel",
        "support_points_kernel",
        "center_of_gravity_kernel",
    }
    assert "flow_rk45" in flowing.names
    assert (closed_loop | MODEL_KERNELS) & set(flowing.names) == set()
    assert "predict_serial" in second.names  # a module of its own: its glue compiled
    assert MODEL_KERNELS & set(second.names) == set()


def test_a_model_kernel_writes_only_the_entries_that_can_be_non_zero(capsule_model):
    """The model's kernels leave the structural zeros of their outputs as they are (the
    glue's arrays are zeroed once and written only by them): marked with NaN, those
    entries stay NaN, are zero in the numpy functions at every state, and the others
    equal the numpy functions'."""
    module = model_kernels.model_kernel_module(capsule_model)
    rng = np.random.default_rng(3)
    states = [rng.uniform(-0.6, 0.6, capsule_model.n_q) for _ in range(5)]
    untouched_somewhere = 0
    for name in KERNEL_FUNCTIONS:
        reference = [getattr(capsule_model.unchecked, name)(q) for q in states]
        reference = [(r,) if isinstance(r, np.ndarray) else tuple(r) for r in reference]
        outputs = [np.full(r.shape, np.nan) for r in reference[0]]
        for q, expected in zip(states, reference, strict=True):
            trig = np.zeros(2 * len(capsule_model.trig_arguments))
            module.trig_table_kernel(q, trig)
            getattr(module, f"{name}_kernel")(q, trig, *outputs)
            for out, value in zip(outputs, expected, strict=True):
                untouched = np.isnan(out)
                np.testing.assert_allclose(
                    out[~untouched], value[~untouched], rtol=1e-13, atol=1e-15
                )
                assert np.all(value[untouched] == 0.0)
        untouched_somewhere += sum(int(np.isnan(out).sum()) for out in outputs)
    assert untouched_somewhere > 0  # dA/dq has structural zeros: the test can tell


def _body(llvm: str, name: str) -> str:
    """The text of the function ``name`` of a generated module in numba's LLVM IR (its
    mangled name holds ``<length><name>B`` after the module's)."""
    found = re.search(
        rf"^define [^\n]*@\"?_ZN\d+hybridkit_kernel_\w+?{len(name)}{name}B.*?^}}", llvm, re.M | re.S
    )
    assert found is not None, f"{name} is not defined in the IR"
    return found.group(0)


def test_the_candidate_loop_and_the_flow_count_no_references(capsule_model, empty_kernel_cache):
    """numba counts references to every array argument at each call of a function that
    calls another (two atomic operations per array, 40 % of a ten-link decision); the
    functions of the candidate loop and of the flow allocate nothing and are compiled
    without it. Their IR, compiled afresh here, has no reference count, while the
    function that allocates a candidate's scratch has (so the count can tell)."""
    system = train_system(capsule_model, flow_guards=(SupportPolygonGuard(capsule_model),))
    flow = compiled_flow(system)
    assert flow is not None
    warm_up(system, flow=False)
    flow.warm_up()
    (module,) = compiled_prediction._MODULES.values()
    counted = {}
    for name in (
        "_predict",
        "_evaluate",
        "_cost",
        "_guards",
        "_closed_loop_rate",
        "_flow_rate",
        "_candidate",
    ):
        dispatcher = getattr(module, name)
        (llvm,) = dispatcher.inspect_llvm().values()
        body = _body(llvm, name)
        counted[name] = body.count("@NRT_incref(") + body.count("@NRT_decref(")
    assert counted.pop("_candidate") > 0
    assert counted == dict.fromkeys(counted, 0)
