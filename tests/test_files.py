"""Damaged caches and files are caught by name; bad inputs at the library's edges refused."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from models import TRAIN_START, trailer_train, train_space, train_system

from hybridkit import (
    CompilationCache,
    DeterminantGuard,
    FixedScheduler,
    KinematicModel,
    PredictionSettings,
    SimulationResult,
    SimulationSettings,
    compile_recipe,
    read_csv,
    simulate,
    write_csv,
)
from hybridkit.errors import (
    CacheIntegrityWarning,
    ModelDefinitionError,
    ParameterError,
    ResultFormatError,
    RunInterrupted,
)
from hybridkit.symbolic.cache import cache_key


def cached_file(directory: Path) -> Path:
    (path,) = [p for p in directory.iterdir() if p.suffix == ".py"]
    return path


@pytest.mark.parametrize(
    "damage",
    [
        lambda text: "",
        lambda text: "\x00\x01garbage that is not python",
        lambda text: text.replace("0.12", "0.13", 1),  # an edited constant: valid, wrong
        lambda text: text.split("\n", 1)[1],  # the checksum line removed
        lambda text: text[: len(text) // 2],  # truncated
    ],
    ids=["empty", "garbage", "edited-constant", "no-checksum", "truncated"],
)
def test_a_damaged_cached_module_is_regenerated_with_one_warning(tmp_path, damage):
    fresh = trailer_train().compile(CompilationCache(tmp_path))
    path = cached_file(tmp_path)
    path.write_text(damage(path.read_text()))
    with pytest.warns(CacheIntegrityWarning, match=f"cache file {path}") as warned:
        again = trailer_train().compile(CompilationCache(tmp_path))
    assert len(warned) == 1
    q = np.array(TRAIN_START) + 0.1
    np.testing.assert_array_equal(again.constraint_matrices(q)[0], fresh.constraint_matrices(q)[0])
    # regenerated on disk: a third process reads it silently
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheIntegrityWarning)
        trailer_train().compile(CompilationCache(tmp_path))


def test_a_valid_module_of_another_model_under_this_key_is_refused(tmp_path):
    x, y, th, a = sp.symbols("x y theta a")
    other = KinematicModel("cart", w=[x, y, th], phi=[a])
    axle = (x - 0.2 * sp.cos(th + a), y - 0.2 * sp.sin(th + a))
    other.add_no_slip_constraint("axle", axle, (-sp.sin(th + a), sp.cos(th + a)))
    other.compile(CompilationCache(tmp_path))
    foreign = cached_file(tmp_path).read_text()
    train = trailer_train()
    (tmp_path / f"{cache_key(train.declaration_text())}.py").write_text(foreign)
    with pytest.warns(CacheIntegrityWarning, match="does not match its checksum"):
        compiled = train.compile(CompilationCache(tmp_path))
    assert compiled.n_constraints == 4


def test_an_edited_recipe_is_refused(tmp_path):
    compile_recipe("train recipe", trailer_train, CompilationCache(tmp_path))
    (recipe,) = tmp_path.glob("recipe-*.json")
    recipe.write_text(recipe.read_text().replace('"key": "', '"key": "0'))
    with pytest.warns(CacheIntegrityWarning, match="not a recipe record with a matching"):
        compiled = compile_recipe("train recipe", trailer_train, CompilationCache(tmp_path))
    assert compiled.n_constraints == 4


@pytest.fixture
def saved(train_model, tmp_path):
    system = train_system(train_model, flow_guards=[DeterminantGuard(0.01)])
    mode = train_space().mode(1)
    result = simulate(
        system, FixedScheduler(mode), TRAIN_START, mode, SimulationSettings(2, 0.1, 1)
    )
    result.save_csv(tmp_path / "run.csv")
    result.save_npz(tmp_path / "run.npz")
    return result, tmp_path


def test_a_csv_result_truncated_on_a_row_boundary_is_refused(saved):
    _, folder = saved
    path = folder / "run.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-5]))
    with pytest.raises(ResultFormatError, match=f"{path} is damaged: .*16 data rows, 21 written"):
        SimulationResult.load_csv(path)


def test_an_edited_csv_result_is_refused(saved):
    _, folder = saved
    path = folder / "run.csv"
    path.write_text(path.read_text().replace("n_w=3", "n_w=4", 1))
    with pytest.raises(ResultFormatError, match="does not match its integrity line"):
        SimulationResult.load_csv(path)
    decisions = folder / "run.decisions.csv"
    text = decisions.read_text()
    decisions.write_text(text[:-1] + "7\n")  # one character of the last row edited
    with pytest.raises(ResultFormatError, match=r"run\.decisions\.csv is damaged"):
        read_csv(decisions)


def test_a_csv_without_its_integrity_line_is_not_a_result(saved):
    _, folder = saved
    path = folder / "run.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + "".join(lines[2:]))
    with pytest.raises(ResultFormatError, match="has no integrity line"):
        SimulationResult.load_csv(path)


def test_a_truncated_or_inconsistent_archive_is_refused(saved):
    result, folder = saved
    path = folder / "run.npz"
    data = path.read_bytes()
    (folder / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultFormatError, match=r"cannot read result archive .*cut\.npz"):
        SimulationResult.load_npz(folder / "cut.npz")
    # rewrite the archive with q cut to 5 rows, the header untouched
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    arrays = {name[:-4]: np.load(path)[name[:-4]] for name in members}
    arrays["q"] = arrays["q"][:5]
    np.savez(folder / "short.npz", **arrays)
    with pytest.raises(ResultFormatError, match=r"21 times but arrays q \(5, 7\) disagree"):
        SimulationResult.load_npz(folder / "short.npz")
    arrays["q"] = result.q + 1e-9
    np.savez(folder / "edited.npz", **arrays)
    with pytest.raises(ResultFormatError, match="do not match their digest"):
        SimulationResult.load_npz(folder / "edited.npz")


def test_files_that_are_not_utf8_are_refused_by_name(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes("# caf\xe9\nt\n1\n".encode("latin-1"))
    with pytest.raises(ResultFormatError, match=r"latin1.csv is not a UTF-8 text table \(byte 5"):
        read_csv(path)


def test_row_numbers_in_errors_are_line_numbers(tmp_path):
    path = tmp_path / "table.csv"
    write_csv(path, {"a": [1, 2, 3], "b": [4, 5, 6]}, comment="note")
    lines = path.read_text().splitlines()
    assert lines[0] == "# note"
    lines[3] = "2,5,7"  # line 4 of the file: its third line of data... the second row
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ResultFormatError, match=r"table\.csv: line 4 has 3 fields, expected 2"):
        read_csv(path)


@pytest.mark.parametrize(
    ("names", "problem"),
    [
        (("x", "y", "mode"), "coordinate 'mode' is a result column name"),
        (("t", "y", "theta"), "coordinate 't' is a result column name"),
        (("x", "det", "theta"), "coordinate 'det' is a result column name"),
        (("x", "y", "u_1"), "coordinate 'u_1' is a result column name"),
    ],
)
def test_coordinates_may_not_take_result_column_names(names, problem):
    w = sp.symbols(names)
    a = sp.Symbol("a")
    model = KinematicModel("named", w=w, phi=[a])
    model.add_pfaffian_constraint("row", [1, 0, 0, 1])
    with pytest.raises(ModelDefinitionError, match=problem):
        model.validate()


def test_two_coordinates_with_one_name_are_refused():
    x, x_real = sp.Symbol("x"), sp.Symbol("x", real=True)  # distinct symbols, one name
    model = KinematicModel("twins", w=[x, x_real, sp.Symbol("theta")], phi=[sp.Symbol("a")])
    model.add_pfaffian_constraint("row", [1, 0, 0, 1])
    with pytest.raises(ModelDefinitionError, match="two coordinates are named 'x'"):
        model.validate()


def test_infinite_coefficients_are_refused():
    x, y, th, a = sp.symbols("x y theta a")
    model = KinematicModel("broken", w=[x, y, th], phi=[a])
    model.add_pfaffian_constraint("row", [sp.Integer(1) / 0, 0, 0, 1])
    with pytest.raises(ModelDefinitionError, match=r"'row' has non-finite coefficients \['zoo'\]"):
        model.compile(CompilationCache(None))


def test_settings_that_cannot_finish_or_would_truncate_are_refused():
    with pytest.raises(ParameterError, match=r"makes 2e\+09 samples; expected at most 10000000"):
        SimulationSettings(2.0, 1e-9, 1.0)
    with pytest.raises(ParameterError, match=r"takes 1e\+12 steps; expected at most 100000"):
        PredictionSettings(horizon=1e12, step=1.0)
    with pytest.raises(ParameterError, match=r"step = 3\.0 s is longer than horizon = 2\.0 s"):
        PredictionSettings(2.0, 3.0)
    with pytest.raises(ParameterError, match="c_s must be > 0, got -1"):
        DeterminantGuard(-1)


def test_a_run_ends_with_a_sample_at_its_duration(train_model):
    settings = SimulationSettings(2.0, 0.3, 1.0)
    assert settings.sample_times.tolist() == pytest.approx([0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.0])
    system = train_system(train_model)
    mode = train_space().mode(1)
    result = simulate(system, FixedScheduler(mode), TRAIN_START, mode, settings)
    assert result.times[-1] == 2.0


class InterruptingScheduler(FixedScheduler):
    """Ctrl-C at the third switching instant."""

    def decide(self, system, context, rng):
        if context.step == 2:
            raise KeyboardInterrupt
        return super().decide(system, context, rng)


def test_ctrl_c_in_a_simulation_keeps_every_finished_interval(train_model):
    system = train_system(train_model)
    mode = train_space().mode(1)
    with pytest.raises(RunInterrupted) as raised:
        simulate(
            system, InterruptingScheduler(mode), TRAIN_START, mode, SimulationSettings(5, 0.1, 1)
        )
    assert isinstance(raised.value, KeyboardInterrupt)
    result = raised.value.result
    assert result.times.size == 20  # intervals [0, 1) and [1, 2)
    assert result.stopped_by == "interrupted by Ctrl-C at t = 1.9 s"
    assert len(result.decisions) == 2


def test_to_pandas_is_the_sample_table_and_pandas_reads_the_csv(saved):
    """``SimulationResult.to_pandas()`` holds every sample column; ``pandas.read_csv`` with
    ``comment="#"`` reads the file ``save_csv`` writes to the same values."""
    import pandas

    result, folder = saved
    frame = result.to_pandas()
    assert list(frame.columns) == list(result.sample_columns())
    for name, values in result.sample_columns().items():
        np.testing.assert_array_equal(frame[name].to_numpy(), values)
    read = pandas.read_csv(folder / "run.csv", comment="#")
    assert list(read.columns) == list(frame.columns)
    np.testing.assert_array_equal(read["t"].to_numpy(), result.times)
