"""Loading exported models: C through the system compiler and ctypes, Python by path."""

from __future__ import annotations

import ctypes
import importlib.util
import subprocess
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.ctypeslib import ndpointer

DOUBLES = ndpointer(np.float64, flags="C_CONTIGUOUS")
WARNINGS_AS_ERRORS = ["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"]


def build_c(source: Path, folder: Path) -> ctypes.CDLL:
    """Compile ``source`` warning-free into a shared library and load it."""
    library = folder / f"{source.stem}.so"
    command = [*WARNINGS_AS_ERRORS, "-shared", "-fPIC", str(source), "-o", str(library), "-lm"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    return ctypes.CDLL(str(library))


class CModel:
    """The exported C functions of a model named ``stem``, called with numpy arrays."""

    def __init__(self, library: ctypes.CDLL, stem: str, n_w: int, n_phi: int, m: int) -> None:
        self.n_w, self.n_phi, self.m = n_w, n_phi, m
        self._matrices = getattr(library, f"{stem}_matrices")
        self._matrices.argtypes = [DOUBLES] * 3
        self._matrices.restype = None
        self._derivative = getattr(library, f"{stem}_matrices_with_derivative")
        self._derivative.argtypes = [DOUBLES] * 4
        self._derivative.restype = None
        self.library, self.stem = library, stem

    def matrices(self, q):
        A, B = np.empty((self.m, self.n_w)), np.empty((self.m, self.n_phi))
        self._matrices(np.ascontiguousarray(q, dtype=float), A, B)
        return A, B

    def matrices_with_derivative(self, q):
        n_q = self.n_w + self.n_phi
        A, B = np.empty((self.m, self.n_w)), np.empty((self.m, self.n_phi))
        dA = np.empty((self.m, self.n_w, n_q))
        self._derivative(np.ascontiguousarray(q, dtype=float), A, B, dA)
        return A, B, dA

    def function(self, name: str, q, p):
        call = getattr(self.library, f"{self.stem}_{name}")
        call.argtypes = [DOUBLES, DOUBLES, DOUBLES]
        call.restype = ctypes.c_double
        gradient = np.empty(len(q))
        parameters = np.ascontiguousarray(p if len(p) else [0.0], dtype=float)
        value = call(np.ascontiguousarray(q, dtype=float), parameters, gradient)
        return value, gradient


def load_python(path: Path) -> ModuleType:
    """Import an exported Python module from its file (no hybridkit needed by it)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
