r"""Eq. (1) typeset: one equation per constraint, named, in LaTeX or Markdown.

Row ``i`` of $A(q)\,\dot w = B(q)\,\dot\phi$ is written out as $\sum_j A_{ij}\dot w_j =
\sum_k B_{ik}\dot\phi_k$ with the model's own symbol names (``theta_h`` prints as
$\theta_h$, its rate as $\dot\theta_h$), zero coefficients dropped, and the constraint's
declared name beside it. The non-zero entries of ``dA/dq`` follow, one per line.
Expressions come in as given: pass the compact form
([`hybridkit.symbolic.simplify`][hybridkit.symbolic.simplify]) for readable output.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from hybridkit.symbolic.constraints import SymbolicConstraints


def rate_symbol(symbol: sp.Symbol) -> sp.Symbol:
    """The symbol that prints as the time derivative of ``symbol`` (``\\dot\\theta_h``)."""
    base, underscore, rest = str(symbol).partition("_")
    return sp.Symbol(f"{base}dot{underscore}{rest}")


def row_equations(
    constraints: SymbolicConstraints, w: Sequence[sp.Symbol], phi: Sequence[sp.Symbol]
) -> list[str]:
    """The LaTeX of each row's equation ``A_i w' = B_i phi'``."""
    w_rates = [rate_symbol(s) for s in w]
    phi_rates = [rate_symbol(s) for s in phi]
    A, B = constraints.A, constraints.B
    return [
        f"{_linear(A.row(i), w_rates)} = {_linear(B.row(i), phi_rates)}" for i in range(A.shape[0])
    ]


def _linear(coefficients: sp.Matrix, rates: Sequence[sp.Symbol]) -> str:
    """``sum c_j rate_j`` in declaration order, zero terms dropped ("0" if all are)."""
    terms = [c * r for c, r in zip(coefficients, rates, strict=True) if c != 0]
    if not terms:
        return "0"
    return str(sp.latex(sp.Add(*terms, evaluate=False), order="none"))


def derivative_entries(
    constraints: SymbolicConstraints, w: Sequence[sp.Symbol], q: Sequence[sp.Symbol]
) -> list[tuple[int, str]]:
    """``(row, LaTeX of d A_ij / d q_k = value)`` for every non-zero entry of ``dA/dq``."""
    dA = constraints.dA_dq
    rows, columns, coordinates = dA.shape
    entries = []
    for i in range(rows):
        for j in range(columns):
            for k in range(coordinates):
                value = dA[i, j, k]
                if value != 0:
                    name = (
                        rf"\frac{{\partial A_{{{i + 1},{sp.latex(w[j])}}}}}"
                        rf"{{\partial {sp.latex(q[k])}}}"
                    )
                    entries.append((i, f"{name} = {sp.latex(value)}"))
    return entries


def _text(name: str) -> str:
    return r"\text{" + name.replace("_", r"\_") + "}"


def latex_document(
    title: str,
    constraints: SymbolicConstraints,
    w: Sequence[sp.Symbol],
    phi: Sequence[sp.Symbol],
    names: Sequence[str],
) -> str:
    """A LaTeX fragment (``amsmath``): eq. (1) row by row, then ``dA/dq``."""
    q = list(w) + list(phi)
    lines = [
        f"% {title}: A(q) w' = B(q) phi' (eq. (1)), one row per constraint; derived by hybridkit",
        rf"% w = ({', '.join(map(str, w))}), phi = ({', '.join(map(str, phi))})",
    ]
    equations = row_equations(constraints, w, phi)
    lines += _align(list(zip(names, equations, strict=True)))
    entries = derivative_entries(constraints, w, q)
    if entries:
        lines.append(r"% the non-zero entries of dA/dq, row by row")
        lines += _align([(names[row], entry) for row, entry in entries])
    return "\n".join(lines) + "\n"


def _align(rows: list[tuple[str, str]]) -> list[str]:
    """An ``align*`` block: one ``name: equation`` line per row."""
    body = [rf"  {_text(name)}:\quad & {equation}" for name, equation in rows]
    return [r"\begin{align*}", " \\\\\n".join(body), r"\end{align*}"]


def markdown_document(
    title: str,
    constraints: SymbolicConstraints,
    w: Sequence[sp.Symbol],
    phi: Sequence[sp.Symbol],
    names: Sequence[str],
) -> str:
    """A Markdown page: a table of the rows of eq. (1), then one of ``dA/dq``."""
    q = list(w) + list(phi)
    lines = [
        f"# {title}: $A(q)\\,\\dot w = B(q)\\,\\dot\\phi$ (eq. (1))",
        "",
        f"$w = ({', '.join(sp.latex(s) for s in w)})$, "
        f"$\\phi = ({', '.join(sp.latex(s) for s in phi)})$. One row per constraint.",
        "",
        "| constraint | row of eq. (1) |",
        "| --- | --- |",
    ]
    for name, equation in zip(names, row_equations(constraints, w, phi), strict=True):
        lines.append(f"| `{name}` | ${equation}$ |")
    entries = derivative_entries(constraints, w, q)
    if entries:
        lines += ["", "Non-zero entries of $\\partial A / \\partial q$:", ""]
        lines += ["| constraint | entry |", "| --- | --- |"]
        lines += [f"| `{names[row]}` | ${entry}$ |" for row, entry in entries]
    return "\n".join(lines) + "\n"
