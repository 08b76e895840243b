"""Waiting for something another process does: with a deadline, or for as long as that
process keeps working."""

from __future__ import annotations

import time
from collections.abc import Callable

import psutil


def wait_for(condition: Callable[[], bool], seconds: float, every: float = 0.05) -> bool:
    """Poll ``condition`` until it holds (True) or ``seconds`` pass (False)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(every)
    return False


def cpu_seconds(pid: int) -> float:
    """The CPU time process ``pid`` and its descendants have used so far (0 once gone)."""
    try:
        root = psutil.Process(pid)
        processes = [root, *root.children(recursive=True)]
    except psutil.Error:
        return 0.0
    total = 0.0
    for process in processes:
        try:
            times = process.cpu_times()
        except psutil.Error:  # ended meanwhile
            continue
        total += times.user + times.system
    return total


def alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (a zombie, ended but not yet reaped, does not)."""
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def wait_while_working(
    condition: Callable[[], bool],
    pid: int,
    idle_seconds: float = 60.0,
    every: float = 0.05,
) -> str:
    """Poll ``condition`` for as long as process ``pid`` (or a descendant) keeps using CPU.

    How long a child takes to get somewhere depends on the machine (a cold compile on a
    loaded 2-core machine takes minutes); whether it is stuck does not. Returns "held"
    when ``condition`` holds, "ended" when the process is gone, "idle" when it used under
    10 ms of CPU for ``idle_seconds``: a hang, not a slow machine.
    """
    last_cpu = cpu_seconds(pid)
    last_change = time.monotonic()
    while True:
        if condition():
            return "held"
        if not alive(pid):
            return "held" if condition() else "ended"
        cpu = cpu_seconds(pid)
        now = time.monotonic()
        if cpu > last_cpu + 0.01:
            last_cpu, last_change = cpu, now
        elif now - last_change > idle_seconds:
            return "idle"
        time.sleep(every)
