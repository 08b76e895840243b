"""Configuration tables declared once (hybridkit.configuration): the checks and the docs
table come from the same declaration."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from hybridkit import read_table, setting, settings_table
from hybridkit.errors import ConfigurationError


@dataclass(frozen=True)
class Arm:
    """A test table: one key of each kind."""

    gain: float = setting(help="the gain", above=0.0, unit="1/s")
    joints: tuple[float, ...] = setting(help="start", kind="vector", length="n")
    rate: float = setting(100.0, help="control rate", above=0.0, maximum=1000.0, unit="Hz")
    retries: int = setting(3, help="attempts", kind="integer", minimum=1)
    mode: str = setting("fast", help="how", kind="choice", choices=("fast", "safe"))
    enabled: bool = setting(True, help="on", kind="boolean")
    ids: tuple[int, ...] = setting(
        help="servo ids", kind="ids", length="n", minimum=0, maximum=252,
        default_from=lambda context: tuple(range(1, context["n"] + 1)), default_text="1..n",
    )  # fmt: skip


def arm(**raw):
    return read_table(Arm, {"gain": 2, "joints": [0.0, 0.5], **raw}, "arm", {"n": 2})


def test_a_valid_table_is_built_with_defaults_and_converted_values():
    built = arm()
    assert built == Arm(2.0, (0.0, 0.5), 100.0, 3, "fast", True, (1, 2))
    assert isinstance(built.gain, float)
    assert arm(ids=[7, 9]).ids == (7, 9)


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"gain": 0}, r"arm\.gain: must be > 0, got 0"),
        ({"gain": float("nan")}, r"arm\.gain: must be a finite number, got nan"),
        ({"gain": True}, r"arm\.gain: must be a finite number, got True"),
        ({"rate": 2000.0}, r"arm\.rate: must be <= 1000, got 2000\.0"),
        ({"retries": 0}, r"arm\.retries: must be >= 1, got 0"),
        ({"retries": 2.5}, r"arm\.retries: must be an integer, got 2\.5"),
        ({"mode": "slow"}, r"arm\.mode: must be one of \['fast', 'safe'\], got 'slow'"),
        ({"enabled": 1}, r"arm\.enabled: must be true or false, got 1"),
        ({"joints": [0.0]}, r"arm\.joints: must be a list of 2 numbers, got 1 values"),
        ({"joints": [0.0, "x"]}, r"arm\.joints: must hold finite numbers, got 'x'"),
        ({"ids": [1, 1]}, r"arm\.ids: repeats an id: \[1, 1\]"),
        ({"ids": [1, 300]}, r"arm\.ids: must hold integer ids in 0\.\.252"),
        ({"speed": 1}, r"arm\.speed: unknown key; expected one of \['enabled', 'gain'"),
    ],
)
def test_each_bad_value_is_refused_naming_the_key(raw, message):
    with pytest.raises(ConfigurationError, match=message):
        arm(**raw)


def test_a_missing_required_key_and_a_table_that_is_not_one():
    with pytest.raises(ConfigurationError, match=r"arm\.joints: is missing"):
        read_table(Arm, {"gain": 1.0}, "arm", {"n": 2})
    with pytest.raises(ConfigurationError, match=r"arm: must be a table"):
        read_table(Arm, [1, 2], "arm")


def test_the_docs_table_says_what_the_checks_accept():
    table = settings_table(Arm, "arm").splitlines()
    assert table[0] == "| `[arm]` key | meaning | accepts | default |"
    assert table[2] == "| `gain` | the gain [1/s] | a number, > 0 | required |"
    assert table[4] == "| `rate` | control rate [Hz] | a number, > 0 and <= 1000 | `100` |"
    assert table[6] == '| `mode` | how | `"fast"` or `"safe"` | `"fast"` |'
    assert table[8] == "| `ids` | servo ids | `n` distinct integers, >= 0 and <= 252 | 1..n |"
