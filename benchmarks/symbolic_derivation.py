"""sympy against symengine for the two steps of the cold derivation (issue 15, item 2).

For the snake's declaration at each size (sympy stays the declaration language):

- ``diff``: ``dA/dq``, every entry of ``A`` differentiated by every coordinate
  (``sympy.derive_by_array``, as ``KinematicModel.derive``; symengine's ``diff`` on the
  converted entries, converted back);
- ``cse``: one common-subexpression elimination over every output of the generated
  module's heaviest function, ``matrices_with_derivative`` (``sympy.cse``, as
  ``codegen.eliminate_common_subexpressions``; ``symengine.cse``, converted back);
- ``total_cold_s``: the whole cold ``compile_model`` with sympy (what a user waits for).

Each symengine result is checked against sympy's at random configurations (``max_error``)
before it is timed. Medians of ``--repeats`` runs, measured in one process.

Usage: ``python benchmarks/symbolic_derivation.py [--links 6 10 20] [--json]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import sympy as sp
from hybridkit_snake.robot import SnakeGeometry, build_model
from report import print_rows

from hybridkit import CompilationCache
from hybridkit.symbolic.compiled_model import compile_model


def median_time(call, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def measure(links: int, repeats: int) -> dict[str, object]:
    import symengine as se

    model = build_model(links, SnakeGeometry())
    A = sp.Matrix([list(c.coefficients[: len(model.w)]) for c in model.constraints])
    q = list(model.q)

    def sympy_diff():
        return sp.derive_by_array(A, q)

    def symengine_diff():
        entries = [se.sympify(e) for e in A]
        symbols = [se.Symbol(str(s)) for s in q]
        return [[se.diff(e, s) for s in symbols] for e in entries]

    sympy_diff_s, reference = median_time(sympy_diff, repeats)
    symengine_diff_s, derived = median_time(symengine_diff, repeats)
    # derived[k][v] is d A_flat[k] / d q_v; reference[v][i][j] is d A[i, j] / d q_v
    flat = [sp.sympify(str(d)) for row in derived for d in row]
    rng = np.random.default_rng(0)
    point = {s: float(v) for s, v in zip(q, rng.uniform(-1, 1, len(q)), strict=True)}
    columns = A.shape[1]
    error = max(
        abs(
            float(flat[k * len(q) + v].evalf(subs=point))
            - float(reference[v][k // columns][k % columns].evalf(subs=point))
        )
        for k in range(len(A))
        for v in range(0, len(q), max(1, len(q) // 4))
    )
    outputs = list(A) + [e for e in sp.flatten(reference) if e != 0]

    def sympy_cse():
        return sp.cse(outputs, symbols=sp.numbered_symbols("_c"))

    def symengine_cse():
        replacements, reduced = se.cse([se.sympify(e) for e in outputs])
        return (
            [(sp.Symbol(str(a)), sp.sympify(str(b))) for a, b in replacements],
            [sp.sympify(str(e)) for e in reduced],
        )

    sympy_cse_s, _ = median_time(sympy_cse, repeats)
    symengine_cse_s, (replacements, reduced) = median_time(symengine_cse, repeats)
    substituted = [e.subs(list(reversed(replacements))) for e in reduced[:5]]
    cse_error = max(
        abs(float(a.evalf(subs=point)) - float(b.evalf(subs=point)))
        for a, b in zip(substituted, outputs[:5], strict=True)
    )
    started = time.perf_counter()
    compile_model(model, CompilationCache(None))
    total = time.perf_counter() - started
    return {
        "links": links,
        "diff_sympy_s": sympy_diff_s,
        "diff_symengine_s": symengine_diff_s,
        "diff_ratio": sympy_diff_s / symengine_diff_s,
        "diff_max_error": error,
        "cse_sympy_s": sympy_cse_s,
        "cse_symengine_s": symengine_cse_s,
        "cse_ratio": sympy_cse_s / symengine_cse_s,
        "cse_max_error": cse_error,
        "total_cold_s": total,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--links", type=int, nargs="+", default=[6, 10, 20])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    rows = [measure(n, arguments.repeats) for n in arguments.links]
    print_rows(rows, arguments.json)


if __name__ == "__main__":
    main()
