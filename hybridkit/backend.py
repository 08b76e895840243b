"""Where each prediction of eq. (13) and each closed-loop evaluation runs: numpy or compiled.

The one place that chooses between the numpy reference (:mod:`hybridkit.prediction`) and
the compiled kernels (:mod:`hybridkit.kernels`); the schedulers and the running layer call
these functions and never the kernels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from hybridkit.errors import ParameterError
from hybridkit.kernels.prediction import compiled_predict_batch
from hybridkit.modes.space import Mode
from hybridkit.prediction.batch import predict_batch_numpy
from hybridkit.prediction.outcome import Prediction
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


def predict_batch(
    system: HybridSystem,
    q0: FloatArray,
    t0: float,
    modes: Sequence[Mode],
    settings: PredictionSettings,
    bound: float = math.inf,
    keep_trajectories: bool = False,
    source: Mode | None = None,
) -> tuple[Prediction, ...]:
    """Predict every mode of ``modes`` from ``(q0, t0)`` together
    (:mod:`hybridkit.prediction.batch`).

    ``source`` is the mode in force before the switch; with it, a system whose
    transitions take time predicts each candidate through its transition. Without
    trajectories the compiled path runs where ``system.backend`` allows.

    Returns one :class:`~hybridkit.prediction.outcome.Prediction` per mode, in order.

    Raises:
        ParameterError: with ``system.backend == "numba"`` when numba is missing or a part of the
            system has no compiled form (the message names it).
    """
    modes = tuple(modes)
    if not keep_trajectories and system.backend != "numpy" and modes:
        compiled = compiled_predict_batch(system, q0, t0, modes, settings, bound, source)
        if not isinstance(compiled, str):
            return compiled
        if system.backend == "numba":
            raise ParameterError(f"backend = 'numba' cannot compile this system: {compiled}")
    return predict_batch_numpy(system, q0, t0, modes, settings, bound, keep_trajectories, source)


def predict(
    system: HybridSystem,
    q0: FloatArray,
    t0: float,
    mode: Mode,
    settings: PredictionSettings,
    bound: float = math.inf,
    source: Mode | None = None,
) -> Prediction:
    """Predict ``mode`` alone from ``(q0, t0)``, keeping its trajectory (:func:`predict_batch`)."""
    return predict_batch(
        system, q0, t0, (mode,), settings, bound, keep_trajectories=True, source=source
    )[0]
