r"""Stop signals that always stop a robot: Ctrl-C, SIGTERM and SIGHUP as one stop request.

A Python signal handler runs in the main thread between two bytecodes, wherever that
thread is: half-way through recording a sample, inside the at-fork callbacks of a
worker's fork (where Python prints and drops whatever a handler raises), or while a
stopped run's files are being written.
[`StopSignals`][hybridkit.stop_signals.StopSignals] makes every one of those instants
safe:

- *armed* (once installed), a signal raises
  [`StopRequestedError`][hybridkit.errors.StopRequestedError] in the main thread, so a
  loop, a decision or homing ends at once; the handler turns to *stopping* before it
  raises, so a second signal cannot interrupt the first one's safe stop;
- inside [`deferred`][hybridkit.stop_signals.deferred] (recording a sample, forking a
  worker) a signal is only noted, and raised when the section ends;
- *stopping* (after
  [`StopSignals.stopping`][hybridkit.stop_signals.StopSignals.stopping]), every signal
  is noted and ignored: turning the torque off and writing the run's files finish
  whatever arrives.

[`StopSignals.exit_status`][hybridkit.stop_signals.StopSignals.exit_status] is the
shell's convention, ``128 + signal number`` (130 for Ctrl-C, 143 for SIGTERM, 129 for
SIGHUP). Signals can only be handled in the main thread; installed elsewhere,
[`StopSignals`][hybridkit.stop_signals.StopSignals] does nothing.

A helper process (a decision worker, a background compile) calls
[`die_with_parent`][hybridkit.stop_signals.die_with_parent], so that it stops when the
process that started it ends, however that ends.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

from hybridkit.errors import StopRequestedError

STOP_SIGNALS: tuple[str, ...] = tuple(
    name for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals that ask a run to stop (those this platform has)."""

_ACTIVE: list[StopSignals] = []


def signal_reason(number: int) -> str:
    """``"stopped by Ctrl-C"`` for SIGINT, else ``"stopped by SIGTERM"`` and so on."""
    if number == signal.SIGINT:
        return "stopped by Ctrl-C"
    return f"stopped by {signal.Signals(number).name}"


class StopSignals:
    """The process's stop signals as a stop request (see the module doc).

    Use it as a context manager around everything a robot run does, from before the
    first port opens until its files are written::

        with StopSignals() as stop:
            ...  # a signal here raises StopRequestedError
        status = stop.exit_status  # 128 + the signal's number, or None

    Attributes:
        received: The number of the first signal received, or None.
        ignored: How many signals arrived while stopping (noted, not acted on).
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self.ignored = 0
        self._stopping = False
        self._depth = 0
        self._pending = False
        self._previous: dict[int, Callable[[int, FrameType | None], Any] | int | None] = {}

    @property
    def exit_status(self) -> int | None:
        """``128 + signal number`` of the first signal received, or None."""
        return None if self.received is None else 128 + self.received

    @property
    def reason(self) -> str:
        """Why the process was asked to stop ("" if it was not)."""
        return "" if self.received is None else signal_reason(self.received)

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for name in STOP_SIGNALS:
                number = getattr(signal, name)
                self._previous[number] = signal.getsignal(number)
                signal.signal(number, self._handle)
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(ValueError):
            _ACTIVE.remove(self)
        for number, handler in self._previous.items():
            signal.signal(number, handler if handler is not None else signal.SIG_DFL)
        self._previous.clear()

    def _handle(self, number: int, frame: FrameType | None) -> None:
        if self._stopping:
            self.ignored += 1
            return
        if self.received is None:
            self.received = number
        if self._depth > 0:
            self._pending = True
            return
        self._stopping = True
        raise StopRequestedError(signal_reason(number))

    def stopping(self) -> None:
        """From now on signals are noted and ignored: the safe stop has begun."""
        self._stopping = True

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A section no signal interrupts; one that arrived inside is raised at its end."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if self._depth == 0 and self._pending:
            self._pending = False
            if not self._stopping and self.received is not None:
                self._stopping = True
                raise StopRequestedError(signal_reason(self.received))


def active() -> StopSignals | None:
    """The innermost [`StopSignals`][hybridkit.stop_signals.StopSignals] in force, or
    None."""
    return _ACTIVE[-1] if _ACTIVE else None


@contextlib.contextmanager
def in_force() -> Iterator[StopSignals]:
    """The [`StopSignals`][hybridkit.stop_signals.StopSignals] in force, or a new one
    installed for the block: a run started inside a program's own stop handling shares
    it (and its exit status)."""
    signals = active()
    if signals is not None:
        yield signals
        return
    with StopSignals() as signals:
        yield signals


def deferred() -> contextlib.AbstractContextManager[None]:
    """[`StopSignals.deferred`][hybridkit.stop_signals.StopSignals.deferred] of the one
    in force (nothing to defer without one)."""
    signals = active()
    return signals.deferred() if signals is not None else contextlib.nullcontext()


def forget_in_child() -> None:
    """In a forked worker: drop the parent's stop handling, whose handlers would raise
    the parent's stop request in a process that has no robot to stop."""
    _ACTIVE.clear()


_PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal this process gets when its parent dies (Linux)."""


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` ends, however it ends (SIGKILL included).

    On Linux the kernel sends SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``);
    elsewhere a daemon thread checks every 0.2 s that the parent is still the parent. A
    parent that died before this call is caught by the same check, at once.
    """
    if os.getppid() != parent:
        os._exit(1)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent:  # died between the check and the prctl
                os._exit(1)
            return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
