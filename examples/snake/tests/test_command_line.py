"""hybridkit-snake's conventions: a scenario name that is neither a file nor bundled is
refused with the bundled names; -q prints nothing but errors, -v says which backend runs;
a command whose extra is missing names the extra."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hybridkit_snake.arguments import bundled_names
from hybridkit_snake.cli import main

from hybridkit import SimulationResult
from hybridkit.errors import MissingDependencyError
from hybridkit.validation import require_module


def test_a_wrong_scenario_name_lists_the_bundled_ones(tmp_path, capsys):
    assert main(["simulate", "papr", "--out", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "hybridkit-snake: error: papr: no such file, nor a bundled one; bundled: " in error
    assert ", ".join(bundled_names()) in error
    assert {"paper", "paper-original", "paper-lagging", "long-10"} <= set(bundled_names())


def test_quiet_prints_nothing_and_verbose_names_the_backend(tmp_path, capsys):
    arguments = ["simulate", "paper", "--strategy", "fixed", "--duration", "0.5"]
    assert main(["-q", *arguments, "--out", str(tmp_path / "quiet")]) == 0
    quiet = capsys.readouterr()
    assert quiet.out == ""
    assert quiet.err == ""
    assert (tmp_path / "quiet" / "summary.json").is_file()
    assert main(["-v", *arguments, "--out", str(tmp_path / "loud")]) == 0
    loud = capsys.readouterr()
    assert "fixed: backend numba (compiled; backend = 'auto')" in loud.err
    assert loud.out.startswith("fixed: no collision")


def test_backend_numpy_compiles_nothing_and_takes_the_compiled_runs_decisions(
    tmp_path, capsys, monkeypatch
):
    """``--backend numpy`` on an empty cache: no kernel module is written, nothing says
    it compiles, and the run takes the decisions the compiled one takes (the same modes
    at every sample, the same states to 1e-8)."""
    arguments = ["simulate", "paper", "--duration", "26.5"]  # switches at 24 and 26 s
    assert main(["-v", *arguments, "--out", str(tmp_path / "auto")]) == 0
    assert "optimal: backend numba (compiled; backend = 'auto')" in capsys.readouterr().err
    monkeypatch.setenv("HYBRIDKIT_CACHE_DIR", str(tmp_path / "empty"))
    assert main(["-v", *arguments, "--backend", "numpy", "--out", str(tmp_path / "numpy")]) == 0
    error = capsys.readouterr().err
    assert "optimal: backend numpy (backend = 'numpy'): the system's backend is numpy" in error
    assert "compiling" not in error
    assert not (tmp_path / "empty" / "kernels").exists()
    assert any((tmp_path / "empty").glob("*.py"))  # the model was derived there
    compiled, reference = (
        SimulationResult.load_csv(tmp_path / name / "trajectory.csv") for name in ("auto", "numpy")
    )
    summaries = [json.loads((tmp_path / n / "summary.json").read_text()) for n in ("auto", "numpy")]
    assert summaries[0]["switches"] == summaries[1]["switches"] == 2
    assert summaries[0]["modes_used"] == summaries[1]["modes_used"]
    np.testing.assert_array_equal(reference.modes, compiled.modes)
    assert np.unique(reference.modes).size > 1  # a switch was decided
    np.testing.assert_allclose(reference.q, compiled.q, atol=1e-8)


class StillCompiling:
    """A background compile that ends when the command waits for it (12 s in)."""

    error = None
    finished_after_s = None
    waited = False
    cancelled = False

    def done(self):
        return self.finished_after_s is not None

    def wait(self, timeout=None):
        self.waited, self.finished_after_s = True, 12.0
        return True

    def cancel(self):
        self.cancelled = not self.done()


def test_a_first_run_simulates_while_its_kernels_compile_and_says_so(tmp_path, capsys, monkeypatch):
    """On an empty cache the command line says its kernels compile in the background,
    simulates meanwhile (on numpy), writes its outputs and summary, then waits for the
    compile for later runs' sake, saying so, and says how long it took."""
    import hybridkit.running.command_line_kernels as command_line_kernels

    compiling = StillCompiling()
    asked = []

    def background(systems):
        asked.extend(systems)
        return compiling

    monkeypatch.setattr(command_line_kernels, "compile_in_background", background)
    arguments = ["simulate", "paper", "--strategy", "fixed", "--duration", "0.5"]
    assert main([*arguments, "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    started = "compiling kernels for this robot in the background (once; later runs load them)"
    waiting = "finishing the kernels' compile for later runs (Ctrl-C skips it"
    error = captured.err
    assert error.index(started) < error.index(waiting) < error.index("kernels compiled in 12 s")
    folder = os.environ["HYBRIDKIT_CACHE_DIR"]  # where they went, and how to look at it
    assert f"in the background, into {folder} (hybridkit cache info: what it holds)" in error
    assert captured.out.startswith("fixed: no collision")  # the summary, before the wait
    assert (tmp_path / "out" / "summary.json").is_file()
    assert compiling.waited
    assert not compiling.cancelled
    assert [system.model.name for system in asked] == ["snake-6"]


def test_a_first_run_interrupted_stops_its_compile(tmp_path, capsys, monkeypatch):
    """Ctrl-C while the command waits for the compile skips it (the compile stops)."""
    import hybridkit.running.command_line_kernels as command_line_kernels

    class Interrupted(StillCompiling):
        def wait(self, timeout=None):
            raise KeyboardInterrupt

    compiling = Interrupted()
    monkeypatch.setattr(command_line_kernels, "compile_in_background", lambda systems: compiling)
    arguments = ["simulate", "paper", "--strategy", "fixed", "--duration", "0.5"]
    assert main([*arguments, "--out", str(tmp_path / "out")]) == 0
    assert "kernel compile skipped" in capsys.readouterr().err
    assert compiling.cancelled


def test_a_missing_extra_is_named():
    with pytest.raises(MissingDependencyError, match=r"pip install 'hybridkit-snake\[sweep\]'"):
        require_module("no_such_package_here", "hybridkit-snake[sweep]", "a sweep")


def test_the_servo_bus_without_dynamixel_sdk_names_the_hardware_extra(tmp_path):
    """dynamixel-sdk hidden from the interpreter: `emulate` says what to install."""
    script = (
        "import sys; sys.modules['dynamixel_sdk'] = None\n"
        "from hybridkit_snake.hardware.servo_bus import _sdk\n"
        "try:\n    _sdk()\nexcept Exception as error:\n    print(type(error).__name__, error)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120
    )
    assert "HardwareError" in done.stdout
    assert "pip install 'hybridkit-snake[hardware]'" in done.stdout
