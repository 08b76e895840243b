"""Compiled (numba) kernels generated from the symbolic model, beside the numpy path.

The numpy implementation stays the reference and the fallback. The predictions of
eq. (13) (:mod:`hybridkit.kernels.prediction`) and the closed loop an ODE plant
integrates (:mod:`hybridkit.kernels.closed_loop`) run compiled when the system's
``backend`` is ``"numba"`` or ``"auto"`` (the default) and every part of it has a
compiled form (:mod:`hybridkit.kernels.plan`); ``"auto"`` falls back to numpy otherwise,
and ``"numba"`` raises, naming the part. Tests hold both paths to the same decisions.
"""

from __future__ import annotations

from typing import Literal

Backend = Literal["auto", "numba", "numpy"]
BACKENDS: tuple[Backend, ...] = ("auto", "numba", "numpy")


def numba_available() -> bool:
    """Whether numba imports in this environment."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True
