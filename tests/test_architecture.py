"""The package boundaries issue 9 draws, checked on the source itself."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import hybridkit
import hybridkit.errors

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "hybridkit"
SNAKE = ROOT / "examples" / "snake" / "hybridkit_snake"
ROVER = ROOT / "examples" / "rover" / "hybridkit_rover"


def imports(path: Path) -> list[tuple[str, tuple[str, ...]]]:
    """``(module, names)`` of every import statement in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            found.append((node.module or "", tuple(alias.name for alias in node.names)))
        elif isinstance(node, ast.Import):
            found.extend((alias.name, ()) for alias in node.names)
    return found


def test_the_core_names_no_servo_bus_vendor_or_tracker():
    vendor = re.compile(r"servo|dynamixel|natnet", re.IGNORECASE)
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 30
    offending = {
        str(path.relative_to(ROOT)): sorted(set(vendor.findall(path.read_text())))
        for path in files
        if vendor.search(path.read_text())
    }
    assert offending == {}


def test_errors_import_no_domain_module():
    modules = [module for module, _ in imports(CORE / "errors.py")]
    assert modules == ["__future__", "collections.abc", "typing"]


@pytest.mark.parametrize(("package", "least"), [(SNAKE, 20), (ROVER, 5)], ids=["snake", "rover"])
def test_the_examples_import_only_the_public_api(package, least):
    public = set(hybridkit.__all__)
    errors = {
        name
        for name, value in vars(hybridkit.errors).items()
        if isinstance(value, type)
        and issubclass(value, BaseException)
        and value.__module__ == "hybridkit.errors"
    }
    files = sorted(package.rglob("*.py"))
    assert len(files) > least
    private = []
    for path in files:
        for module, names in imports(path):
            if module == "hybridkit":
                private.extend(f"{path.name}: hybridkit.{n}" for n in names if n not in public)
            elif module == "hybridkit.errors":
                private.extend(
                    f"{path.name}: hybridkit.errors.{n}" for n in names if n not in errors
                )
            elif module.startswith("hybridkit."):
                private.append(f"{path.name}: {module}")
    assert private == []


def test_every_public_name_exists():
    missing = [name for name in hybridkit.__all__ if not hasattr(hybridkit, name)]
    assert missing == []
