"""Arguments every hybridkit command line checks up front, as argparse types.

``--duration`` is a finite positive number of seconds, a UDP port is 1 to 65535, and
``--out`` is a folder proven writable (:func:`prepare_output`) before any work, or any
motor, starts. A robot package's command line (``hybridkit-snake``, ``hybridkit-rover``)
uses them so that every command refuses the same inputs with the same words.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from hybridkit.errors import ConfigurationError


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
    """``--out``: a non-empty path (argparse type); :func:`prepare_output` checks it."""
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
