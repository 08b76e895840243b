"""The prediction of eq. (13): how a candidate is predicted (:mod:`.settings`), what it
found (:mod:`.outcome`), the instants it is sampled at (:mod:`.timeline`) and the numpy
reference that predicts many candidates at once (:mod:`.batch`).

The compiled form of the same prediction is :mod:`hybridkit.kernels`, which imports these
modules; :mod:`hybridkit.backend` chooses between them. Nothing here imports either.
"""
