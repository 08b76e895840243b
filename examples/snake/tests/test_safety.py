"""Issue 10: the robot always stops, nothing gathered is lost, bad requests are refused
before anything runs. Hardware cases run on the emulated bus; signals go to a real child."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hybridkit_snake import build_experiment, load_scenario, parse_scenario
from hybridkit_snake.cli import bundled_scenario, main
from hybridkit_snake.hardware import FaultPlan, ServoBus, ServoBusEmulator
from hybridkit_snake.hardware.cli import _initial_positions
from hybridkit_snake.hardware.mx64 import MX64_PROTOCOL_1
from mcap.reader import make_reader
from polling import wait_while_working

from hybridkit import CompilationCache, SimulationResult
from hybridkit.errors import ConfigurationError, ParameterError
from hybridkit.records.mcap_log import SAMPLE_TOPICS, TRUNCATED

PAPER = bundled_scenario("paper")


def start_emulator(scenario=PAPER, faults=None):
    experiment = build_experiment(load_scenario(scenario), CompilationCache(None))
    hardware = experiment.scenario.hardware_or_default
    emulator = ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, faults)
    for servo_id, steps in _initial_positions(experiment).items():
        emulator.servos[servo_id].position = float(steps)
        emulator.servos[servo_id].set("present_position", steps)
    emulator.start()
    return emulator


def torque(emulator):
    return {s.get("torque_enable") for s in emulator.servos.values()}


# -- hardware safety ------------------------------------------------------------------


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "soon"])
@pytest.mark.parametrize("command", ["hardware", "simulate"])
def test_a_duration_that_cannot_finish_is_refused(value, command, tmp_path, capsys):
    flag = "--dry-run" if command == "hardware" else "--animate"
    with pytest.raises(SystemExit) as raised:
        main([command, "paper", flag, "--duration", value, "--out", str(tmp_path / "out")])
    assert raised.value.code == 2
    error = capsys.readouterr().err
    assert f"--duration: expected a finite number of seconds > 0, got '{value}'" in error
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module", autouse=True)
def paper_kernels_in_the_cache():
    """Compile (or load) the paper scene's kernels into the tests' shared cache first, so
    that a hardware child loads them instead of compiling them itself: a cold compile
    outlasts the waits below on a busy machine, and which worker runs this file first
    is not fixed."""
    from hybridkit import warm_up

    warm_up(build_experiment(load_scenario(PAPER)).system)


def as_from_a_shell() -> None:
    """The stop signals' default actions in a child, as a shell starts a command: a test
    worker (pytest-xdist's) ignores SIGINT, and an ignored signal stays ignored across
    exec, so a child would not see an early Ctrl-C at all."""
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        signal.signal(getattr(signal, name), signal.SIG_DFL)


def patient_paper(folder: Path) -> Path:
    """The paper's scene with 30 attempts per servo read, not 3: a test's emulator shares
    the machine, and a loaded one answers late (the SDK counts a late reply as lost; 10
    attempts once ran out on a loaded machine, ending a run the test meant to kill); for
    tests whose ending is not a bus fault."""
    folder = folder / "scenario"
    folder.mkdir()
    path = folder / "patient-paper.toml"
    path.write_text(PAPER.read_text() + "\n[hardware]\nretries = 30\n")
    return path


def hardware_child(
    port: str,
    out: Path,
    stderr: int,
    environment: dict[str, str] | None = None,
    scenario: str = "paper",
) -> subprocess.Popen[str]:
    """``hybridkit-snake hardware SCENARIO`` for 60 s on ``port``, as its own process."""
    command = ["hardware", scenario, "--port", port, "--duration", "60", "--out", str(out)]
    return subprocess.Popen(
        [sys.executable, "-m", "hybridkit_snake.cli", *command],
        stderr=stderr,
        text=True,
        env=environment,
        preexec_fn=as_from_a_shell,
    )


def wait_for_the_loop(child: subprocess.Popen[str], emulator, instructions: int = 300) -> None:
    """Wait until ``child`` runs its loop (every servo's torque on and ``instructions``
    read); else kill it and fail with what it printed, so a hang says where it was."""
    waited = wait_while_working(
        lambda: torque(emulator) == {1} and emulator.instructions > instructions, child.pid
    )
    if waited == "held":
        return
    child.kill()
    _, error = child.communicate(timeout=30)
    pytest.fail(
        f"the hardware child {waited} before it reached its loop "
        f"(torque {torque(emulator)}, {emulator.instructions} instructions); "
        f"it printed:\n{error}"
    )


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_a_signal_to_the_hardware_process_ends_in_torque_off_and_outputs(name, tmp_path):
    emulator = start_emulator()
    out = tmp_path / "out"
    started_ns = time.time_ns()
    try:
        child = hardware_child(emulator.port, out, subprocess.PIPE)
        # running: every servo's torque on, and the loop reading them cycle after cycle
        wait_for_the_loop(child, emulator)
        child.send_signal(getattr(signal, name))
        _, error = child.communicate(timeout=20)
        assert torque(emulator) == {0}  # the torque off reached every servo on the bus
    finally:
        emulator.stop()
    assert child.returncode == 128 + getattr(signal, name), error  # stderr says why if not
    assert f"robot stopped: stopped by {name}" in error
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped_by"] == f"stopped by {name}"
    assert summary["torque_off_problems"] == []
    assert summary["cycles"] > 10
    rows = (out / "telemetry.csv").read_text().count("\n") - 3  # comment, integrity, header
    assert rows == summary["cycles"]
    log = SimulationResult.from_mcap(out / "run.mcap")  # written as the run went
    assert log.times.size == summary["cycles"]
    assert log.stopped_by == f"stopped by {name}"
    assert "cycle_s" in log.channels
    with (out / "run.mcap").open("rb") as stream:  # and mcap's own reader agrees
        reader = make_reader(stream)
        counts = Counter(channel.topic for _, channel, _ in reader.iter_messages())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        stamps = [
            (m.log_time, json.loads(m.data)["t"])
            for _, _, m in reader.iter_messages(topics=["/hybridkit/pose"])
        ]
    samples = {f"/hybridkit/{t}": summary["cycles"] for t in SAMPLE_TOPICS}
    assert {t: counts[t] for t in samples} == samples
    assert counts["/hybridkit/decisions"] == len(log.decisions)
    # Foxglove's view at most 20 times a second of the run's time (the loop runs faster)
    assert 0 < counts["/tf"] == counts["/hybridkit/head"] <= 20 * log.times[-1] + 1
    assert counts["/hybridkit/bodies"] >= 1
    # stamped with the wall clock: the run's t = 0 at metadata's origin, within the test
    origin = int(metadata["hybridkit.clock"]["origin_ns"])
    assert metadata["hybridkit.clock"]["clock"] == "wall"
    assert started_ns < origin < time.time_ns()
    assert all(stamp == origin + round(t * 1e9) for stamp, t in stamps)


def worker_of(child: subprocess.Popen[str]):
    """The ahead-of-time worker process of a hardware child (psutil)."""
    import psutil

    workers = [p for p in psutil.Process(child.pid).children() if "python" in p.name()]
    return workers[0] if workers else None


def open_paths(pid: int) -> set[str]:
    """Where each of a process's file descriptors leads."""
    folder = Path(f"/proc/{pid}/fd")
    paths = set()
    for fd in folder.iterdir():
        with contextlib.suppress(OSError):
            paths.add(os.readlink(fd))
    return paths


@pytest.mark.parametrize("delay", [0.0, 0.6, 1.5, "torque"])
@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_a_stop_signal_at_any_instant_ends_in_torque_off_and_its_status(name, delay, tmp_path):
    """From process start to the loop: during imports, building the scenario, forking the
    worker, homing, the run. Before the command's handlers exist (imports) the default
    action ends the process, with the same status, before any servo was touched."""
    emulator = start_emulator()
    out = tmp_path / "out"
    number = getattr(signal, name)
    try:
        child = hardware_child(emulator.port, out, subprocess.PIPE)
        if delay == "torque":
            wait_for_the_loop(child, emulator, 0)
        else:
            time.sleep(delay)
        touched = emulator.instructions > 0
        child.send_signal(number)
        _, error = child.communicate(timeout=120)
        assert torque(emulator) == {0}, error
    finally:
        emulator.stop()
    if child.returncode == -number:  # killed by the default action: still importing
        assert not touched
        assert not out.exists()
        return
    assert child.returncode == 128 + number, error
    reason = "stopped by Ctrl-C" if name == "SIGINT" else f"stopped by {name}"
    assert f"robot stopped: {reason}" in error
    assert json.loads((out / "summary.json").read_text())["stopped_by"] == reason


def test_the_worker_holds_no_servo_port_and_dies_with_a_killed_parent(tmp_path):
    emulator = start_emulator()
    try:
        child = hardware_child(emulator.port, tmp_path / "out", subprocess.DEVNULL)
        ready = lambda: torque(emulator) == {1} and emulator.instructions > 300  # noqa: E731
        assert wait_while_working(ready, child.pid) == "held"
        worker = worker_of(child)
        assert worker is not None
        assert emulator.port not in open_paths(worker.pid)  # forked before the port opened
        assert emulator.port in open_paths(child.pid)
        child.kill()
        child.wait(timeout=20)
        worker.wait(timeout=30)  # psutil.TimeoutExpired if it outlived its parent
    finally:
        emulator.stop()


def test_a_stop_while_the_worker_compiles_does_not_wait_for_the_compiler(tmp_path):
    """Ctrl-C while the ahead-of-time worker is still compiling the kernels (an empty
    cache): the process ends without waiting for that compile, and the worker with it.
    Waiting, it would hold the exit until the compile was done (``concurrent.futures``
    joins its workers at exit) and the worker would have written numba's index."""
    emulator = start_emulator()
    cache = tmp_path / "cache"
    try:
        child = hardware_child(
            emulator.port,
            tmp_path / "out",
            subprocess.PIPE,
            {**os.environ, "HYBRIDKIT_CACHE_DIR": str(cache)},
        )
        assert wait_while_working(lambda: worker_of(child) is not None, child.pid) == "held"
        worker = worker_of(child)
        child.send_signal(signal.SIGINT)
        _, error = child.communicate(timeout=120)
        worker.wait(timeout=30)  # psutil.TimeoutExpired if it outlived the stop
    finally:
        emulator.stop()
    assert child.returncode == 130, error
    assert "robot stopped: stopped by Ctrl-C" in error
    assert not list(cache.rglob("*.nbi"))  # the worker's compile was cut short, not awaited


def logged_cycles(path):
    """The cycles a robot's log being written holds so far (0 before it reads)."""
    try:
        return SimulationResult.from_mcap(path).times.size
    except Exception:  # not there yet, or not one whole record yet
        return 0


def test_a_hardware_process_killed_outright_keeps_its_log_to_the_last_cycle(tmp_path):
    emulator = start_emulator()
    out = tmp_path / "out"
    try:
        scenario = str(patient_paper(tmp_path))
        with (tmp_path / "stderr.txt").open("w") as stderr:
            child = hardware_child(emulator.port, out, stderr.fileno(), scenario=scenario)
        # killed once its log holds cycles (the first decision comes before the first,
        # and on a loaded machine it may come after hundreds of homing packets)
        waited = wait_while_working(lambda: logged_cycles(out / "run.mcap") > 20, child.pid)
        assert waited == "held", (
            f"the hardware child {waited} with {logged_cycles(out / 'run.mcap')} cycles "
            f"logged; it printed:\n{(tmp_path / 'stderr.txt').read_text()}"
        )
        child.kill()  # SIGKILL: no handler runs, nothing is closed
        child.wait(timeout=20)
    finally:
        emulator.stop()
    log = SimulationResult.from_mcap(out / "run.mcap")
    assert log.times.size > 10
    assert np.all(np.diff(log.times) > 0)
    assert log.stopped_by == TRUNCATED
    assert not (out / "summary.json").exists()  # only the streamed log survives


def test_an_emulator_killed_mid_run_still_leaves_every_output(tmp_path, capsys):
    emulator = subprocess.Popen(
        [sys.executable, "-m", "hybridkit_snake.cli", "emulate", "paper", "--report", "0.2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    port = emulator.stdout.readline().strip()
    killed = threading.Event()

    def kill_once_the_robot_moves() -> None:
        heads = (line for line in emulator.stderr if line.startswith("head "))
        first = next(heads, None)
        for line in heads:
            if line.split(",")[:2] != first.split(",")[:2]:  # the wheels moved the head
                emulator.kill()
                killed.set()
                return

    watcher = threading.Thread(target=kill_once_the_robot_moves, daemon=True)
    watcher.start()
    try:
        scenario = str(patient_paper(tmp_path))
        status = main(
            ["hardware", scenario, "--port", port, "--duration", "60", "--out", str(tmp_path)]
        )
    finally:
        emulator.kill()
        emulator.wait()
    assert killed.is_set()
    assert status == 1
    error = capsys.readouterr().err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert f"robot stopped: {summary['stopped_by']}" in error
    # the robot ran (how many cycles before the head moved depends on the machine's load)
    assert summary["cycles"] >= 1
    # the bus is gone: torque off was tried on every servo and each failure is listed
    assert len(summary["torque_off_problems"]) >= 10
    assert (tmp_path / "telemetry.csv").read_text().count("\n") - 3 == summary["cycles"]


def test_an_unwritable_output_folder_is_refused_before_any_servo_moves(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for out in (blocker, blocker / "below"):
        status = main(["hardware", "paper", "--dry-run", "--duration", "1", "--out", str(out)])
        captured = capsys.readouterr()
        assert status == 2
        assert "--out: " in captured.err
        assert captured.out == ""  # the dry run printed no packet: nothing was sent


@pytest.mark.parametrize(
    ("faults", "message"),
    [
        ("foo=3@200", "fault 'foo' on servo 3: MX-64 has no such fault; expected silent or"),
        ("overload=3", r"fault 'overload=3': expected drop=P, corrupt=P or NAME=ID@N"),
        ("overload=3@-1", r"fault 'overload=3@-1': expected"),
        ("overload=99@10", "fault on servo 99, which is not on the bus"),
        ("drop=1.5", r"drop_probability must be in \[0, 1\], got 1.5"),
        ("drop", r"fault 'drop': expected"),
    ],
)
def test_bad_fault_plans_are_refused_by_name(faults, message):
    with pytest.raises(ParameterError, match=message):
        ServoBusEmulator(MX64_PROTOCOL_1, range(1, 11), FaultPlan.parse(faults))


@pytest.mark.usefixtures("patient_bus")  # it counts the emulator's drops, not late replies
def test_a_lost_reply_is_retried_per_servo():
    emulator = start_emulator(faults=FaultPlan.parse("drop=0.05", seed=3))
    try:
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1)
        ids = list(emulator.servos)
        for _ in range(150):
            states = bus.read_state(ids)
            assert sorted(states) == ids
        bus.close()
    finally:
        emulator.stop()
    # about 1 in 20 replies was dropped: a whole-group retry would have failed some read
    # (a ten-servo read fails with 0.40, three in a row with 0.064: in 150 reads, ~10 times)
    assert emulator.dropped >= 60


# -- runs and results -----------------------------------------------------------------


def scenario_file(tmp_path, **changes):
    data = tomllib.loads(PAPER.read_text())
    for key, value in changes.items():
        table, name = key.split("__")
        data[table][name] = value
    path = tmp_path / "scenario.toml"
    lines = []
    for table, values in data.items():
        lines.append(f"[{table}]")
        lines.extend(f"{name} = {json.dumps(value)}" for name, value in values.items())
    path.write_text("\n".join(lines) + "\n")
    return path


def test_ctrl_c_in_simulate_writes_what_it_has(tmp_path, monkeypatch, capsys):
    import hybridkit_snake.cli as cli

    original = cli._progress_bar

    def interrupting(duration, label, loudness=0):
        bar, update = original(duration, label, loudness)

        def interrupt(t, total):
            update(t, total)
            if t >= 6.0:
                raise KeyboardInterrupt

        return bar, interrupt

    monkeypatch.setattr(cli, "_progress_bar", interrupting)
    assert main(["simulate", "paper", "--out", str(tmp_path)]) == 130
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stopped_by"] == "interrupted by Ctrl-C at t = 5.9 s"
    assert summary["duration"] == 5.9
    assert SimulationResult.load_csv(tmp_path / "trajectory.csv").times.size == 60
    assert "interrupted by Ctrl-C" in capsys.readouterr().err


def test_a_run_that_stops_before_its_first_sample_says_why(tmp_path, capsys):
    path = scenario_file(tmp_path, controller__c_s=1e9)
    assert main(["simulate", str(path), "--out", str(tmp_path / "one")]) == 0
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert summary["stopped_by"].startswith("NoFeasibleModeError: no feasible mode at t = 0 s")
    assert summary["duration"] == 0.0
    assert summary["min_det"] is None
    assert "optimal: no sample; stopped: NoFeasibleModeError" in capsys.readouterr().out
    # numpy: no strategy takes a sample, so the planner's kernels would be compiled (and
    # waited for) for nothing
    compare = ["compare", str(path), "--backend", "numpy", "--out", str(tmp_path / "all")]
    assert main(compare) == 0
    assert (tmp_path / "all" / "comparison.png").exists()


def test_work_that_cannot_finish_is_refused_or_bounded(tmp_path):
    with pytest.raises(ConfigurationError, match=r"simulation\.dt: 1e-09 s over .* samples"):
        load_scenario(scenario_file(tmp_path, simulation__dt=1e-9))
    long_period = scenario_file(tmp_path, controller__switch_period=1e9, simulation__duration=2.0)
    experiment = build_experiment(load_scenario(long_period), CompilationCache(None))
    settings = experiment.scheduler().settings  # the horizon is the run's 2 s, not 1e9 s
    assert (settings.horizon, settings.steps) == (2.0, 20)
    assert main(["simulate", str(long_period), "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["duration"] == 2.0


def test_modes_are_listed_up_to_a_limit_and_a_closed_pipe_is_quiet(capsys):
    assert main(["modes", "--links", "30", "--limit", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "536870476 modes of a 30-link snake (eq. (4)):"
    assert len(lines) == 5
    assert lines[-1] == "... 536870473 more (--limit 536870476 lists all)"
    shell = subprocess.run(
        f"{sys.executable} -m hybridkit_snake.cli modes --links 12 --limit 2000 | head -n 2",
        shell=True,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert shell.stdout.count("\n") == 2
    assert "Traceback" not in shell.stderr


def test_nothing_is_truncated_silently(tmp_path, capsys):
    ragged = scenario_file(tmp_path, simulation__dt=0.3, simulation__duration=2.0)
    assert main(["simulate", str(ragged), "--out", str(tmp_path / "ragged")]) == 0
    assert json.loads((tmp_path / "ragged" / "summary.json").read_text())["duration"] == 2.0
    long_step = scenario_file(tmp_path, controller__prediction_step=3.0)
    with pytest.raises(ConfigurationError, match=r"controller\.prediction_step: 3\.0 s is longer"):
        load_scenario(long_step)
    assert main(["simulate", "paper", "--fixed-mode", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--fixed-mode: is used only by the fixed strategy" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "paper", "--out", ""])
    assert "--out: expected a folder path, got an empty string" in capsys.readouterr().err


def test_a_folder_named_like_a_bundled_scenario_does_not_hide_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("paper").mkdir()
    assert main(["simulate", "paper", "--duration", "2", "--out", "out"]) == 0
    assert json.loads(Path("out/summary.json").read_text())["duration"] == 2.0


def test_a_scenario_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(PAPER.read_text().replace("Section", "Secci\xf3n").encode("latin-1"))
    with pytest.raises(
        ConfigurationError, match=r"latin1.toml: is not UTF-8 text \(byte \d+ is 0xf3\)"
    ):
        load_scenario(path)


def test_a_folder_is_not_a_scenario(tmp_path):
    with pytest.raises(ConfigurationError, match="is a folder, expected a scenario file"):
        load_scenario(tmp_path)


def test_searches_that_would_list_too_many_modes_are_refused_by_key():
    data = tomllib.loads(bundled_scenario("long-20").read_text())
    assert parse_scenario(data).controller.search == "local"  # the shipped file is fine
    data["controller"]["search"] = "pruned"
    with pytest.raises(ConfigurationError, match=r"controller.search: 'pruned' considers all "
                       r"524097 modes of a 20-link snake .* use search = \"local\""):  # fmt: skip
        parse_scenario(data)
    data["controller"]["search"] = "local"
    with pytest.raises(ConfigurationError, match=r"simulation\.strategy: random switching draws"):
        parse_scenario(data).with_overrides(strategy="random")
    # the planner pairs every mode with its motions unless it is local
    with pytest.raises(ConfigurationError, match=r"planner\.changes: unset, the planner pairs "
                       r"all 524097 modes .* set \[planner\] changes"):  # fmt: skip
        parse_scenario(data).with_overrides(strategy="planned")
    data["planner"] = {"changes": 1}
    assert parse_scenario(data).with_overrides(strategy="planned").planner.changes == 1
