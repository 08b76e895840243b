"""A command line's compiled kernels, and what it says about them while it waits.

A newcomer's first run on an empty cache would wait tens of seconds for numba before the
simulation starts. [`CommandLineKernels`][hybridkit.running.command_line_kernels.CommandLineKernels]
loads the kernels where numba's cache holds them; otherwise it compiles them in the
background ([`hybridkit.backend.compile_in_background`][hybridkit.backend.compile_in_background])
while the command's runs go on with numpy, which switch to the kernels when they are
ready. After the runs, it waits for a compile still going, for later runs' sake, saying
so; Ctrl-C skips that wait.

    with CommandLineKernels("hybridkit-snake") as kernels:
        kernels.prepare([system])
        result = simulate(system, ...)
        kernels.after_run()
        print(summary)
        kernels.finish()
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from types import TracebackType
from typing import TextIO

from hybridkit.backend import compile_in_background, warm_up
from hybridkit.kernels.background import BackgroundCompilation
from hybridkit.scheduling.decision import predicting_systems
from hybridkit.symbolic.cache import default_cache_directory
from hybridkit.system import BACKENDS, HybridSystem

__all__ = ["CommandLineKernels", "add_backend_option"]


def add_backend_option(command: argparse.ArgumentParser) -> None:
    """``--backend auto|numba|numpy`` on ``command``: override a scenario's
    ``[simulation] backend`` (``HybridSystem.backend``); unset (None) keeps it. With
    ``numpy`` nothing compiles, so a first run on empty caches ends with its summary."""
    command.add_argument(
        "--backend",
        choices=BACKENDS,
        help="override [simulation] backend: numpy never compiles, numba refuses a run "
        "that cannot, auto compiles where it can (the scenario's default)",
    )


class CommandLineKernels:
    """The kernels of a command's runs (see the module doc).

    Args:
        program: The command's name, which starts each line it prints.
        loudness: The command's verbosity; below 0 it prints nothing.
        stream: Where it prints (standard error by default).
    """

    def __init__(self, program: str, loudness: int = 0, stream: TextIO | None = None) -> None:
        self.program, self.loudness = program, loudness
        self.stream = stream
        self.compilations: list[BackgroundCompilation] = []
        self._said_done = False

    def _say(self, text: str) -> None:
        if self.loudness >= 0:
            print(f"{self.program}: {text}", file=self.stream or sys.stderr, flush=True)

    def prepare(self, systems: Sequence[HybridSystem], schedulers: Sequence[object] = ()) -> None:
        """Before a run of ``systems``: load their kernels, or start compiling in the
        background what numba's cache lacks (saying so the first time). A planner among
        the run's ``schedulers`` predicts with a system of its own
        (``planning_system``): prepared too."""
        systems = [
            *systems,
            *(
                predicting
                for scheduler in schedulers
                for system in systems
                for predicting in predicting_systems(system, scheduler)[1:]
            ),
        ]
        compilation = compile_in_background(systems)
        if compilation is not None:
            if not self.compilations:
                self._say(
                    "compiling kernels for this robot in the background (once; later runs "
                    "load them); simulating with numpy meanwhile"
                )
            self.compilations.append(compilation)
        for system in systems:  # loads them (nothing while a compile runs elsewhere)
            warm_up(system)

    def after_run(self) -> None:
        """After a run: say when its compiles finished, if they did (the run went on
        compiled from then)."""
        compilations = self.compilations
        if not compilations or self._said_done or not all(c.done() for c in compilations):
            return
        self._said_done = True
        failed = [c.error for c in compilations if c.error is not None]
        if failed:
            self._say(f"the kernels' background compile failed: {failed[0]}")
            return
        seconds = max(c.finished_after_s or 0.0 for c in compilations)
        self._say(
            f"kernels compiled in {seconds:.0f} s, in the background, into "
            f"{default_cache_directory()} (hybridkit cache info: what it holds)"
        )

    def finish(self) -> None:
        """After the command's last run: wait for a compile still going (later runs
        load what it compiles), saying so; Ctrl-C skips the wait."""
        running = [c for c in self.compilations if not c.done()]
        if running:
            self._say(
                "finishing the kernels' compile for later runs (Ctrl-C skips it; the "
                "next run would compile again) ..."
            )
            try:
                for compilation in running:
                    compilation.wait()
            except KeyboardInterrupt:
                for compilation in running:
                    compilation.cancel()
                self._say("kernel compile skipped")
                self._said_done = True
                return
        self.after_run()

    def __enter__(self) -> CommandLineKernels:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        for compilation in self.compilations:
            compilation.cancel()  # nothing once it has finished
