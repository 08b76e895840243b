"""hybridkit-snake's conventions: a scenario name that is neither a file nor bundled is
refused with the bundled names; -q prints nothing but errors, -v says which backend runs;
a command whose extra is missing names the extra."""

from __future__ import annotations

import subprocess
import sys

import pytest
from hybridkit_snake.arguments import bundled_names
from hybridkit_snake.cli import main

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


def test_a_compile_is_announced_as_compiling_and_its_time_said(tmp_path, capsys, monkeypatch):
    """A warm-up that outlasts a second (numba compiling) is announced as compiling,
    and its time said once it is done; the simulation's progress starts after it."""
    import threading

    import hybridkit.backend

    loaded = hybridkit.backend.compiled_prediction.warm_up
    announced = threading.Event()
    real_timer = threading.Timer

    def quick_timer(after, function):
        def announce():
            function()
            announced.set()

        return real_timer(0.0, announce)  # a compile's first second, without the wait

    def compiling(system):
        assert announced.wait(60.0)  # held until the notice was printed: no race
        loaded(system)

    monkeypatch.setattr(hybridkit.backend.threading, "Timer", quick_timer)
    monkeypatch.setattr(hybridkit.backend.compiled_prediction, "warm_up", compiling)
    arguments = ["simulate", "paper", "--strategy", "fixed", "--duration", "0.5"]
    assert main([*arguments, "--out", str(tmp_path / "out")]) == 0
    error = capsys.readouterr().err
    notice = "hybridkit-snake: compiling kernels for this robot (once; later runs load them)"
    assert notice in error
    assert "hybridkit-snake: kernels compiled in " in error
    assert error.index(notice) < error.index("kernels compiled in")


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
