"""Symbolic model generation: declare constraints, derive eq. (1), compile to numpy.

- :mod:`~hybridkit.symbolic.model`: the :class:`KinematicModel` builder;
- :mod:`~hybridkit.symbolic.codegen`: sympy expressions to Python source with CSE;
- :mod:`~hybridkit.symbolic.cache`: memory and disk cache of generated code;
- :mod:`~hybridkit.symbolic.compiled_model`: the numeric :class:`CompiledModel`;
- :mod:`~hybridkit.symbolic.compiled_function`: compiled scalar functions and gradients;
- :mod:`~hybridkit.symbolic.simplify`: the compact trigonometric form, for reading;
- :mod:`~hybridkit.symbolic.typeset`: eq. (1) in LaTeX and Markdown;
- :mod:`~hybridkit.symbolic.export`: the model as LaTeX, Markdown, C99 or standalone Python.
"""

from hybridkit.symbolic.cache import CompilationCache, source_hash
from hybridkit.symbolic.compiled_function import (
    CompiledScalarFunction,
    compile_scalar_function,
    compile_scalar_recipe,
)
from hybridkit.symbolic.compiled_model import CompiledModel, compile_model, compile_recipe
from hybridkit.symbolic.constraints import SymbolicConstraints
from hybridkit.symbolic.export import EXPORT_FORMATS, ExportedFunction, export_model
from hybridkit.symbolic.model import KinematicModel

__all__ = [
    "EXPORT_FORMATS",
    "CompilationCache",
    "CompiledModel",
    "CompiledScalarFunction",
    "ExportedFunction",
    "KinematicModel",
    "SymbolicConstraints",
    "compile_model",
    "compile_recipe",
    "compile_scalar_function",
    "compile_scalar_recipe",
    "export_model",
    "source_hash",
]
