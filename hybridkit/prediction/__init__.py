"""The prediction of eq. (13): how a candidate is predicted
([`.settings`][hybridkit.prediction.settings]), what it found
([`.outcome`][hybridkit.prediction.outcome]), the instants it is sampled at
([`.timeline`][hybridkit.prediction.timeline]) and the numpy reference that predicts
many candidates at once ([`.batch`][hybridkit.prediction.batch]).

The compiled form of the same prediction is [`hybridkit.kernels`][hybridkit.kernels],
which imports these modules; [`hybridkit.backend`][hybridkit.backend] chooses between
them. Nothing here imports either.
"""
