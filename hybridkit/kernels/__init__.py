"""The compiled prediction of eq. (13) and the compiled closed loop, beside the numpy path.

The numpy implementation stays the reference and the fallback. Every term of a system
offers its compiled form ([`hybridkit.compiled`][hybridkit.compiled]);
[`.plan`][hybridkit.kernels.plan] reads them into a plan,
[`.module_source`][hybridkit.kernels.module_source] composes the plan into one candidate
loop (the only generated code besides the model's own),
[`.compile`][hybridkit.kernels.compile] and [`.loading`][hybridkit.kernels.loading]
compile and load it, and [`.prediction`][hybridkit.kernels.prediction] and
[`.closed_loop`][hybridkit.kernels.closed_loop] run it.
[`hybridkit.backend`][hybridkit.backend] decides which path runs
([`hybridkit.HybridSystem.backend_report`][hybridkit.system.HybridSystem.backend_report]
says why); tests hold both paths to the same decisions.
"""
