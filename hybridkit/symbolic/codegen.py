"""Turning sympy expressions into source code: one printer layer, several targets.

Every output of one generated function shares one common-subexpression elimination
([`eliminate_common_subexpressions`][hybridkit.symbolic.codegen.eliminate_common_subexpressions],
``sympy.cse``), so the trigonometry of a long kinematic chain is evaluated once. The
targets print the same eliminated expressions:

- Python ``scalar``: ``q`` is one configuration, shape ``(n_q,)``; scalar maths through
  the ``math`` module (much faster than numpy ufuncs on Python floats);
- Python ``batch``: ``q`` has shape ``(n_q, N)``; numpy ufuncs, outputs gain a leading
  axis ``N``;
- Python ``kernel``: ``q`` is one configuration; the arrays are written into output
  arguments (zeroed first) and only scalar outputs are returned, so the function
  allocates nothing; a half-integer power is printed through ``math.sqrt``. It is
  plain Python that numba compiles
  ([`hybridkit.kernels`][hybridkit.kernels]);
- C99 ([`generate_c_function`][hybridkit.symbolic.codegen.generate_c_function]): a
  ``void`` function of ``const double`` input arrays writing row-major output arrays,
  with no allocation.

A kernel may read its sines and cosines from a table several kernels share
([`TrigonometricTable`][hybridkit.symbolic.codegen.TrigonometricTable]), computed once
per state instead of once per kernel.

Floats are printed with ``repr`` (17 significant digits) so the generated code
reproduces every double exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

from hybridkit.errors import ParameterError

Flavour = Literal["scalar", "batch", "kernel"]

_ORDER = {"order": "none"}
"""Every printer writes a sum's terms and a product's factors in sympy's own canonical
order (``expr.args``: deterministic, from ``Basic.compare``) instead of sorting them for
reading (``as_ordered_terms``): the six-link snake's cold derivation 1.47 -> 1.01 s
with this alone (paired, one process)."""


class _ScalarPrinter(PythonCodePrinter):  # type: ignore[misc]
    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))


class _KernelPrinter(_ScalarPrinter):
    """The scalar printer, with half-integer powers through one ``math.sqrt``:
    ``x**(-3/2)`` is ``1/(x*math.sqrt(x))``, not a ``pow`` call (numba compiles ``pow``
    of a non-integer exponent to the C library's, several times slower than a square
    root and a multiplication)."""

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        base, exponent = expr.as_base_exp()
        if not (exponent.is_Rational and exponent.q == 2 and abs(exponent.p) > 1):
            return str(super()._print_Pow(expr, rational))
        whole = (abs(int(exponent.p)) - 1) // 2
        root = f"math.sqrt({self._print(base)})"
        power = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Pow"])
        magnitude = f"{power}**{whole}*{root}" if whole > 1 else f"{power}*{root}"
        return f"(1/({magnitude}))" if exponent.p < 0 else f"({magnitude})"


class _BatchPrinter(NumPyPrinter):  # type: ignore[misc]
    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))


class _CPrinter(C99CodePrinter):  # type: ignore[misc]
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
    kernel_zeroes_outputs: bool = True,
) -> dict[Flavour, str]:
    """Return the source of ``def function_name(arg, ...)`` computing ``outputs``.

    One common-subexpression elimination serves every flavour; the batch function is
    named ``function_name + "_batch"``, the kernel ``function_name + "_kernel"``.

    Args:
        function_name: Name of the generated (scalar) function.
        arguments: For each positional argument, its name and the symbols it unpacks to
            (one entry of the argument vector each).
        outputs: What the function returns: one array, or a tuple when several.
        flavours: Which of ``"scalar"``, ``"batch"`` and ``"kernel"`` to generate.
        kernel_zeroes_outputs: Whether the kernel zeroes its array outputs before it
            writes their entries that can be non-zero. False writes only those: the
            caller's arrays must hold zeros in the others (arrays zeroed once that only
            the kernel writes). A 10-link snake's ``A``, ``B``, ``dA/dq`` are 432
            entries, 234 of them ever non-zero; zeroing them was a third of the kernel.

    A kernel that reads a table of sines and cosines shared with other functions is
    printed from their eliminations with
    [`print_function`][hybridkit.symbolic.codegen.print_function] instead.
    """
    eliminated = eliminate_common_subexpressions(arguments, outputs)
    return {
        flavour: print_function(
            function_name if flavour == "scalar" else f"{function_name}_{flavour}",
            arguments,
            outputs,
            eliminated,
            flavour,
            kernel_zeroes_outputs,
        )
        for flavour in flavours
    }


Eliminated = tuple[
    list[tuple[int, tuple[int, ...]]], list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]
]


def eliminate_common_subexpressions(
    arguments: Sequence[tuple[str, Sequence[sp.Symbol]]], outputs: Sequence[Output]
) -> Eliminated:
    """One ``sympy.cse`` over every non-zero entry of ``outputs``, shared by every target.

    Each argument's symbols are renamed ``<name>_<i>`` (the ``i``-th entry of argument
    ``name``). Returns the ``(output, index)`` key of each entry, the temporaries
    ``_c0, _c1 ...`` in order, and the reduced entries.
    """
    renaming: dict[sp.Symbol, sp.Symbol] = {}
    for name, symbols in arguments:
        renaming.update(
            zip(symbols, [sp.Symbol(f"{name}_{i}") for i in range(len(symbols))], strict=True)
        )
    keys = [(k, index) for k, out in enumerate(outputs) for index in out.entries]
    expressions = [outputs[k].entries[index] for k, index in keys]
    replacements, reduced = sp.cse(expressions, symbols=sp.numbered_symbols("_c"))
    # renamed after the elimination, whose results are shallow: ``xreplace`` rebuilds a
    # tree without sharing its repeated subtrees, which on the outputs themselves (a
    # kinematic chain's) was a quarter of a cold derivation at n = 20
    renamed = [(symbol, expr.xreplace(renaming)) for symbol, expr in replacements]
    return keys, renamed, [expr.xreplace(renaming) for expr in reduced]


def generate_c_function(
    function_name: str,
    arguments: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: Sequence[tuple[str, Output]],
    returns_first_scalar: bool = False,
) -> tuple[str, str]:
    """A C99 function computing ``outputs``: its prototype and its definition.

    Arguments are ``const double name[len]``; each output is ``double name[size]``,
    row-major (the last index fastest), fully written (zeros included), so the caller
    allocates and the function never does. With ``returns_first_scalar`` the first
    output must be a scalar and is the function's ``double`` return value instead.
    Argument entries the expressions do not use are not read, and an unused argument
    is cast to ``void``, so the code compiles warning-free with ``-Wall -Wextra``.
    """
    keys, replacements, reduced = eliminate_common_subexpressions(
        arguments, [out for _, out in outputs]
    )
    printer = _CPrinter(_ORDER)
    used = _used_symbols(replacements, reduced)
    parameters = [f"const double {name}[{max(len(symbols), 1)}]" for name, symbols in arguments]
    returned = outputs[0][0] if returns_first_scalar else None
    for name, out in outputs:
        if name != returned:
            parameters.append(f"double {name}[{max(_size(out.shape), 1)}]")
    kind = "double" if returns_first_scalar else "void"
    prototype = f"{kind} {function_name}({', '.join(parameters)})"
    lines = [prototype, "{"]
    for name, symbols in arguments:
        names = [f"{name}_{i}" for i in range(len(symbols))]
        read = [n for n in names if sp.Symbol(n) in used]
        if not read:
            lines.append(f"    (void){name};")
        for i, local in enumerate(names):
            if local in {str(r) for r in read}:
                lines.append(f"    const double {local} = {name}[{i}];")
    for symbol, expr in replacements:
        lines.append(f"    const double {symbol} = {printer.doprint(expr)};")
    by_key = dict(zip(keys, reduced, strict=True))
    for k, (name, out) in enumerate(outputs):
        if name == returned:
            continue
        size = _size(out.shape)
        lines.append(f"    for (int i = 0; i < {size}; ++i) {{ {name}[i] = 0.0; }}")
        for (kk, index), value in by_key.items():
            if kk == k:
                lines.append(f"    {name}[{_flat(index, out.shape)}] = {printer.doprint(value)};")
    if returned is not None:
        lines.append(f"    return {printer.doprint(by_key.get((0, ()), sp.Integer(0)))};")
    lines.append("}")
    return prototype + ";", "\n".join(lines) + "\n"


def _used_symbols(
    replacements: list[tuple[sp.Symbol, sp.Expr]], reduced: list[sp.Expr]
) -> set[sp.Symbol]:
    """Every symbol the eliminated expressions read."""
    return set().union(
        *(e.free_symbols for _, e in replacements), *(e.free_symbols for e in reduced)
    )


def _size(shape: tuple[int, ...]) -> int:
    size = 1
    for extent in shape:
        size *= extent
    return size


def _flat(index: tuple[int, ...], shape: tuple[int, ...]) -> int:
    """Row-major position of ``index`` in an array of ``shape``."""
    flat = 0
    for i, extent in zip(index, shape, strict=True):
        flat = flat * extent + i
    return flat


def print_function(
    function_name: str,
    arguments: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: Sequence[Output],
    eliminated: Eliminated,
    flavour: Flavour,
    kernel_zeroes_outputs: bool = True,
    table: TrigonometricTable | None = None,
) -> str:
    """One flavour of [`generate_function`][hybridkit.symbolic.codegen.generate_function]
    from its elimination (so that several functions can share one table between their
    elimination and their printing); a kernel with a ``table`` reads its sines and
    cosines from it (its argument ``trig``, after ``arguments``).

    Raises:
        ParameterError: if the table lacks a sine or cosine the kernel has.
    """
    keys, replacements, reduced = eliminated
    if flavour == "kernel":
        return _print_kernel(
            function_name,
            arguments,
            outputs,
            keys,
            replacements,
            reduced,
            kernel_zeroes_outputs,
            table,
        )
    printer = (
        _ScalarPrinter({"fully_qualified_modules": True, **_ORDER})
        if flavour == "scalar"
        else _BatchPrinter(_ORDER)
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


def _print_kernel(
    function_name: str,
    arguments: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: Sequence[Output],
    keys: list[tuple[int, tuple[int, ...]]],
    replacements: list[tuple[sp.Symbol, sp.Expr]],
    reduced: list[sp.Expr],
    zeroes_outputs: bool = True,
    table: TrigonometricTable | None = None,
) -> str:
    """``def name(args..., _out0, ...)``: array outputs written in place, scalars returned.

    Only the argument entries the expressions use are read, so numba sees no dead loads.
    Unless ``zeroes_outputs`` is False, an array output is zeroed before its non-zero
    entries are written. With a ``table``, the argument ``trig`` follows ``args`` and
    the sines and cosines are read from it.
    """
    if table is not None:
        replacements, reduced = table.reading(replacements, reduced)
        arguments = [*arguments, (TRIG_ARGUMENT, table.symbols)]
    printer = _KernelPrinter({"fully_qualified_modules": True, **_ORDER})
    arrays = [k for k, out in enumerate(outputs) if out.shape != ()]
    parameters = [name for name, _ in arguments] + [f"_out{k}" for k in arrays]
    lines = [f"def {function_name}({', '.join(parameters)}):"]
    used = _used_symbols(replacements, reduced)
    for name, symbols in arguments:
        for i in range(len(symbols)):
            if sp.Symbol(f"{name}_{i}") in used:
                lines.append(f"    {name}_{i} = {name}[{i}]")
    for symbol, expr in replacements:
        lines.append(f"    {symbol} = {printer.doprint(expr)}")
    by_key = dict(zip(keys, reduced, strict=True))
    returned = []
    for k, out in enumerate(outputs):
        if out.shape == ():
            returned.append(f"float({printer.doprint(by_key.get((k, ()), sp.Integer(0)))})")
            continue
        if zeroes_outputs:
            lines.append(f"    _out{k}.fill(0.0)")
        for (kk, index), value in by_key.items():
            if kk == k:
                subscript = ", ".join(str(i) for i in index)
                lines.append(f"    _out{k}[{subscript}] = {printer.doprint(value)}")
    lines.append(f"    return {', '.join(returned) if returned else 'None'}")
    return "\n".join(lines) + "\n"


TRIG_ARGUMENT = "trig"
"""The name of a kernel's table argument
([`TrigonometricTable`][hybridkit.symbolic.codegen.TrigonometricTable])."""


class TrigonometricTable:
    """The sines and cosines several generated kernels share, computed once per state.

    Every kernel of a kinematic chain computes the same sines and cosines of its links'
    headings from ``q`` (ten pairs each at ten links; sharing them made the snake's
    decisions 1.11x faster, docs/performance.md). A table holds each argument's sine at
    ``2 i`` and cosine at ``2 i + 1``, in ``arguments``' order (sympy's sort of the
    arguments written out in the renamed symbols ``q_0, q_1 ...``, so two functions'
    tables name the same argument alike); ``table_kernel`` computes it, and the kernels
    printed with it read their sines and cosines from their argument ``trig`` instead.

    Build it from the eliminations of the functions that share it
    ([`of`][hybridkit.symbolic.codegen.TrigonometricTable.of]).
    """

    def __init__(self, arguments: Sequence[sp.Expr]) -> None:
        self.arguments: tuple[sp.Expr, ...] = tuple(arguments)
        self.symbols = [sp.Symbol(f"{TRIG_ARGUMENT}_{i}") for i in range(2 * len(self.arguments))]
        self._slots = {argument: i for i, argument in enumerate(self.arguments)}

    @classmethod
    def of(cls, eliminations: Sequence[Eliminated]) -> TrigonometricTable:
        """The table of every sine and cosine in ``eliminations``."""
        found: set[sp.Expr] = set()
        for _, replacements, reduced in eliminations:
            found.update(_trigonometric_arguments(replacements, reduced).values())
        return cls(sorted(found, key=sp.default_sort_key))

    @property
    def size(self) -> int:
        """Its length: two entries per argument."""
        return 2 * len(self.arguments)

    def names(self) -> list[str]:
        """Its arguments as text (``sympy.srepr``), to match another function's table."""
        return [sp.srepr(argument) for argument in self.arguments]

    def reading(
        self, replacements: list[tuple[sp.Symbol, sp.Expr]], reduced: list[sp.Expr]
    ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]:
        """The elimination with every sine and cosine read from the table (entries
        ``trig_<k>``), and without the temporaries nothing reads any more."""
        atoms = _trigonometric_arguments(replacements, reduced)
        missing = sorted({str(a) for a in atoms.values() if a not in self._slots})
        if missing:
            raise ParameterError(
                f"the table of sines and cosines holds no entry for the arguments {missing}: "
                "build it from every function that reads it (TrigonometricTable.of)"
            )
        lookup = {
            atom: self.symbols[2 * self._slots[argument] + (atom.func is sp.cos)]
            for atom, argument in atoms.items()
        }
        rewritten = [(symbol, expr.xreplace(lookup)) for symbol, expr in replacements]
        reduced = [expr.xreplace(lookup) for expr in reduced]
        live = set().union(*(expr.free_symbols for expr in reduced))
        kept = []
        for symbol, expr in reversed(rewritten):
            if symbol in live:
                kept.append((symbol, expr))
                live |= expr.free_symbols
        return kept[::-1], reduced

    def table_kernel(
        self, arguments: Sequence[tuple[str, Sequence[sp.Symbol]]], name: str = "trig_table"
    ) -> str:
        """``def <name>_kernel(args..., _out0)``: the table of ``arguments`` (named as
        the functions it serves name theirs) into ``_out0`` ``(size,)``."""
        renamed = [(n, [sp.Symbol(f"{n}_{i}") for i in range(len(s))]) for n, s in arguments]
        entries = [f(argument) for argument in self.arguments for f in (sp.sin, sp.cos)]
        output = Output((self.size,), {(i,): e for i, e in enumerate(entries) if e != 0})
        return generate_function(name, renamed, [output], ("kernel",), False)["kernel"]


def _trigonometric_arguments(
    replacements: list[tuple[sp.Symbol, sp.Expr]], reduced: list[sp.Expr]
) -> dict[sp.Expr, sp.Expr]:
    """Each sine and cosine of an elimination, with its argument written out in the
    arguments' symbols (the temporaries it reads substituted)."""
    definitions = dict(replacements)
    atoms: set[sp.Expr] = set()
    for expr in [*(e for _, e in replacements), *reduced]:
        atoms |= expr.atoms(sp.sin, sp.cos)
    needed: set[sp.Symbol] = set()  # the temporaries the arguments read, directly or not
    pending = [s for atom in atoms for s in atom.args[0].free_symbols if s in definitions]
    while pending:
        symbol = pending.pop()
        if symbol not in needed:
            needed.add(symbol)
            pending.extend(s for s in definitions[symbol].free_symbols if s in definitions)
    written: dict[sp.Symbol, sp.Expr] = {}
    for symbol, expr in replacements:  # in order: each reads only earlier ones
        if symbol in needed:
            written[symbol] = expr.xreplace(written)
    return {atom: atom.args[0].xreplace(written) for atom in atoms}


MODULE_HEADER = "import math\nimport numpy\n\n"
