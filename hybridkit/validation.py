"""Input checks shared by every module: shapes, finiteness, positivity.

They turn bad input into [`hybridkit.errors`][hybridkit.errors] exceptions that name the
value, instead of a traceback from deep inside numpy.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybridkit.errors import (
    DimensionError,
    MissingDependencyError,
    NonFiniteValueError,
    ParameterError,
)

FloatArray = NDArray[np.floating[Any]]
IntArray = NDArray[np.integer[Any]]
BoolArray = NDArray[np.bool_]


def as_vector(name: str, value: ArrayLike, size: int | None = None) -> FloatArray:
    """Return ``value`` as a finite 1-D float array, of length ``size`` if given."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise NonFiniteValueError(name, value) from error
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        expected = f"({size},)" if size is not None else "a 1-D array"
        raise DimensionError(name, expected, array.shape)
    if not np.isfinite(array).all():
        raise NonFiniteValueError(name, value)
    return array


def as_matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> FloatArray:
    """Return ``value`` as a finite float matrix of exactly ``shape``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise NonFiniteValueError(name, value) from error
    if array.shape != shape:
        raise DimensionError(name, str(shape), array.shape)
    if not np.isfinite(array).all():
        raise NonFiniteValueError(name, value)
    return array


def finite_float(name: str, value: float) -> float:
    """Return ``value`` as a finite float."""
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise NonFiniteValueError(name, value) from error
    if not math.isfinite(number):
        raise NonFiniteValueError(name, value)
    return number


def positive_float(name: str, value: float) -> float:
    """Return ``value`` as a finite float > 0."""
    number = finite_float(name, value)
    if number <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {value!r}")
    return number


def non_negative_float(name: str, value: float) -> float:
    """Return ``value`` as a finite float >= 0."""
    number = finite_float(name, value)
    if number < 0.0:
        raise ParameterError(f"{name} must be >= 0, got {value!r}")
    return number


def user_stacklevel() -> int:
    """The ``stacklevel`` for ``warnings.warn`` that points at the first frame outside
    hybridkit: the user's call (``simulate(...)``), not a module of the library. Call it
    from the function that warns."""
    package = os.path.dirname(os.path.abspath(__file__))
    frame = sys._getframe(1)
    level = 1
    while frame.f_back is not None and os.path.abspath(frame.f_code.co_filename).startswith(
        package
    ):
        frame = frame.f_back
        level += 1
    return level


def require_module(name: str, install: str, what: str = "this") -> ModuleType:
    """The module ``name``, imported; or
    [`MissingDependencyError`][hybridkit.errors.MissingDependencyError] saying that
    ``what`` needs it and to ``pip install install`` (an extra, such as
    ``"hybridkit[sweep]"``)."""
    try:
        return importlib.import_module(name)
    except ImportError as error:
        raise MissingDependencyError(
            f"{what} needs the {name.split('.')[0]} package, which is not installed: "
            f"pip install '{install}'"
        ) from error
