"""The snake's derived model exported (issue 14): the compact form equals the derivation,
and the C and standalone Python code equal the compiled model to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from export_helpers import CModel, build_c, load_python
from hybridkit_snake.cli import main
from hybridkit_snake.cost import inverse_distance, inverse_distance_function
from hybridkit_snake.robot import SnakeGeometry, SnakeRobot, build_model
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hybridkit import CompilationCache, ExportedFunction
from hybridkit.symbolic.simplify import canonical


@pytest.mark.parametrize("links", [3, 4, 5, 6])
def test_the_compact_form_equals_the_derivation(links):
    model = build_model(links, SnakeGeometry())
    raw, readable = model.derive(), model.simplified()
    for compact, derived in zip([*readable.A, *readable.B], [*raw.A, *raw.B], strict=True):
        assert canonical(compact - derived) == 0
    if links <= 4:  # dA/dq is the derivative of the compact A; check it outright too
        for compact, derived in zip(
            sp.flatten(readable.dA_dq.tolist()), sp.flatten(raw.dA_dq.tolist()), strict=True
        ):
            assert canonical(compact - derived) == 0


def test_the_compact_form_is_the_papers():
    links = 6
    readable = build_model(links, SnakeGeometry()).simplified()
    phi = sp.symbols("phi_1:6")
    # row of link 6: the axle normal, and the lever arm l_f + L sum cos(phi_j + ... + phi_5)
    assert readable.A[4, 0] == -sp.sin(sum(phi) + sp.Symbol("theta_h"))
    lever = 0.088 + sum(0.176 * sp.cos(sum(phi[j:])) for j in range(5))
    assert sp.expand(readable.A[4, 2] - lever) == 0
    # rotation invariance made visible: the compact lever arm no longer names the heading
    theta_h = sp.Symbol("theta_h")
    raw = build_model(links, SnakeGeometry()).derive().A[4, 2]
    assert theta_h in raw.free_symbols
    assert theta_h not in readable.A[4, 2].free_symbols
    assert sp.count_ops(readable.A[4, 2]) <= sp.count_ops(raw) / 3  # measured: 25 against 80


@pytest.fixture(scope="module", params=[4, 6, 12], ids=lambda n: f"{n} links")
def exported(request, tmp_path_factory):
    links = request.param
    folder = tmp_path_factory.mktemp(f"snake{links}")
    geometry = SnakeGeometry()
    expression, _, parameters = inverse_distance(links, geometry)
    functions = [ExportedFunction("inverse_distance", expression, parameters)]
    model = build_model(links, geometry)
    _, source = model.export("c", folder, functions)
    (python,) = model.export("python", folder, functions)
    robot = SnakeRobot(links, cache=CompilationCache(None))
    return {
        "links": links,
        "c": CModel(build_c(source, folder), f"snake_{links}", 3, links - 1, links - 1),
        "python": load_python(python),
        "compiled": robot.model,
        "cost": inverse_distance_function(robot, CompilationCache(None)),
    }


@settings(max_examples=20, deadline=None)
@given(data=st.data())
def test_exported_code_equals_the_compiled_model(exported, data):
    n_q = exported["links"] + 2
    q = np.array(data.draw(st.lists(st.floats(-3.2, 3.2), min_size=n_q, max_size=n_q)))
    obstacle = np.array(data.draw(st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=2)))
    reference = exported["compiled"].constraint_matrices_with_derivative(q)
    for flavour in (exported["c"], exported["python"]):
        for found, expected in zip(flavour.matrices_with_derivative(q), reference, strict=True):
            np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12)
    with np.errstate(all="ignore"):
        value, gradient = exported["cost"].value_and_gradient(q, obstacle)
    # eq. (9) is singular with the obstacle on a link centre (hypothesis found one: head
    # at the origin, the obstacle at (0.088, 0.088)): no code has a value to agree on
    assume(np.isfinite(value) and np.all(np.isfinite(gradient)) and abs(value) < 1e12)
    c_value, c_gradient = exported["c"].function("inverse_distance", q, obstacle)
    p_value, p_gradient = exported["python"].inverse_distance_value_and_gradient(q, obstacle)
    for found, found_gradient in ((c_value, c_gradient), (p_value, p_gradient)):
        assert found == pytest.approx(value, rel=1e-12)
        np.testing.assert_allclose(found_gradient, gradient, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("format", ["latex", "markdown", "c", "python"])
def test_the_model_command_writes_each_format(format, tmp_path, capsys):
    assert main(["model", "--links", "3", "--format", format, "--out", str(tmp_path)]) == 0
    written = [line for line in capsys.readouterr().out.splitlines() if line]
    suffixes = {"latex": [".tex"], "markdown": [".md"], "c": [".h", ".c"], "python": [".py"]}
    assert [path[-len(s) :] for path, s in zip(written, suffixes[format], strict=True)] == (
        suffixes[format]
    )
    text = (tmp_path / f"snake_3{suffixes[format][0]}").read_text()  # the C header names rows
    assert "wheel_2" in text.replace(r"\_", "_")


@pytest.mark.parametrize("links", ["2", "31", "1000000"])
def test_a_snake_too_short_or_too_long_to_derive_is_refused(links, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["model", "--links", links, "--format", "c", "--out", str(out)]) == 2
    assert f"--links: must be from 3 to 30, got {links}" in capsys.readouterr().err
    assert not out.exists()


def test_the_docs_c_program_compiles_and_prints_the_models_numbers(tmp_path, monkeypatch):
    import re
    import subprocess
    from pathlib import Path

    page = (Path(__file__).resolve().parents[3] / "docs" / "model-export.md").read_text()
    program = re.search(r"```c\n(.*?)```", page, re.S).group(1)
    assert main(["model", "--links", "6", "--format", "c", "--out", str(tmp_path)]) == 0
    (tmp_path / "example.c").write_text(program)
    command = ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "example.c", "snake_6.c"]
    subprocess.run([*command, "-lm", "-o", "example"], cwd=tmp_path, check=True)
    printed = subprocess.run(
        ["./example"], cwd=tmp_path, check=True, capture_output=True, text=True
    ).stdout
    q = np.array([-0.01, -0.01, 3.24, -0.5236, -0.5236, 0.5236, 0.5236, 0.5236])
    robot = SnakeRobot(6, cache=CompilationCache(None))
    A, _ = robot.model.constraint_matrices(q)
    value, gradient = inverse_distance_function(robot, CompilationCache(None)).value_and_gradient(
        q, np.array([-0.6, -0.3])
    )
    assert printed == (
        f"A[4][2] = {A[4, 2]:.6f}\nsum 1/d_i = {value:.6f}, d/dphi_1 = {gradient[3]:.6f}\n"
    )


def test_the_docs_python_example_exports(tmp_path, monkeypatch):
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[3] / "docs" / "model-export.md").read_text()
    block = re.search(r"```python\n(.*?)```", page, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(block, namespace)
    assert [p.name for p in namespace["files"]] == ["cart.h", "cart.c"]
    assert (
        "double cart_distance(const double q[4], const double p[2]"
        in (tmp_path / "out" / "cart" / "cart.h").read_text()
    )
