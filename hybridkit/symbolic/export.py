r"""Exporting a derived model: typeset (LaTeX, Markdown) or as portable code (C99, Python).

[`export_model`][hybridkit.symbolic.export.export_model] writes, for a
[`KinematicModel`][hybridkit.symbolic.model.KinematicModel] named ``NAME`` (its
identifier form, ``snake-6`` becoming ``snake_6``):

- ``latex``: ``NAME.tex``, eq. (1) one row per constraint in compact form
  ([`hybridkit.symbolic.simplify`][hybridkit.symbolic.simplify]), then the non-zero
  entries of ``dA/dq``;
- ``markdown``: ``NAME.md``, the same as tables;
- ``c``: ``NAME.h`` and ``NAME.c``, C99 with no allocation and no dependency but
  ``<math.h>``. ``q`` is ``(w, phi)`` in declaration order. Every matrix is row-major
  (the last index fastest): ``A[i * N_W + j]``, ``B[i * N_PHI + k]`` and
  ``dA_dq[(i * N_W + j) * N_Q + k]``. Common subexpressions are shared within each
  function:
  - ``void NAME_matrices(const double q[N_Q], double A[M * N_W], double B[M * N_PHI])``;
  - ``void NAME_matrices_with_derivative(q, A, B, double dA_dq[M * N_W * N_Q])``;
  - ``double NAME_FUNCTION(const double q[N_Q], const double p[N_P], double
    gradient[N_Q])`` per exported scalar function (its value, and its gradient over
    ``q``);
- ``python``: ``NAME.py``, which needs numpy only. It holds ``matrices(q)``,
  ``matrices_with_derivative(q)``, the geometry, and ``FUNCTION_value_and_gradient(q,
  p)``, each also as ``*_batch`` over ``(n_q, N)`` columns; it is the code hybridkit
  itself runs.

The code formats print the same common-subexpression elimination as the compiled model
([`hybridkit.symbolic.codegen`][hybridkit.symbolic.codegen]), so all three agree to
rounding.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import sympy as sp

from hybridkit.errors import ModelDefinitionError, ParameterError
from hybridkit.symbolic.codegen import Output, generate_c_function, generate_function
from hybridkit.symbolic.simplify import compact_constraints
from hybridkit.symbolic.typeset import latex_document, markdown_document

if TYPE_CHECKING:
    from hybridkit.symbolic.model import KinematicModel

ExportFormat = Literal["latex", "markdown", "c", "python"]
EXPORT_FORMATS: tuple[ExportFormat, ...] = ("latex", "markdown", "c", "python")


@dataclass(frozen=True)
class ExportedFunction:
    """A scalar function of the coordinates to export with its gradient.

    Args:
        name: An identifier (``inverse_distance``).
        expression: A sympy expression in the model's coordinates and ``parameters``.
        parameters: Run-time parameters (an obstacle's position), passed as ``p``.
    """

    name: str
    expression: sp.Expr
    parameters: tuple[sp.Symbol, ...] = field(default=())


def identifier(name: str) -> str:
    """``name`` as a C and Python identifier: other characters become ``_``."""
    text = re.sub(r"\W", "_", name)
    return text if re.match(r"[A-Za-z_]", text) else f"_{text}"


def export_model(
    model: KinematicModel,
    format: ExportFormat,
    directory: Path | str,
    functions: Sequence[ExportedFunction] = (),
) -> tuple[Path, ...]:
    """Write ``model`` (and ``functions``) in ``format`` into ``directory``; return the files.

    Raises:
        ParameterError: for an unknown format.
        ModelDefinitionError: for an invalid model, or a function using other symbols
            than the coordinates and its parameters.
    """
    if format not in EXPORT_FORMATS:
        raise ParameterError(f"format {format!r} is unknown; expected one of {EXPORT_FORMATS}")
    _check_functions(model, functions)
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    stem = identifier(model.name)
    derived = model.derive()
    names = [c.name for c in model.constraints]
    if format in ("latex", "markdown"):
        readable = compact_constraints(derived, model.q)
        write = latex_document if format == "latex" else markdown_document
        path = folder / f"{stem}.{'tex' if format == 'latex' else 'md'}"
        path.write_text(write(model.name, readable, model.w, model.phi, names))
        return (path,)
    if format == "python":
        path = folder / f"{stem}.py"
        path.write_text(_python_module(model, functions))
        return (path,)
    header, source = _c_files(model, derived, functions, stem)
    (folder / f"{stem}.h").write_text(header)
    (folder / f"{stem}.c").write_text(source)
    return folder / f"{stem}.h", folder / f"{stem}.c"


def _check_functions(model: KinematicModel, functions: Sequence[ExportedFunction]) -> None:
    problems = []
    known = set(model.q)
    for function in functions:
        stray = sp.sympify(function.expression).free_symbols - known - set(function.parameters)
        if stray:
            problems.append(
                f"function {function.name!r} uses {sorted(map(str, stray))}, which are neither "
                f"coordinates nor its parameters {[str(p) for p in function.parameters]}"
            )
        if identifier(function.name) != function.name:
            problems.append(f"function name {function.name!r} is not an identifier")
    if problems:
        raise ModelDefinitionError(problems)


def _function_outputs(model: KinematicModel, function: ExportedFunction) -> list[Output]:
    expression = sp.sympify(function.expression)
    gradient = [sp.diff(expression, s) for s in model.q]
    return [Output.scalar(expression), Output.from_array(gradient)]


def _python_module(model: KinematicModel, functions: Sequence[ExportedFunction]) -> str:
    from hybridkit.symbolic.compiled_model import generate_model_source

    q = ", ".join(map(str, model.q))
    docstring = (
        f'"""{model.name}: eq. (1) A(q) w\' = B(q) phi\', exported by hybridkit.\n\n'
        "Needs numpy only.\n"
        f"q = ({q}). matrices(q) -> (A, B); matrices_with_derivative(q) -> (A, B, dA/dq)\n"
        "with dA/dq[i, j, k] = d A[i, j] / d q[k]; *_batch forms take q of shape (n_q, N).\n"
        f"Constraint rows: {', '.join(c.name for c in model.constraints)}.\n"
        '"""\n\n'
    )
    parts = [docstring, generate_model_source(model)]
    for function in functions:
        arguments = [("q", model.q), ("p", function.parameters)]
        generated = generate_function(
            f"{function.name}_value_and_gradient", arguments, _function_outputs(model, function)
        )
        parts.extend(source + "\n" for source in generated.values())
    return "".join(parts)


def _c_files(
    model: KinematicModel,
    derived: object,
    functions: Sequence[ExportedFunction],
    stem: str,
) -> tuple[str, str]:
    from hybridkit.symbolic.constraints import SymbolicConstraints

    if not isinstance(derived, SymbolicConstraints):  # pragma: no cover - derive's type
        raise ModelDefinitionError([f"cannot export {model.name!r}"])
    n_w, n_phi, m = len(model.w), len(model.phi), len(model.constraints)
    n_q = n_w + n_phi
    arguments = [("q", model.q)]
    A, B, dA = (Output.from_array(x) for x in (derived.A, derived.B, derived.dA_dq))
    macro = stem.upper()
    prototypes, definitions = [], []
    for name, outputs in (
        ("matrices", [("A", A), ("B", B)]),
        ("matrices_with_derivative", [("A", A), ("B", B), ("dA_dq", dA)]),
    ):
        prototype, definition = generate_c_function(f"{stem}_{name}", arguments, outputs)
        prototypes.append(prototype)
        definitions.append(definition)
    for function in functions:
        value, gradient = _function_outputs(model, function)
        prototype, definition = generate_c_function(
            f"{stem}_{function.name}",
            [("q", model.q), ("p", function.parameters)],
            [("value", value), ("gradient", gradient)],
            returns_first_scalar=True,
        )
        prototypes.append(prototype)
        definitions.append(definition)
    q_names = ", ".join(map(str, model.q))
    rows = ", ".join(c.name for c in model.constraints)
    header = "\n".join(
        [
            f"/* {model.name}: eq. (1) A(q) w' = B(q) phi', exported by hybridkit (C99).",
            f" * q = ({q_names}); constraint rows: {rows}.",
            " * Row-major: A[i * N_W + j], B[i * N_PHI + k], dA_dq[(i * N_W + j) * N_Q + k]",
            " * (dA_dq = d A[i][j] / d q[k]). The caller owns every array; nothing is allocated.",
            " */",
            f"#ifndef {macro}_H",
            f"#define {macro}_H",
            "",
            f"#define {macro}_N_W {n_w}",
            f"#define {macro}_N_PHI {n_phi}",
            f"#define {macro}_N_Q {n_q}",
            f"#define {macro}_N_CONSTRAINTS {m}",
            "",
            *prototypes,
            *(
                f"/* {f.name}: value returned, gradient over q written; p = "
                f"({', '.join(map(str, f.parameters))}) */"
                for f in functions
            ),
            "",
            f"#endif /* {macro}_H */",
            "",
        ]
    )
    source = f'#include <math.h>\n\n#include "{stem}.h"\n\n' + "\n".join(definitions)
    return header, source
