"""Compiling a system's kernels in another process while this one runs on numpy.

On an empty cache numba takes tens of seconds to compile a robot's kernels (about 40 s
for the six-link snake on a 2-core machine). A
[`BackgroundCompilation`][hybridkit.kernels.background.BackgroundCompilation] runs that
compile in a process of its own (``spawn``: a new interpreter, so no lock or thread of
this one is inherited), which fills numba's on-disk cache and exits; this process goes
on meanwhile, and loads the kernels from the cache once the other process is done
([`hybridkit.backend.compile_in_background`][hybridkit.backend.compile_in_background]
says how a run switches).

The compiling process ignores Ctrl-C (the run that started it decides what an interrupt
means, and [`cancel`][hybridkit.kernels.background.BackgroundCompilation.cancel]s it) and
exits by itself when this process ends, however it ends: it watches a pipe whose other
end only this process holds. numba writes each cache file to a temporary name and
renames it, so a compile cut short leaves no half-written file.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

from hybridkit.system import HybridSystem

__all__ = ["CANCELLED", "BackgroundCompilation"]

CANCELLED = "cancelled"
"""The ``error`` of a compile stopped by
[`cancel`][hybridkit.kernels.background.BackgroundCompilation.cancel]."""


class BackgroundCompilation:
    """``warm_up(system)`` for each of ``systems``, in a new process started now.

    Args:
        systems: The systems whose kernels to compile (picklable, as every system is).
        warm_up: A module-level function that loads, and on a cold cache compiles, one
            system's kernels
            ([`hybridkit.backend.warm_up`][hybridkit.backend.warm_up]).
    """

    def __init__(
        self, systems: Sequence[HybridSystem], warm_up: Callable[[HybridSystem], None]
    ) -> None:
        self.systems = tuple(systems)
        self.started = time.monotonic()
        self.finished_after_s: float | None = None
        self.error: str | None = None
        context = multiprocessing.get_context("spawn")
        self._results, results = context.Pipe(duplex=False)
        lifeline, self._lifeline = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_compile_all,
            args=(self.systems, warm_up, results, lifeline),
            name="hybridkit-kernel-compile",
            daemon=True,
        )
        self._process.start()
        results.close()  # the child's ends: this process keeps only its own
        lifeline.close()
        self._lock = threading.Lock()

    def done(self) -> bool:
        """Whether the compile has ended (succeeded, failed or was cancelled); never
        blocks."""
        with self._lock:
            if self.finished_after_s is not None:
                return True
            if self._process.is_alive() and not self._results.poll():
                return False
            self._collect()
            return True

    @property
    def succeeded(self) -> bool:
        """Whether the compile ended and every system's kernels are in the cache."""
        return self.done() and self.error is None

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compile ends or ``timeout`` seconds pass; whether it ended."""
        self._process.join(timeout)
        return self.done()

    def cancel(self) -> None:
        """Stop the compile (nothing if it has ended); what it finished stays cached."""
        with self._lock:
            if self.finished_after_s is not None:
                return
            if self._results.poll():  # it answered: collect that answer
                self._collect()
                return
            self._process.terminate()
            self._collect()
            self.error = CANCELLED

    def _collect(self) -> None:
        """Read the child's answer (it has ended or is about to) and join it."""
        message: Any = "the compiling process ended without an answer"
        try:
            if self._results.poll(5.0):
                message = self._results.recv()
        except (EOFError, OSError):
            pass
        self._process.join(5.0)
        if message is not None and self._process.exitcode not in (0, None):
            message = f"{message} (exit code {self._process.exitcode})"
        self.error = message
        self.finished_after_s = time.monotonic() - self.started
        self._results.close()
        self._lifeline.close()


def _compile_all(
    systems: tuple[HybridSystem, ...],
    warm_up: Callable[[HybridSystem], None],
    results: Connection,
    lifeline: Connection,
) -> None:
    """The child: compile, answer None or the error's text, exit."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent's run handles Ctrl-C
    threading.Thread(target=_exit_with_parent, args=(lifeline,), daemon=True).start()
    try:
        for system in systems:
            warm_up(system)
    except BaseException as error:  # reported to the parent, which keeps numpy
        where = traceback.extract_tb(error.__traceback__)[-1]
        results.send(
            f"{type(error).__name__}: {error} (raised at {os.path.basename(where.filename)}:"
            f"{where.lineno})"
        )
        return
    results.send(None)


def _exit_with_parent(lifeline: Connection) -> None:
    """Wait on a pipe nothing is sent on: its end closes when the parent ends."""
    with contextlib.suppress(EOFError, OSError):
        lifeline.recv()
    os._exit(1)
