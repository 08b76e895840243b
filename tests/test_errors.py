"""Every error class is raised somewhere in the tests with its message checked; this
module checks the hierarchy itself and that no class is left untested."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

from hybridkit import errors


def error_classes():
    return [
        c
        for _, c in inspect.getmembers(errors, inspect.isclass)
        if issubclass(c, errors.HybridkitError)
    ]


@pytest.mark.parametrize("error", error_classes(), ids=lambda c: c.__name__)
def test_every_error_derives_from_the_root_and_a_builtin(error):
    assert issubclass(error, errors.HybridkitError)
    if error is not errors.HybridkitError:
        builtin = [
            b
            for b in error.__mro__
            if b.__module__ == "builtins" and b not in (Exception, BaseException, object)
        ]
        assert builtin, f"{error.__name__} derives from no specific builtin"


def test_every_error_is_raised_by_some_test():
    root = Path(__file__).parent.parent
    files = [*(root / "tests").rglob("test_*.py"), *(root / "examples").rglob("test_*.py")]
    text = "\n".join(p.read_text() for p in files if p.name != "test_errors.py")
    for error in error_classes():
        if error is errors.HybridkitError:
            continue
        pattern = rf"pytest\.raises\(\s*{error.__name__}\b"
        assert re.search(pattern, text), f"no test raises {error.__name__}"


def test_unknown_mode_error_reads_well():
    error = errors.UnknownModeError(5, "a mode number in 1..4")
    assert str(error) == "unknown mode 5: expected a mode number in 1..4"
    assert isinstance(error, KeyError)
