"""A newcomer's first ``simulate paper``: a new process on empty caches (issue 25).

``python benchmarks/first_run.py [--json] [--scenario paper] [--backend auto|numpy]``
runs ``hybridkit-snake simulate SCENARIO --backend BACKEND`` in a new process with an
empty compiled-model cache (``HYBRIDKIT_CACHE_DIR``) and an empty numba cache
(``NUMBA_CACHE_DIR``), then once more on the caches the first run filled. It prints, per
run, the wall time from launch to the process's exit (``first_run_s``, then
``cached_run_s``), from launch to the summary line (``summary_s``: on an empty cache the
command line simulates with numpy while the kernels compile in the background, then
waits for that compile before it exits), the compile the command line reports
(``compile_s``, "kernels compiled in N s"; 0 when it loaded them), whether it compiled
in the background (``background``) and the simulation's own time (``simulation_s``,
"simulated in N s"). With ``--backend numpy`` nothing compiles: the first run is the
numpy reference's, and it exits after its summary. No test asserts a time.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import print_rows


def timed_run(scenario: str, caches: Path, out: Path, backend: str) -> dict[str, object]:
    """One ``simulate`` in a new process on ``caches``: its wall time and what it said."""
    environment = {
        **os.environ,
        "HYBRIDKIT_CACHE_DIR": str(caches / "hybridkit"),
        "NUMBA_CACHE_DIR": str(caches / "numba"),
    }
    command = [sys.executable, "-m", "hybridkit_snake.cli", "simulate", scenario, "--out", str(out)]
    command += ["--backend", backend]
    started = time.perf_counter()
    process = subprocess.Popen(
        command, env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert process.stdout is not None
    assert process.stderr is not None
    summary_s, stdout = float("nan"), []
    for line in process.stdout:  # the summary line is the run's last on stdout
        stdout.append(line)
        if "simulated in" in line:
            summary_s = time.perf_counter() - started
    stderr = process.stderr.read()
    if process.wait() != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{stderr}")
    wall = time.perf_counter() - started
    compiled = re.search(r"kernels compiled in (\d+) s", stderr)
    simulated = re.search(r"simulated in ([\d.]+) s", "".join(stdout))
    return {
        "summary_s": summary_s,
        "compile_s": float(compiled.group(1)) if compiled else 0.0,
        "simulation_s": float(simulated.group(1)) if simulated else float("nan"),
        "wall_s": wall,
        "background": "in the background" in stderr,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--backend", choices=("auto", "numpy"), default="auto")
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="hybridkit-first-run-") as folder:
        caches = Path(folder)
        first = timed_run(arguments.scenario, caches, caches / "first", arguments.backend)
        cached = timed_run(arguments.scenario, caches, caches / "cached", arguments.backend)
    rows = [
        {
            "run": "empty caches",
            "backend": arguments.backend,
            "first_run_s": first.pop("wall_s"),
            **first,
        },
        {
            "run": "filled caches",
            "backend": arguments.backend,
            "cached_run_s": cached.pop("wall_s"),
            **cached,
        },
    ]
    print_rows(rows, arguments.json)


if __name__ == "__main__":
    main()
