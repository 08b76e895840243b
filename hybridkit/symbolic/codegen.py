"""Turning sympy expressions into plain Python/numpy source code.

Every output of one generated function shares one common-subexpression elimination
(``sympy.cse``), so the trigonometry of a long kinematic chain is evaluated once. Two
flavours are generated from the same expressions:

- ``scalar``: ``q`` is one configuration, shape ``(n_q,)``; scalar maths through the
  :mod:`math` module (much faster than numpy ufuncs on Python floats);
- ``batch``: ``q`` has shape ``(n_q, N)``; numpy ufuncs, outputs gain a leading axis ``N``.

Floats are printed with ``repr`` so the generated code reproduces every double exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import sympy as sp
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

Flavour = Literal["scalar", "batch"]


class _ScalarPrinter(PythonCodePrinter):  # type: ignore[misc]
    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))


class _BatchPrinter(NumPyPrinter):  # type: ignore[misc]
    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))


@dataclass(frozen=True)
class Output:
    """One array a generated function returns.

    Attributes:
        shape: The array's shape (``()`` for a scalar).
        entries: Its non-zero entries, by index.
    """

    shape: tuple[int, ...]
    entries: Mapping[tuple[int, ...], sp.Expr]

    @classmethod
    def from_array(cls, array: sp.Matrix | sp.Array | Sequence[sp.Expr]) -> Output:
        """Collect the non-zero entries of a sympy matrix or array (or a flat list)."""
        items: dict[tuple[int, ...], Any]
        if isinstance(array, sp.MatrixBase):
            shape: tuple[int, ...] = tuple(array.shape)
            items = {(i, j): array[i, j] for i in range(shape[0]) for j in range(shape[1])}
        elif isinstance(array, sp.NDimArray):
            shape = tuple(array.shape)
            items = {}
            for flat, value in enumerate(sp.flatten(array.tolist()) if shape else [array[()]]):
                index: list[int] = []
                remainder = flat
                for size in reversed(shape):
                    index.insert(0, remainder % size)
                    remainder //= size
                items[tuple(index)] = value
        else:
            values = list(array)
            shape = (len(values),)
            items = {(i,): v for i, v in enumerate(values)}
        return cls(shape, {k: sp.sympify(v) for k, v in items.items() if sp.sympify(v) != 0})

    @classmethod
    def scalar(cls, expr: sp.Expr) -> Output:
        """A scalar output."""
        return cls((), {(): sp.sympify(expr)})


def generate_function(
    function_name: str,
    arguments: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: Sequence[Output],
    flavours: Sequence[Flavour] = ("scalar", "batch"),
) -> dict[Flavour, str]:
    """Return the source of ``def function_name(arg, ...)`` computing ``outputs``.

    One common-subexpression elimination serves every flavour; the batch function is
    named ``function_name + "_batch"``.

    Args:
        function_name: Name of the generated (scalar) function.
        arguments: For each positional argument, its name and the symbols it unpacks to
            (one entry of the argument vector each).
        outputs: What the function returns: one array, or a tuple when several.
        flavours: Which of ``"scalar"`` and ``"batch"`` to generate.
    """
    renaming: dict[sp.Symbol, sp.Symbol] = {}
    for name, symbols in arguments:
        renaming.update(
            zip(symbols, [sp.Symbol(f"{name}_{i}") for i in range(len(symbols))], strict=True)
        )
    keys = [(k, index) for k, out in enumerate(outputs) for index in out.entries]
    expressions = [outputs[k].entries[index].xreplace(renaming) for k, index in keys]
    replacements, reduced = sp.cse(expressions, symbols=sp.numbered_symbols("_c"))
    return {
        flavour: _print_function(
            function_name if flavour == "scalar" else f"{function_name}_batch",
            arguments,
            outputs,
            keys,
            replacements,
            reduced,
            flavour,
        )
        for flavour in flavours
    }


def _print_function(
    function_name: str,
    arguments: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: Sequence[Output],
    keys: list[tuple[int, tuple[int, ...]]],
    replacements: list[tuple[sp.Symbol, sp.Expr]],
    reduced: list[sp.Expr],
    flavour: Flavour,
) -> str:
    printer = (
        _ScalarPrinter({"fully_qualified_modules": True})
        if flavour == "scalar"
        else _BatchPrinter()
    )
    lines = [f"def {function_name}({', '.join(name for name, _ in arguments)}):"]
    for name, symbols in arguments:
        if symbols:
            unpack = f"{name}.tolist()" if flavour == "scalar" else name
            targets = ", ".join(f"{name}_{i}" for i in range(len(symbols)))
            comma = "," if len(symbols) == 1 else ""
            lines.append(f"    {targets}{comma} = {unpack}")
    for symbol, expr in replacements:
        lines.append(f"    {symbol} = {printer.doprint(expr)}")
    if flavour == "batch":
        lines.append(f"    _n = numpy.shape({arguments[0][0]})[-1]")
    by_key = dict(zip(keys, reduced, strict=True))
    returned = []
    for k, out in enumerate(outputs):
        if out.shape == ():
            text = printer.doprint(by_key.get((k, ()), sp.Integer(0)))
            if flavour == "batch":
                text = f"numpy.broadcast_to({text}, (_n,)).astype(float)"
            else:
                text = f"float({text})"
            lines.append(f"    _out{k} = {text}")
        else:
            shape = out.shape if flavour == "scalar" else ("_n", *out.shape)
            lines.append(f"    _out{k} = numpy.zeros(({', '.join(str(s) for s in shape)},))")
            prefix = "" if flavour == "scalar" else ":, "
            for (kk, index), value in by_key.items():
                if kk == k:
                    subscript = prefix + ", ".join(str(i) for i in index)
                    lines.append(f"    _out{k}[{subscript}] = {printer.doprint(value)}")
        returned.append(f"_out{k}")
    lines.append(f"    return {', '.join(returned)}")
    return "\n".join(lines) + "\n"


MODULE_HEADER = "import math\nimport numpy\n\n"
