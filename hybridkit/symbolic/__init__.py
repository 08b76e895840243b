"""Symbolic model generation: declare constraints, derive eq. (1), compile to numpy.

- [`model`][hybridkit.symbolic.model]: the
  [`KinematicModel`][hybridkit.symbolic.model.KinematicModel] builder;
- [`codegen`][hybridkit.symbolic.codegen]: sympy expressions to Python source with CSE;
- [`cache`][hybridkit.symbolic.cache]: memory and disk cache of generated code;
- [`compiled_model`][hybridkit.symbolic.compiled_model]: the numeric
  [`CompiledModel`][hybridkit.symbolic.compiled_model.CompiledModel];
- [`compiled_function`][hybridkit.symbolic.compiled_function]: compiled scalar functions
  and gradients;
- [`simplify`][hybridkit.symbolic.simplify]: the compact trigonometric form, for
  reading;
- [`typeset`][hybridkit.symbolic.typeset]: eq. (1) in LaTeX and Markdown;
- [`export`][hybridkit.symbolic.export]: the model as LaTeX, Markdown, C99 or standalone
  Python.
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
