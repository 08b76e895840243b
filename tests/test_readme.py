"""The README's example is tested code, and its test command is what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hybridkit.errors import DimensionError, NonFiniteValueError

ROOT = Path(__file__).parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_example_runs_and_gives_the_no_slip_row():
    block = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    namespace: dict = {}
    exec(block, namespace)
    A, B = namespace["A"], namespace["B"]
    # axle at (x - 0.2 cos(th + a), y - 0.2 sin(th + a)), normal (-sin, cos)(th + a):
    # p' = (x' + 0.2 sin(s) s', y' - 0.2 cos(s) s'),  s = th + a, so
    # n . p' = -sin(s) x' + cos(s) y' - 0.2 (th' + a'): A = [-sin s, cos s, -0.2], B = +0.2
    s = 0.1 + 0.3
    np.testing.assert_allclose(A, [[-np.sin(s), np.cos(s), -0.2]], atol=1e-15)
    np.testing.assert_allclose(B, [[0.2]], atol=1e-15)


def test_readme_opens_with_two_commands_and_ci_runs_the_second():
    commands = re.findall(r"```sh\n(.*?)\n```", README, re.S)[:2]
    assert "hybridkit-snake simulate paper" in commands[0]
    assert commands[1].endswith(".venv/bin/python -m pytest")
    ci = (ROOT / ".ci" / "run").read_text()
    install, test = commands[1].split(" && ")[1:]
    assert install.replace("pip install", "pip install --quiet") in ci
    assert f"\n{test}\n" in ci


def test_public_evaluation_checks_its_input(train_model):
    with pytest.raises(DimensionError, match=r"q has shape \(2,\), expected \(7,\)"):
        train_model.constraint_matrices([0.0, 1.0])
    with pytest.raises(NonFiniteValueError, match="q must be finite"):
        train_model.support_points([0, 0, 0, 0, 0, 0, float("inf")])
    with pytest.raises(DimensionError, match=r"q has shape \(7,\), expected \(7, N\)"):
        train_model.constraint_matrices_batch(np.zeros(7))
    A, _ = train_model.constraint_matrices([0, 0, 0, 0.1, 0.2, 0.3, 0.4])  # a list is fine
    assert A.shape == (4, 3)
