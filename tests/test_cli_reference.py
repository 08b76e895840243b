"""docs/cli.md names every command and option of both command lines."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from hybridkit_rover.cli import parser as rover_parser
from hybridkit_snake.cli import parser as snake_parser

PAGE = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()


@pytest.mark.parametrize(
    ("program", "parser"), [("hybridkit-snake", snake_parser), ("hybridkit-rover", rover_parser)]
)
def test_every_command_and_option_is_documented(program, parser):
    assert f"## `{program}`" in PAGE
    section = PAGE.split(f"## `{program}`")[1].split("\n## ")[0]
    commands = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, command in commands.choices.items():
        if f"| `{name}" not in section:
            missing.append(name)
        for action in command._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help" and f"`{option}" not in section:
                    missing.append(f"{name} {option}")
    assert missing == []
