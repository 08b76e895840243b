"""Symbolic derivatives for the code generator, by symengine where it is installed.

sympy stays the declaration language; only the differentiation is handed over. On the
snake's declarations symengine's ``diff`` is 20-50x faster than sympy's, including the
conversion both ways (``benchmarks/symbolic_derivation.py``), and differentiation is
about a third of a cold 20-link derivation (profiled). The declaration's no-slip rows
are differentiated here too. symengine's results are converted back to sympy, and
any entry symengine cannot differentiate (one holding an unevaluated derivative) is
differentiated by sympy instead, so the answer is sympy's whatever is installed (a test
holds the two to equal values). Common-subexpression elimination stays with
``sympy.cse``: symengine's was 2.5x slower once its results are converted back.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp


def differentiator() -> str:
    """``"symengine <version>"`` when it is used, else ``"sympy"`` (cache keys name it:
    the two write the same derivatives in different forms, so different code)."""
    try:
        import symengine
    except ImportError:
        return "sympy"
    return f"symengine {symengine.__version__}"


def jacobian(expressions: Sequence[sp.Expr], symbols: Sequence[sp.Symbol]) -> list[list[sp.Expr]]:
    """``[[d e / d s for s in symbols] for e in expressions]``."""
    try:
        import symengine as se
    except ImportError:
        return [[sp.diff(e, s) for s in symbols] for e in expressions]
    variables = [se.sympify(s) for s in symbols]
    result = []
    for expression in expressions:
        try:
            converted = se.sympify(expression)
        except (TypeError, ValueError, RuntimeError):  # a function symengine lacks
            result.append([sp.diff(expression, s) for s in symbols])
            continue
        # symengine keeps names, not assumptions: map each name back to its symbol
        originals = {str(s): s for s in (*expression.free_symbols, *symbols)}
        row = []
        for variable, symbol in zip(variables, symbols, strict=True):
            derivative = sp.sympify(converted.diff(variable))
            if derivative.has(sp.Derivative, sp.Subs):
                derivative = sp.diff(expression, symbol)
            else:  # only the symbols that came back different (with assumptions lost):
                # ``xreplace`` rebuilds the whole tree, a seventh of a cold derivation
                # at n = 20 when every symbol came back equal
                lost = {
                    s: originals[str(s)]
                    for s in derivative.free_symbols
                    if str(s) in originals and originals[str(s)] != s
                }
                if lost:
                    derivative = derivative.xreplace(lost)
            row.append(derivative)
        result.append(row)
    return result
