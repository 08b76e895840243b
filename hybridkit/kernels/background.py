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
exits by itself when this process ends, however it ends
([`die_with_parent`][hybridkit.stop_signals.die_with_parent]). numba writes each cache
file to a temporary name and renames it, so a compile cut short leaves no half-written
file.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

from hybridkit.stop_signals import die_with_parent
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
        self._process = context.Process(
            target=_compile_all,
            args=(self.systems, warm_up, results, os.getpid()),
            name="hybridkit-kernel-compile",
            daemon=True,
        )
        self._lock = threading.Lock()
        self._start_error: str | None = None
        # started from a thread: spawn writes the pickled systems to the new interpreter,
        # which reads the last of them only after it has imported this program (about
        # a second), and this process goes on meanwhile
        self._starting = threading.Thread(
            target=self._start, args=(results,), name="hybridkit-compile-start", daemon=True
        )
        self._starting.start()

    def _start(self, results: Connection) -> None:
        try:
            self._process.start()
        except BaseException as error:  # the run goes on with numpy, and says why
            self._start_error = f"the compiling process did not start: {error!r}"
        finally:
            results.close()  # the child's end: this process keeps only its own

    def done(self) -> bool:
        """Whether the compile has ended (succeeded, failed or was cancelled); never
        blocks."""
        with self._lock:
            if self.finished_after_s is not None:
                return True
            if self._starting.is_alive():
                return False
            if self._start_error is not None:
                self.error, self.finished_after_s = self._start_error, 0.0
                self._results.close()
                return True
            if self._process.is_alive() and not self._results.poll():
                return False
            self._collect()
            return True

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compile ends or ``timeout`` seconds pass; whether it ended."""
        deadline = None if timeout is None else time.monotonic() + timeout
        self._starting.join(timeout)
        if not self._starting.is_alive() and self._start_error is None:
            self._process.join(None if deadline is None else max(deadline - time.monotonic(), 0))
        return self.done()

    def cancel(self) -> None:
        """Stop the compile (nothing if it has ended); what it finished stays cached."""
        with self._lock:
            if self.finished_after_s is not None:
                return
            self._starting.join()  # a process being started is stopped once it runs
            if self._start_error is not None:
                self.error, self.finished_after_s = self._start_error, 0.0
                self._results.close()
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


def _compile_all(
    systems: tuple[HybridSystem, ...],
    warm_up: Callable[[HybridSystem], None],
    results: Connection,
    parent: int,
) -> None:
    """The child: compile, answer None or the error's text, exit."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent's run handles Ctrl-C
    die_with_parent(parent)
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
