"""Exported models (C99, standalone Python) agree with the compiled model to 1e-12; the
typeset forms name every constraint; bad requests are refused."""

from __future__ import annotations

import ast
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from export_helpers import CModel, build_c, load_python
from hypothesis import given, settings
from hypothesis import strategies as st
from models import axle_points, memory_cache, trailer_train

from hybridkit import ExportedFunction
from hybridkit.errors import ModelDefinitionError, ParameterError

configurations = st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7).map(np.array)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("train")
    declaration = trailer_train()
    ox, oy = sp.symbols("o_x o_y")
    obstacle = sum(
        1 / sp.sqrt((p[0] - ox) ** 2 + (p[1] - oy) ** 2) for p in axle_points(declaration)
    )
    functions = [ExportedFunction("obstacle", obstacle, (ox, oy))]
    header, source = declaration.export("c", folder, functions)
    (python,) = declaration.export("python", folder, functions)
    return {
        "c": CModel(build_c(source, folder), "trailer_train", 3, 4, 4),
        "python": load_python(python),
        "compiled": declaration.compile(memory_cache()),
        "header": header.read_text(),
        "obstacle": sp.lambdify([declaration.q, (ox, oy)], obstacle),
    }


@settings(max_examples=30, deadline=None)
@given(configurations)
def test_c_python_and_compiled_numpy_agree(exported, q):
    reference = exported["compiled"].constraint_matrices_with_derivative(q)
    for flavour in (exported["c"], exported["python"]):
        for found, expected in zip(flavour.matrices_with_derivative(q), reference, strict=True):
            np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12)
        for found, expected in zip(flavour.matrices(q), reference[:2], strict=True):
            np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(configurations, st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_exported_functions_return_value_and_gradient(exported, q, ox, oy):
    value, gradient = exported["c"].function("obstacle", q, [ox, oy])
    python_value, python_gradient = exported["python"].obstacle_value_and_gradient(
        q, np.array([ox, oy])
    )
    assert value == pytest.approx(exported["obstacle"](q, (ox, oy)), rel=1e-12)
    assert python_value == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(python_gradient, gradient, rtol=1e-12, atol=1e-12)
    step = 1e-6  # the gradient, independently: central differences
    for k in range(7):
        e = np.eye(7)[k] * step
        slope = (
            exported["c"].function("obstacle", q + e, [ox, oy])[0]
            - exported["c"].function("obstacle", q - e, [ox, oy])[0]
        ) / (2 * step)
        assert gradient[k] == pytest.approx(slope, rel=1e-5, abs=1e-6)


def test_the_header_documents_layout_and_sizes(exported):
    header = exported["header"]
    assert "#define TRAILER_TRAIN_N_Q 7" in header
    assert "#define TRAILER_TRAIN_N_CONSTRAINTS 4" in header
    assert "Row-major: A[i * N_W + j], B[i * N_PHI + k]" in header
    assert "constraint rows: axle_1, axle_2, axle_3, axle_4." in header
    assert "void trailer_train_matrices(const double q[7], double A[12], double B[16]);" in header


def test_the_python_module_needs_numpy_only(tmp_path):
    (path,) = trailer_train().export("python", tmp_path)
    imported = {
        alias.name.split(".")[0]
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in node.names
    }
    assert imported == {"math", "numpy"}
    blocked = (  # hybridkit made unimportable: the module must run on numpy alone
        "import sys, runpy; sys.modules['hybridkit'] = None; "
        f"module = runpy.run_path({str(path)!r}); "
        "print(module['matrices'](__import__('numpy').zeros(7))[0].shape)"
    )
    run = subprocess.run([sys.executable, "-c", blocked], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout == "(4, 3)\n"


def test_typeset_forms_have_one_row_per_named_constraint(tmp_path):
    declaration = trailer_train()
    (latex,) = declaration.export("latex", tmp_path)
    (markdown,) = declaration.export("markdown", tmp_path)
    text = latex.read_text()
    for i in range(1, 5):
        assert text.count(rf"\text{{axle\_{i}}}:\quad &") >= 1
    assert text.count(r"\begin{align*}") == text.count(r"\end{align*}") == 2
    assert text.count("{") == text.count("}")
    table = markdown.read_text().splitlines()
    rows = [line for line in table if line.startswith("| `axle_")]
    assert [row.split("`")[1] for row in rows[:4]] == ["axle_1", "axle_2", "axle_3", "axle_4"]
    assert r"\dot{\beta}_{1}" in rows[0]


def test_bad_exports_are_refused(tmp_path):
    declaration = trailer_train()
    with pytest.raises(ParameterError, match="format 'pdf' is unknown"):
        declaration.export("pdf", tmp_path)  # type: ignore[arg-type]
    stray = ExportedFunction("bad", sp.Symbol("z") * declaration.q[0])
    with pytest.raises(ModelDefinitionError, match=r"function 'bad' uses \['z'\]"):
        declaration.export("c", tmp_path, [stray])
    spaced = ExportedFunction("not valid", declaration.q[0])
    with pytest.raises(ModelDefinitionError, match="name 'not valid' is not an identifier"):
        declaration.export("c", tmp_path, [spaced])
