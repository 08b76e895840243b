"""What every hybridkit command line shares: its conventions and its argument checks.

- [`command_parser`][hybridkit.command_line.command_parser] and
  [`add_command`][hybridkit.command_line.add_command]: ``--version`` (the program's
  distribution and hybridkit's), ``-q/--quiet`` and ``-v/--verbose``
  ([`verbosity`][hybridkit.command_line.verbosity]), and every option's help with its
  default shown;
- argparse types checked up front: ``--duration`` is a finite positive number of
  seconds, a UDP port is 1 to 65535, and ``--out`` is a folder proven writable
  ([`prepare_output`][hybridkit.command_line.prepare_output]) before any work, or any
  motor, starts;
- [`named_file`][hybridkit.command_line.named_file]: a file, or the name of one a
  package bundles, refused with the names it bundles;
- [`run_command`][hybridkit.command_line.run_command]: the parsed command's handler run,
  a [`HybridkitError`][hybridkit.errors.HybridkitError] one line and exit status 2, a
  reader that left the pipe (``| head``) no traceback.

A robot package's command line (``hybridkit-snake``, ``hybridkit-rover``) uses them so
that every command behaves, and refuses the same inputs, with the same words.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from hybridkit.errors import ConfigurationError, HybridkitError


def positive_seconds(text: str) -> float:
    """``--duration``: a finite number of seconds > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text!r}")
    return value


def udp_port(text: str) -> int:
    """``--mocap-stream``: a UDP port number, 1 to 65535 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a UDP port from 1 to 65535, got {text!r}")
    return value


def output_folder(text: str) -> Path:
    """``--out``: a non-empty path (argparse type);
    [`prepare_output`][hybridkit.command_line.prepare_output] checks it."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder path, got an empty string")
    return Path(text)


def prepare_output(folder: Path) -> Path:
    """Create ``folder`` and prove it writable, before any work is done.

    Raises:
        ConfigurationError: naming ``--out``, if it is a file or cannot be written.
    """
    if folder.exists() and not folder.is_dir():
        raise ConfigurationError("--out", f"{folder} is a file, expected a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise ConfigurationError(
            "--out", f"cannot write into {folder}: {error.strerror or error}"
        ) from error
    return folder


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown, but not the ``None`` of an option that has none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def _version(distribution: str) -> str:
    try:
        own = metadata.version(distribution)
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
        own = "unknown"
    if distribution == "hybridkit":
        return f"%(prog)s {own}"
    try:
        core = metadata.version("hybridkit")
    except metadata.PackageNotFoundError:  # pragma: no cover
        core = "unknown"
    return f"%(prog)s {own} (hybridkit {core})"


def command_parser(
    prog: str, description: str | None, distribution: str
) -> argparse.ArgumentParser:
    """The top parser of a command line: ``--version`` of ``distribution``, ``-q`` and
    ``-v``, defaults shown in every help."""
    main = argparse.ArgumentParser(prog=prog, description=description, formatter_class=_Formatter)
    main.add_argument("--version", action="version", version=_version(distribution))
    loudness = main.add_mutually_exclusive_group()
    loudness.add_argument(
        "-q", "--quiet", action="store_true", help="print errors only: no progress, no summary"
    )
    loudness.add_argument(
        "-v", "--verbose", action="store_true", help="also print what runs where and why"
    )
    return main


def add_command(commands: Any, name: str, help: str) -> argparse.ArgumentParser:
    """A subcommand of ``commands`` (``add_subparsers()``), its help showing defaults."""
    parser: argparse.ArgumentParser = commands.add_parser(
        name, help=help, description=help, formatter_class=_Formatter
    )
    return parser


def verbosity(arguments: argparse.Namespace) -> int:
    """-1 with ``--quiet``, 1 with ``--verbose``, else 0."""
    if getattr(arguments, "quiet", False):
        return -1
    return 1 if getattr(arguments, "verbose", False) else 0


def named_file(text: str, bundled: Callable[[str], Path], names: Iterable[str]) -> Path:
    """A file, or the name of one a package bundles (``bundled(name)``; a folder of that
    name does not hide it).

    Raises:
        ConfigurationError: when it is neither, naming the bundled files.
    """
    candidate = Path(text)
    if candidate.is_file():
        return candidate
    if not candidate.suffix and bundled(text).is_file():
        return bundled(text)
    if candidate.exists():
        raise ConfigurationError(text, "is a folder, expected a file or a bundled name")
    raise ConfigurationError(
        text, f"no such file, nor a bundled one; bundled: {', '.join(sorted(names))}"
    )


def run_command(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` with ``parser`` and run the command's ``handler`` (set with
    ``set_defaults(handler=...)``); return the exit status.

    A [`HybridkitError`][hybridkit.errors.HybridkitError] is printed as one line,
    ``<prog>: error: <message>``, with status 2 (argparse's for a bad argument); a
    reader that left the pipe (``... | head``) ends the command quietly with status 0.
    """
    arguments = parser.parse_args(argv)
    try:
        status: int = arguments.handler(arguments)
    except HybridkitError as error:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader left: say nothing more to it
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return status
