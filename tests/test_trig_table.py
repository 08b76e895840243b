"""The sines and cosines a state's kernels share
([`TrigonometricTable`][hybridkit.symbolic.codegen.TrigonometricTable]): computed once per
state by the model's ``trig_table_kernel`` and read by every kernel, and by an expression
cost term's kernel where the model's table holds what it reads (as it is, or copied), else
computed by the expression's own table kernel. Each path is checked against sympy and the
numpy forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp
from models import (
    TRAIN_START,
    closed_loop_states_agreeing,
    memory_cache,
    trailer_train,
    train_space,
    train_system,
)

from hybridkit import (
    ExpressionCost,
    LinearMotion,
    SumCost,
    compile_scalar_function,
)
from hybridkit.errors import ParameterError
from hybridkit.kernels import model_kernels
from hybridkit.kernels.module_source import module_source, shares_table
from hybridkit.kernels.plan import kernel_plan
from hybridkit.symbolic.codegen import (
    Output,
    TrigonometricTable,
    eliminate_common_subexpressions,
    print_function,
)


def _table_reference(names: tuple[str, ...], q: np.ndarray) -> np.ndarray:
    """``[sin a_0, cos a_0, sin a_1, ...]`` of the arguments ``names`` (sympy text in
    ``q_0, q_1 ...``), evaluated by sympy at ``q``."""
    values = {sp.Symbol(f"q_{i}"): float(x) for i, x in enumerate(q)}
    reference = []
    for name in names:
        argument = float(sp.sympify(name, locals={"Symbol": sp.Symbol, "Add": sp.Add}).subs(values))
        reference += [np.sin(argument), np.cos(argument)]
    return np.array(reference)


def test_the_models_kernels_read_their_sines_and_cosines_from_one_table(capsule_model):
    """The trailer train's headings: its table holds the tractor's and the four trailers'
    (theta, theta + beta_1 ...), equal to sympy's sines and cosines of them, and no kernel
    but the table's computes a sine or a cosine."""
    assert len(capsule_model.trig_arguments) == 5
    kernels = capsule_model.kernel_source.split("\ndef ")
    assert kernels[0].startswith("def trig_table_kernel(q, _out0):")
    assert kernels[0].count("math.sin(") == kernels[0].count("math.cos(") == 5
    for text in kernels[1:]:
        assert "(q, trig, " in text.splitlines()[0]
        assert "math.sin" not in text, text.splitlines()[0]
        assert "math.cos" not in text, text.splitlines()[0]
    module = model_kernels.model_kernel_module(capsule_model)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, capsule_model.n_q)
        trig = np.zeros(10)
        module.trig_table_kernel(q, trig)
        np.testing.assert_allclose(
            trig, _table_reference(capsule_model.trig_arguments, q), rtol=0, atol=1e-15
        )


def test_a_table_names_an_argument_alike_in_every_function_and_drops_dead_temporaries():
    x, y, t = sp.symbols("x y t")
    arguments = [("q", (x, y, t))]
    expression = sp.sin(t) * x + sp.cos(t + y) * y + sp.cos(t) ** 2
    eliminated = eliminate_common_subexpressions(arguments, [Output.scalar(expression)])
    table = TrigonometricTable.of([eliminated])
    assert table.names() == [
        "Symbol('q_2')",
        "Add(Symbol('q_1'), Symbol('q_2'))",
    ]  # sympy's order, in the renamed symbols: q = (x, y, t)
    replacements, reduced = table.reading(*eliminated[1:])
    read = [e for _, e in replacements] + reduced
    assert not any(e.atoms(sp.sin, sp.cos) for e in read)
    # sin t, cos t and cos(t + y) are read; sin(t + y) is not
    assert {str(s) for e in read for s in e.free_symbols if str(s).startswith("trig_")} == {
        "trig_0",
        "trig_1",
        "trig_3",
    }
    assert all(str(e) != "q_1 + q_2" for e in read)  # t + y was read by cos(t + y) alone


def _three_expression_system(model):
    """The train with three expression terms: the obstacle's inverse distance (the model's
    table as it is), the tractor's heading pulled to 0.3 rad through cos(theta) alone (a
    part of the model's table, copied) and a term of sin(theta + o) with a parameter in
    its argument (a table of its own)."""
    declaration = trailer_train()
    x, _, theta = declaration.w
    offset = sp.Symbol("o")
    system = train_system(model)
    obstacle_term = system.cost.terms[0]
    heading = compile_scalar_function(
        "heading", (sp.cos(theta) - np.cos(0.3)) ** 2, declaration.q, (), memory_cache()
    )
    shifted = compile_scalar_function(
        "shifted", x * sp.sin(theta + offset), declaration.q, (offset,), memory_cache()
    )
    cost = SumCost(
        [
            obstacle_term,
            ExpressionCost(heading, weight=2.0),
            ExpressionCost(shifted, LinearMotion(np.array([0.4]), np.array([0.1])), 0.5),
        ]
    )
    return dataclasses.replace(system, cost=cost)


def test_an_expression_reads_the_models_table_as_it_is_copied_or_its_own(capsule_model):
    system = _three_expression_system(capsule_model)
    plan = kernel_plan(system, system.cost)
    expressions = [term.form.expression for term in plan.costs[:3]]
    assert [shares_table(e, capsule_model) for e in expressions] == [True, False, False]
    text = module_source(plan, capsule_model)
    assert "expression_0_value_and_gradient_kernel(q, p[0:2], trig, work[:N_Q])" in text
    assert "    etrig[0] = trig[0]\n    etrig[1] = trig[1]\n" in text  # cos(theta): slot 0
    assert "expression_2_trig_table_kernel(q, p[2:3], etrig)" in text

    assert closed_loop_states_agreeing(system, spread=0.3, seed=5) >= 20
    # each term matters: without the copied or the own-table term, V differs
    reference = dataclasses.replace(system, backend="numpy")
    for index in (1, 2):
        terms = [term for k, term in enumerate(system.cost.terms) if k != index]
        smaller = dataclasses.replace(reference, cost=SumCost(terms))
        q = np.array(TRAIN_START) + np.array([0.2, 0.1, 0.4, 0.0, 0.0, 0.0, 0.0])
        mode = next(iter(train_space()))
        change = smaller.evaluate(q, 1.0, mode).cost - reference.evaluate(q, 1.0, mode).cost
        assert abs(change) > 1e-3


def test_a_table_without_a_kernels_sine_is_refused_by_name():
    x, t = sp.symbols("x t")
    arguments = [("q", (x, t))]
    outputs = [Output.scalar(x * sp.sin(t) + sp.cos(x + t))]
    eliminated = eliminate_common_subexpressions(arguments, outputs)
    only_t = TrigonometricTable([sp.Symbol("q_1")])
    with pytest.raises(ParameterError, match=r"no entry for the arguments \['q_0 \+ q_1'\]"):
        print_function("f_kernel", arguments, outputs, eliminated, "kernel", True, only_t)
