r"""The derived model of eq. (1) in compact trigonometric form, for people to read.

A no-slip row ``n(q) . dp/dq`` comes out of the derivation as sums of products of sines
and cosines of cumulative angles: ``sin(a) sin(b) L + cos(a) cos(b) L`` for every pair
of links. [`compact`][hybridkit.symbolic.simplify.compact] writes each such pair as one
term, ``L cos(a
- b)``, by sympy's product-to-sum rule (``sympy.simplify.fu.TR10i``), and removes
  ``sin^2 + cos^2`` (``TR5``). For the snake that gives the form of the paper: sums of
  link lengths times sines and cosines of sums of joint angles.

Two things make it fast enough for a 20-link chain (about 4.3 s for ``A`` and ``B``,
against 34 s for the rule on whole entries):

- every distinct trigonometric argument (a long sum of angles) is replaced by a fresh
  symbol while the rule runs, and restored afterwards;
- the rule is applied to small groups: terms that share their coefficient's magnitude
  and their set of angles, which is where a pair can combine.

[`compact_constraints`][hybridkit.symbolic.simplify.compact_constraints] applies it to
``A`` and ``B``, and differentiates the compact ``A`` for ``dA/dq``, which is then
compact too. [`canonical`][hybridkit.symbolic.simplify.canonical] is the independent
check: it expands every trigonometric function of a sum and eliminates ``sin^2``, a
canonical form in which two equal expressions are identical (used by the tests to prove
the compact form equal to the derivation).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import sympy as sp
from sympy.simplify.fu import TR5, TR10i

from hybridkit.symbolic.constraints import SymbolicConstraints


def compact(expression: sp.Expr) -> sp.Expr:
    """``expression`` with its products of sines and cosines combined (see the module doc)."""
    expanded = sp.expand_mul(expression)
    functions = expanded.atoms(sp.sin, sp.cos)
    if not functions:
        return expanded
    short = {function.args[0]: sp.Dummy() for function in functions}
    restore = {dummy: angle for angle, dummy in short.items()}
    groups: dict[tuple[sp.Expr, frozenset[sp.Symbol]], list[sp.Expr]] = defaultdict(list)
    for term in sp.Add.make_args(expanded.xreplace(short)):
        coefficient, rest = term.as_coeff_Mul()
        groups[(abs(coefficient), frozenset(rest.free_symbols))].append(term)
    parts = [
        terms[0] if len(terms) == 1 else sp.expand_mul(TR5(TR10i(sp.Add(*terms))))
        for terms in groups.values()
    ]
    result: sp.Expr = sp.Add(*parts).xreplace(restore)
    return result


def compact_constraints(
    constraints: SymbolicConstraints, q: Sequence[sp.Symbol]
) -> SymbolicConstraints:
    """``A``, ``B`` of eq. (1) in compact form, and ``dA/dq`` differentiated from it."""
    A = constraints.A.applyfunc(compact)
    B = constraints.B.applyfunc(compact)
    dA_dq = sp.permutedims(sp.derive_by_array(A, list(q)), (1, 2, 0))
    return SymbolicConstraints(A=A, B=B, dA_dq=dA_dq)


def canonical(expression: sp.Expr) -> sp.Expr:
    """A canonical form of a trigonometric polynomial: every function of a sum expanded,
    then ``sin(x)^2`` replaced by ``1 - cos(x)^2`` until none is left."""
    current = sp.expand(sp.expand_trig(expression))
    while True:
        reduced = sp.expand(TR5(current))
        if reduced == current:
            return current
        current = reduced
