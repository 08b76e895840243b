"""The tests' wait on a child process tells a hang from a slow machine by the child's
CPU time, not by the clock."""

from __future__ import annotations

import subprocess
import sys

from polling import wait_while_working


def child(code: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-c", code])


def test_a_child_that_sleeps_is_idle_one_that_ended_is_ended_and_a_condition_holds():
    sleeping = child("import time; time.sleep(60)")
    try:
        assert wait_while_working(lambda: False, sleeping.pid, idle_seconds=1.0) == "idle"
    finally:
        sleeping.kill()
        sleeping.wait()
    ended = child("pass")
    assert wait_while_working(lambda: False, ended.pid, idle_seconds=30.0) == "ended"
    ended.wait()
    busy = child("while True: pass")
    try:
        assert wait_while_working(lambda: True, busy.pid, idle_seconds=1.0) == "held"
        # spinning is working: still waiting after 300 polls, about three idle periods
        polls = iter(range(10**9))
        assert (
            wait_while_working(lambda: next(polls) > 300, busy.pid, idle_seconds=2.0, every=0.02)
            == "held"
        )
    finally:
        busy.kill()
        busy.wait()
