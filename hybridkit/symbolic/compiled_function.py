r"""Compiled scalar functions of ``q`` and their exact gradients.

User cost terms (for instance the obstacle term of eq. (9)) are written as one sympy
expression $f(q, p)$ of the coordinates and of run-time parameters $p$ (an obstacle's
position).
[`compile_scalar_function`][hybridkit.symbolic.compiled_function.compile_scalar_function]
differentiates it symbolically and compiles value and gradient together with the same
code generator and cache as the model, so the gradient $\eta$ of eq. (5) is analytic,
never a finite difference.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import sympy as sp

from hybridkit.errors import ModelDefinitionError
from hybridkit.symbolic.cache import CompilationCache, cache_key, load_namespace
from hybridkit.symbolic.codegen import (
    MODULE_HEADER,
    Output,
    TrigonometricTable,
    eliminate_common_subexpressions,
    generate_function,
    print_function,
)
from hybridkit.symbolic.differentiation import jacobian
from hybridkit.validation import FloatArray


def compile_scalar_function(
    name: str,
    expression: sp.Expr,
    q: Sequence[sp.Symbol],
    parameters: Sequence[sp.Symbol] = (),
    cache: CompilationCache | None = None,
) -> CompiledScalarFunction:
    """Compile ``expression`` and its gradient with respect to ``q``.

    Args:
        name: A name for messages.
        expression: A sympy expression in ``q`` and ``parameters`` only.
        q: The coordinates, in the order of the gradient.
        parameters: Run-time parameters, passed as a vector at each call.
        cache: Compilation cache; the default one if omitted.

    Raises:
        ModelDefinitionError: if the expression uses other symbols.
    """
    expression = sp.sympify(expression)
    q, parameters = tuple(q), tuple(parameters)
    stray = expression.free_symbols - set(q) - set(parameters)
    if stray:
        raise ModelDefinitionError(
            [
                f"function {name!r} uses {sorted(map(str, stray))}, which are neither "
                f"coordinates {[str(s) for s in q]} nor parameters {[str(s) for s in parameters]}"
            ]
        )
    store = cache if cache is not None else CompilationCache.default()
    declaration = (
        f"function {name}: {sp.srepr(expression)} q={sp.srepr(q)} p={sp.srepr(parameters)}"
    )
    key = cache_key(declaration)
    source = store.get(key)
    if source is None:
        gradient = jacobian([expression], q)[0]
        arguments = [("q", q), ("p", parameters)]
        outputs = [Output.scalar(expression), Output.from_array(gradient)]
        eliminated = eliminate_common_subexpressions(arguments, outputs)
        table = TrigonometricTable.of([eliminated])
        functions = [
            print_function("value_and_gradient", arguments, outputs, eliminated, "scalar"),
            print_function("value_and_gradient_batch", arguments, outputs, eliminated, "batch"),
            *generate_function("value", arguments, outputs[:1]).values(),
        ]
        kernel = table.table_kernel(arguments) + print_function(
            "value_and_gradient_kernel", arguments, outputs, eliminated, "kernel", True, table
        )
        source = (
            MODULE_HEADER
            + "".join(text + "\n" for text in functions)
            + f"TRIG_ARGUMENTS = {table.names()!r}\n"
            + f"KERNEL_SOURCE = {kernel!r}\n"
        )
        store.put(key, source)
    return CompiledScalarFunction(name, source, key, len(q), len(parameters))


def compile_scalar_recipe(
    recipe: str,
    name: str,
    build: Callable[[], tuple[sp.Expr, Sequence[sp.Symbol], Sequence[sp.Symbol]]],
    cache: CompilationCache | None = None,
) -> CompiledScalarFunction:
    """[`compile_scalar_function`][hybridkit.symbolic.compiled_function.compile_scalar_function]
    of ``build()``'s (expression, q, parameters), without calling ``build`` when
    ``recipe`` is known to the cache.

    ``recipe`` must determine the expression completely (see
    [`hybridkit.symbolic.compiled_model.compile_recipe`][hybridkit.symbolic.compiled_model.compile_recipe]).
    """
    store = cache if cache is not None else CompilationCache.default()
    known = store.lookup_recipe(recipe)
    if known is not None:
        n_q, n_parameters = known.record.get("n_q"), known.record.get("n_parameters")
        if isinstance(n_q, int) and isinstance(n_parameters, int):
            return CompiledScalarFunction(name, known.source, known.key, n_q, n_parameters)
    expression, q, parameters = build()
    compiled = compile_scalar_function(name, expression, q, parameters, store)
    store.put_recipe(
        recipe,
        {"key": compiled.key, "n_q": compiled.n_q, "n_parameters": compiled.n_parameters},
    )
    return compiled


class CompiledScalarFunction:
    """A compiled $f(q, p)$ with its gradient $\\partial f/\\partial q$.

    Calls take ``q`` (float array ``(n_q,)``) and ``p`` (float array ``(n_p,)``); the
    batch forms take ``(n_q, N)`` and ``(n_p, N)`` and return arrays over ``N``.
    """

    def __init__(self, name: str, source: str, key: str, n_q: int, n_parameters: int) -> None:
        self.name = name
        self.source = source
        self.key = key
        self.n_q = n_q
        self.n_parameters = n_parameters
        namespace = load_namespace(source, f"<hybridkit function {name} {key}>")
        self._value: Any = namespace["value"]
        self._value_and_gradient: Any = namespace["value_and_gradient"]
        self._value_batch: Any = namespace["value_batch"]
        self._value_and_gradient_batch: Any = namespace["value_and_gradient_batch"]
        self.kernel_source: str = str(namespace.get("KERNEL_SOURCE", ""))
        """``value_and_gradient_kernel(q, p, trig, gradient) -> value`` and
        ``trig_table_kernel(q, p, trig)``, plain Python for numba: the kernel reads its
        sines and cosines from ``trig``, the table of ``trig_arguments``
        ([`TrigonometricTable`][hybridkit.symbolic.codegen.TrigonometricTable]), which a
        model's kernels share where their table holds them."""
        self.trig_arguments: tuple[str, ...] = tuple(
            str(name)
            for name in namespace.get("TRIG_ARGUMENTS", ())  # type: ignore[attr-defined]
        )
        """The arguments of the kernel's table of sines and cosines, as text."""

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            CompiledScalarFunction,
            (self.name, self.source, self.key, self.n_q, self.n_parameters),
        )

    def value(self, q: FloatArray, p: FloatArray) -> float:
        """``f(q, p)``."""
        return float(self._value(q, p))

    def value_and_gradient(self, q: FloatArray, p: FloatArray) -> tuple[float, FloatArray]:
        """``(f(q, p), df/dq)``."""
        value, gradient = self._value_and_gradient(q, p)
        return float(value), gradient

    def value_batch(self, q: FloatArray, p: FloatArray) -> FloatArray:
        """``f`` for ``N`` columns of ``q`` and ``p``."""
        result: FloatArray = self._value_batch(q, p)
        return result

    def value_and_gradient_batch(
        self, q: FloatArray, p: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(f, df/dq)`` for ``N`` columns: shapes ``(N,)`` and ``(N, n_q)``."""
        value, gradient = self._value_and_gradient_batch(q, p)
        return value, gradient
