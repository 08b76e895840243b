"""The compiled prediction of eq. (13) and the compiled closed loop, beside the numpy path.

The numpy implementation stays the reference and the fallback. Every term of a system
offers its compiled form (:mod:`hybridkit.compiled`); :mod:`.plan` reads them into a
plan, :mod:`.module_source` composes the plan into one candidate loop (the only generated
code besides the model's own), :mod:`.compile` and :mod:`.loading` compile and load it,
and :mod:`.prediction` and :mod:`.closed_loop` run it. :mod:`hybridkit.backend` decides
which path runs (:meth:`hybridkit.HybridSystem.backend_report` says why); tests hold both
paths to the same decisions.
"""
