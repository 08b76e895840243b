"""docs/cli.md names every command and option of both command lines."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from hybridkit_rover.cli import parser as rover_parser
from hybridkit_snake.cli import parser as snake_parser

from hybridkit.command import parser as hybridkit_parser

PAGE = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()


def leaf_commands(parser, path=()):
    """``(path, parser)`` of every command that has no subcommands (``cache prune``)."""
    nested = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not nested:
        yield path, parser
    for action in nested:
        for name, command in action.choices.items():
            yield from leaf_commands(command, (*path, name))


@pytest.mark.parametrize(
    ("program", "parser"),
    [
        ("hybridkit-snake", snake_parser),
        ("hybridkit-rover", rover_parser),
        ("hybridkit", hybridkit_parser),
    ],
)
def test_every_command_and_option_is_documented(program, parser):
    assert f"## `{program}`" in PAGE
    section = PAGE.split(f"## `{program}`")[1].split("\n## ")[0]
    missing = []
    commands = list(leaf_commands(parser()))
    assert len(commands) >= 2
    for path, command in commands:
        name = " ".join(path)
        if f"| `{name}" not in section:
            missing.append(name)
        for action in command._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help" and f"`{option}" not in section:
                    missing.append(f"{name} {option}")
    assert missing == []


def every_action(parser, path=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, command in action.choices.items():
                yield from every_action(command, (*path, name))
        else:
            yield path, action


@pytest.mark.parametrize(
    "parser", [snake_parser, rover_parser, hybridkit_parser], ids=["snake", "rover", "hybridkit"]
)
def test_every_option_and_positional_has_help_and_shows_its_default(parser):
    built = parser()
    silent = [
        f"{' '.join(path)} {action.dest}"
        for path, action in every_action(built)
        if not action.help and not isinstance(action, argparse._SubParsersAction)
    ]
    assert silent == []
    top = {option for action in built._actions for option in action.option_strings}
    assert {"--version", "-q", "--quiet", "-v", "--verbose"} <= top
    for path, action in every_action(built):
        if path == ("modes",) and action.dest == "limit":  # the snake's: a default shown
            commands = next(a for a in built._actions if isinstance(a, argparse._SubParsersAction))
            assert "(default: 1000)" in " ".join(commands.choices["modes"].format_help().split())


@pytest.mark.parametrize(
    ("main", "program", "core"),
    [
        ("hybridkit_snake.cli", "hybridkit-snake", True),
        ("hybridkit_rover.cli", "hybridkit-rover", True),
        ("hybridkit.command", "hybridkit", False),
    ],
)
def test_version_names_the_program_and_hybridkit(main, program, core, capsys):
    import importlib
    from importlib import metadata

    with pytest.raises(SystemExit) as done:
        importlib.import_module(main).main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out.strip()
    core_version = f" (hybridkit {metadata.version('hybridkit')})" if core else ""
    assert out == f"{program} {metadata.version(program)}{core_version}"


def _command(handler):
    """A one-command parser whose command runs ``handler``."""
    from hybridkit import command_parser

    built = command_parser("demo", None, "hybridkit")
    built.set_defaults(handler=handler)
    return built


def test_run_command_returns_the_handlers_status():
    from hybridkit import run_command

    assert run_command(_command(lambda arguments: 7), []) == 7


def test_run_command_prints_a_hybridkit_error_as_one_line_with_status_2(capsys):
    from hybridkit import run_command
    from hybridkit.errors import ConfigurationError

    def refuse(arguments):
        raise ConfigurationError("--out", "is a file, expected a folder")

    assert run_command(_command(refuse), []) == 2
    captured = capsys.readouterr()
    assert captured.err == "demo: error: --out: is a file, expected a folder\n"
    assert captured.out == ""


def test_run_command_lets_any_other_error_through():
    from hybridkit import run_command

    def broken(arguments):
        raise ZeroDivisionError("a bug, not an input")

    with pytest.raises(ZeroDivisionError, match="a bug"):
        run_command(_command(broken), [])
