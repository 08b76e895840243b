"""Eq. (1) derivation and compilation, against independent references."""

from __future__ import annotations

import hashlib
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from models import axle_normals, axle_points, memory_cache, trailer_train

from hybridkit import CompilationCache, KinematicModel, compile_scalar_function
from hybridkit.errors import CacheIntegrityWarning, ModelDefinitionError
from hybridkit.symbolic import compiled_model
from hybridkit.symbolic.cache import cache_key

angles = st.floats(-np.pi, np.pi, allow_nan=False)
configurations = st.lists(angles, min_size=7, max_size=7).map(np.array)


def reference_functions():
    """sympy.lambdify of the declared points and directions: independent of our codegen."""
    model = trailer_train()
    points = [sp.lambdify([model.q], sp.Matrix(p), "numpy") for p in axle_points(model)]
    normals = [sp.lambdify([model.q], sp.Matrix(n), "numpy") for n in axle_normals(model)]
    return points, normals


POINTS, NORMALS = reference_functions()


def sideways_speeds(q: np.ndarray, q_rate: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """n(q) . dp/dt for each axle, dp/dt by central finite differences of p(q).

    The constraints are linear in q', so q' is scaled to unit length first: the finite
    difference error then does not grow with the speed.
    """
    q_rate = q_rate / np.linalg.norm(q_rate)
    return np.array(
        [
            float(np.ravel(n(q)) @ np.ravel((p(q + h * q_rate) - p(q - h * q_rate)) / (2 * h)))
            for p, n in zip(POINTS, NORMALS, strict=True)
        ]
    )


@settings(max_examples=60, deadline=None)
@given(
    configurations,
    st.lists(st.floats(-1, 1), min_size=4, max_size=4)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 1e-3),
)
def test_square_mode_solution_has_no_sideways_speed(train_model, q, phi_rate):
    A, B = train_model.constraint_matrices(q)
    for dropped in range(4):
        rows = [r for r in range(4) if r != dropped]
        if abs(np.linalg.det(A[rows])) < 1e-3:
            continue
        w_rate = np.linalg.solve(A[rows], B[rows] @ phi_rate)
        speeds = sideways_speeds(q, np.concatenate([w_rate, phi_rate]))
        assert np.all(np.abs(speeds[rows]) <= 1e-7)


@settings(max_examples=60, deadline=None)
@given(
    configurations,
    st.lists(st.floats(-1, 1), min_size=3, max_size=3)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 1e-3),
)
def test_all_rows_consistent_solution_has_no_sideways_speed(train_model, q, w_rate):
    A, B = train_model.constraint_matrices(q)
    if abs(np.linalg.det(B)) < 1e-4:
        return
    phi_rate = np.linalg.solve(B, A @ w_rate)
    speeds = sideways_speeds(q, np.concatenate([w_rate, phi_rate]))
    assert np.max(np.abs(speeds)) <= 1e-7


def test_compiled_matrices_equal_lambdified_derivation(train_model):
    declaration = trailer_train()
    derived = declaration.derive()
    A_ref = sp.lambdify([declaration.q], derived.A, "numpy")
    B_ref = sp.lambdify([declaration.q], derived.B, "numpy")
    cog_ref = sp.lambdify([declaration.q], sp.Matrix(declaration.center_of_gravity()), "numpy")
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 7)
        A, B = train_model.constraint_matrices(q)
        np.testing.assert_allclose(A, A_ref(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(B, B_ref(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(
            train_model.center_of_gravity(q), np.ravel(cog_ref(q)), atol=1e-14
        )


def test_center_of_gravity_is_mass_weighted_mean(train_model):
    from models import MASSES

    declaration = trailer_train()
    q = np.array([0.3, -0.2, 0.5, 0.4, -0.3, 0.2, 0.1])
    bodies = [
        np.array(
            [
                float(sp.sympify(c).subs(dict(zip(declaration.q, q, strict=True))))
                for c in b.center_of_gravity
            ]
        )
        for b in declaration.bodies
    ]
    expected = sum(m * p for m, p in zip(MASSES, bodies, strict=True)) / sum(MASSES)
    np.testing.assert_allclose(train_model.center_of_gravity(q), expected, atol=1e-14)


def test_constraint_derivative_matches_finite_differences(train_model):
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 7)
        _, _, dA = train_model.constraint_matrices_with_derivative(q)
        for k in range(7):
            step = np.zeros(7)
            step[k] = h
            reference = (
                train_model.constraint_matrices(q + step)[0]
                - train_model.constraint_matrices(q - step)[0]
            ) / (2 * h)
            np.testing.assert_allclose(dA[:, :, k], reference, atol=1e-8)


def test_batch_functions_equal_scalar_ones(train_model):
    rng = np.random.default_rng(3)
    qs = rng.uniform(-np.pi, np.pi, (7, 5))
    A_batch, B_batch = train_model.constraint_matrices_batch(qs)
    for i in range(5):
        A, B = train_model.constraint_matrices(qs[:, i])
        np.testing.assert_array_equal(A_batch[i], A)
        np.testing.assert_array_equal(B_batch[i], B)


def test_generated_code_reproduces_every_double():
    x, y = sp.symbols("x y")
    model = KinematicModel("floats", w=[x, y], phi=[sp.Symbol("a")])
    awkward = 0.1 + 0.2  # 0.30000000000000004: 15 digits would round it to 0.3
    model.add_pfaffian_constraint("r", [awkward, 1, 1])
    compiled = model.compile(memory_cache())
    A, _ = compiled.constraint_matrices(np.zeros(3))
    assert A[0, 0] == awkward


def test_compiled_model_pickles(train_model):
    copy = pickle.loads(pickle.dumps(train_model))
    q = np.linspace(-1, 1, 7)
    np.testing.assert_array_equal(
        copy.constraint_matrices(q)[0], train_model.constraint_matrices(q)[0]
    )
    assert copy.constraint_names == ("axle_1", "axle_2", "axle_3", "axle_4")


def test_disk_cache_is_written_and_reused(tmp_path, monkeypatch):
    cache = CompilationCache(tmp_path)
    first = trailer_train().compile(cache)
    files = list(tmp_path.glob("*.py"))
    assert [f.stem for f in files] == [first.key]

    def refuse(model):
        raise AssertionError("derived again despite the cache")

    monkeypatch.setattr(compiled_model, "generate_model_source", refuse)
    second = trailer_train().compile(CompilationCache(tmp_path))  # fresh memory, same disk
    assert second.source == first.source


def test_damaged_cache_file_is_regenerated(tmp_path):
    model = trailer_train()
    key = cache_key(model.declaration_text())
    (tmp_path / f"{key}.py").write_text("def broken(:\n")
    with pytest.warns(CacheIntegrityWarning, match=f"{key}.py: its content does not match"):
        compiled = model.compile(CompilationCache(tmp_path))
    assert "def matrices" in (tmp_path / f"{key}.py").read_text()
    assert compiled.n_constraints == 4


def test_a_known_recipe_skips_building_the_declaration(tmp_path):
    from hybridkit import compile_recipe, compile_scalar_recipe, source_hash

    builds: list[str] = []

    def build_model():
        builds.append("model")
        return trailer_train()

    recipe = f"trailer train {source_hash(trailer_train)}"
    first = compile_recipe(recipe, build_model, CompilationCache(tmp_path))
    again = compile_recipe(recipe, build_model, CompilationCache(tmp_path))  # fresh memory
    assert builds == ["model"]
    assert again.key == first.key == cache_key(trailer_train().declaration_text())
    q = np.linspace(0.1, 0.7, 7)
    np.testing.assert_array_equal(again.constraint_matrices(q)[0], first.constraint_matrices(q)[0])
    compile_recipe(recipe + " edited", build_model, CompilationCache(tmp_path))
    assert builds == ["model", "model"]
    # a recipe whose module was deleted is rebuilt, not trusted
    (tmp_path / f"{first.key}.py").unlink()
    compile_recipe(recipe, build_model, CompilationCache(tmp_path))
    assert builds == ["model"] * 3

    x, y = sp.symbols("x y")

    def build_function():
        builds.append("function")
        return x**2 * y, (x, y), ()

    made = compile_scalar_recipe("square", "square", build_function, CompilationCache(tmp_path))
    loaded = compile_scalar_recipe("square", "square", build_function, CompilationCache(tmp_path))
    assert builds.count("function") == 1
    assert loaded.value_and_gradient(np.array([3.0, 2.0]), np.array([]))[1].tolist() == [12.0, 9.0]
    assert (loaded.n_q, loaded.n_parameters, loaded.key) == (2, 0, made.key)
    (tmp_path / f"recipe-{cache_key(recipe)}.json").write_text("{not json")
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compile_recipe(recipe, build_model, CompilationCache(tmp_path))
        compile_scalar_recipe("square", "square", build_function, CompilationCache(tmp_path))
    assert [str(w.message).split(": ", 1)[1] for w in caught] == [
        "it is not a recipe record with a matching checksum; regenerating it"
    ]
    assert caught[0].category is CacheIntegrityWarning
    assert len(builds) == 5  # the damaged record was rebuilt, the other one reused


def test_cache_key_changes_with_the_model():
    a = trailer_train()
    b = trailer_train()
    b.add_point("extra", (b.w[0], b.w[1]))
    assert cache_key(a.declaration_text()) == cache_key(trailer_train().declaration_text())
    assert cache_key(a.declaration_text()) != cache_key(b.declaration_text())


def test_scalar_function_gradient_matches_finite_differences():
    x, y, t = sp.symbols("x y t")
    ox = sp.Symbol("o_x")
    expression = 1 / sp.sqrt((x + sp.cos(t) - ox) ** 2 + (y - 2) ** 2) + sp.sin(t) * x
    function = compile_scalar_function("f", expression, (x, y, t), (ox,), memory_cache())
    reference = sp.lambdify([(x, y, t), (ox,)], expression)
    q, p = np.array([0.3, -0.4, 0.7]), np.array([1.5])
    value, gradient = function.value_and_gradient(q, p)
    assert value == pytest.approx(reference(q, p), abs=1e-14)
    h = 1e-6
    for k in range(3):
        step = np.eye(3)[k] * h
        assert gradient[k] == pytest.approx(
            (reference(q + step, p) - reference(q - step, p)) / (2 * h), abs=1e-8
        )
    values, gradients = function.value_and_gradient_batch(
        np.tile(q[:, None], (1, 3)), np.tile(p[:, None], (1, 3))
    )
    np.testing.assert_allclose(values, value, rtol=1e-15)
    np.testing.assert_allclose(gradients, np.tile(gradient, (3, 1)), rtol=1e-15)
    assert pickle.loads(pickle.dumps(function)).value(q, p) == value


def test_kernel_prints_half_integer_powers_through_square_roots():
    # numba compiles x**(-3/2) to libm's pow; the kernel flavour prints 1/(x*sqrt(x)),
    # which must still be the expression's value and gradient
    x, y = sp.symbols("x y")
    ox = sp.Symbol("o_x")
    squared = (x - ox) ** 2 + y**2
    expression = (
        1 / sp.sqrt(squared) + squared ** sp.Rational(5, 2) + x * (1 + y**2) ** sp.Rational(-5, 2)
    )
    function = compile_scalar_function("f", expression, (x, y), (ox,), memory_cache())
    source = function.kernel_source
    assert "**(" not in source.replace("**(-1)", "")  # no fractional power is left to pow
    scope: dict[str, object] = {}
    exec(compile("import math\nimport numpy\n" + source, "<kernel>", "exec"), scope)
    kernel = scope["value_and_gradient_kernel"]
    q, p = np.array([0.3, -0.4]), np.array([1.5])
    gradient, trig = np.zeros(2), np.zeros(2 * len(function.trig_arguments))
    scope["trig_table_kernel"](q, p, trig)
    value = kernel(q, p, trig, gradient)
    reference = sp.lambdify([(x, y), (ox,)], expression)
    derivative = sp.lambdify([(x, y), (ox,)], [sp.diff(expression, s) for s in (x, y)])
    assert value == pytest.approx(reference(q, p), rel=1e-14)
    np.testing.assert_allclose(gradient, derivative(q, p), rtol=1e-13)


def test_scalar_function_with_stray_symbol_is_refused():
    x, stray = sp.symbols("x stray")
    with pytest.raises(
        ModelDefinitionError, match=r"uses \['stray'\], which are neither coordinates"
    ):
        compile_scalar_function("f", x * stray, (x,), (), memory_cache())


def test_validation_reports_every_problem_at_once():
    x, y, a, z = sp.symbols("x y a z")
    model = KinematicModel("bad", w=[x, y], phi=[a])
    model.add_pfaffian_constraint("r", [1, 0])  # too short
    model.add_pfaffian_constraint("r", [0, 0, 0])  # duplicate name, all zero
    model.add_no_slip_constraint("s", (x, z), (1, 0, 0))  # stray symbol, mismatched sizes
    model.add_body("b", (x, z), mass=-1.0)
    with pytest.raises(ModelDefinitionError) as raised:
        model.validate()
    text = str(raised.value)
    assert "has 2 coefficients, expected 3" in text
    assert "point has 2 components but direction has 3" in text
    assert "constraint name 'r' is used more than once" in text
    assert "has all coefficients zero" in text
    assert "mass -1.0, expected > 0" in text
    assert "body 'b' uses ['z'], not coordinates of q" in text
    assert len(raised.value.problems) >= 5


def _chain(direction_scale: float, length: float):
    """Three trailers on a wheelless tractor, every no-slip direction scaled alike."""
    x, y, th = sp.symbols("x y theta")
    angles = sp.symbols("a_1:4")
    model = KinematicModel(f"chain-{direction_scale}-{length}", w=[x, y, th], phi=angles)
    hitch, heading = sp.Matrix([x, y]), th
    for i, angle in enumerate(angles):
        heading = heading + angle
        axle = hitch - length * sp.Matrix([sp.cos(heading), sp.sin(heading)])
        normal = [direction_scale * -sp.sin(heading), direction_scale * sp.cos(heading)]
        model.add_no_slip_constraint(f"axle_{i}", list(axle), normal)
        hitch = axle
    return model.compile(CompilationCache(None))


def test_det_scales_as_documented_in_modelling_md():
    # docs/modelling.md: n -> s n scales det(A~^T A~) by s^(2 n_w); lengths -> L * lengths
    # scale it by L^2 (only the heading column of A carries a length)
    from hybridkit import ModeSpace, evaluate_mode

    q = np.array([0.0, 0.0, 0.3, 0.4, -0.5, 0.6])
    mode = ModeSpace(3).mode(1)
    base = evaluate_mode(_chain(1.0, 0.2), q, mode).det
    assert base > 0.01
    assert evaluate_mode(_chain(2.0, 0.2), q, mode).det == pytest.approx(2.0**6 * base, rel=1e-12)
    assert evaluate_mode(_chain(1.0, 0.4), q, mode).det == pytest.approx(2.0**2 * base, rel=1e-12)


def test_symengine_derivatives_are_sympys():
    """hybridkit.symbolic.differentiation hands diff to symengine; the values must be
    sympy's, for the functions declarations use (and sympy's own when it is missing)."""
    import builtins

    import sympy as sp

    from hybridkit.symbolic import differentiation

    x, y, z = sp.symbols("x y z", real=True)
    expressions = [
        sp.sin(x + y) * sp.cos(2 * z) - 0.176 * sp.sin(x),
        1 / sp.sqrt((x - 0.3) ** 2 + (y + sp.cos(z)) ** 2),
        sp.Abs(x - y) + sp.atan2(y, x) + sp.exp(-z) * sp.Rational(1, 3),
        sp.Integer(4),
    ]
    found = differentiation.jacobian(expressions, (x, y, z))
    point = {x: 0.41, y: -0.73, z: 1.9}
    for expression, row in zip(expressions, found, strict=True):
        for symbol, derivative in zip((x, y, z), row, strict=True):
            assert derivative.free_symbols <= {x, y, z}  # the same symbols, assumptions kept
            expected = float(sp.diff(expression, symbol).evalf(subs=point))
            assert float(sp.sympify(derivative).evalf(subs=point)) == pytest.approx(
                expected, rel=1e-12, abs=1e-15
            )
    assert differentiation.differentiator().startswith("symengine ")
    real_import = builtins.__import__

    def without_symengine(name, *arguments, **keywords):
        if name == "symengine":
            raise ImportError("symengine hidden by the test")
        return real_import(name, *arguments, **keywords)

    builtins.__import__ = without_symengine
    try:
        assert differentiation.differentiator() == "sympy"
        plain = differentiation.jacobian(expressions[:1], (x, y, z))
    finally:
        builtins.__import__ = real_import
    assert plain == [[sp.diff(expressions[0], s) for s in (x, y, z)]]


HASH_SEED_PROBE = """
import hashlib, sys
sys.path.insert(0, sys.argv[1])
from models import trailer_train
from hybridkit import CompilationCache
model = trailer_train(collision_radius=0.04).compile(CompilationCache(None))
print(model.key, hashlib.sha256(model.source.encode()).hexdigest())
"""


def test_the_cache_key_and_the_generated_source_do_not_depend_on_the_hash_seed():
    """Sums are printed in sympy's own order of their arguments (``order="none"``), in
    the code and in the declaration text the cache key hashes: that order must be
    sympy's canonical one, not a set's. Two processes with other hash seeds derive the
    same module under the same key, and this process's is the same too."""
    tests = str(Path(__file__).parent)
    found = set()
    for seed in ("1", "2"):
        environment = {**os.environ, "PYTHONHASHSEED": seed}
        command = [sys.executable, "-c", HASH_SEED_PROBE, tests]
        result = subprocess.run(command, env=environment, capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        found.add(tuple(result.stdout.split()))
    model = trailer_train(collision_radius=0.04).compile(memory_cache())
    digest = hashlib.sha256(model.source.encode()).hexdigest()
    assert found == {(model.key, digest)}
