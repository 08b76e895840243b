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
            elif module == "hybridkit.ros":  # the optional public subpackage (extra ros)
                private.extend(
                    f"{path.name}: hybridkit.ros.{n}" for n in names if n not in ROS_PUBLIC
                )
            elif module.startswith("hybridkit."):
                private.append(f"{path.name}: {module}")
    assert private == []


def _all_of(path: Path) -> set[str]:
    """The names a module's ``__all__`` lists, read without importing it."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "__all__":
            return {element.value for element in node.value.elts}
    return set()


ROS_PUBLIC = _all_of(CORE / "ros" / "__init__.py")
"""``hybridkit.ros``'s public names (read from its source: it imports rclpy)."""


def test_every_public_name_exists():
    missing = [name for name in hybridkit.__all__ if not hasattr(hybridkit, name)]
    assert missing == []


# --- the layers issue 22 draws, and no import cycle --------------------------------------

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundation", ("errors", "validation", "parameters", "command_line", "configuration",
                    "stop_signals")),
    ("eq. (1): the symbolic model", ("symbolic",)),
    ("compiled forms (plain kernels)", ("compiled",)),
    ("eq. (4): the mode space", ("modes", "modes.space")),
    ("eq. (2): kinematics", ("kinematics",)),
    ("eqs. (5)-(7), (14): control", ("control", "control.reference", "control.transitions",
                                     "control.pseudo_inverse")),
    ("eqs. (9)-(12): costs and guards", ("costs", "guards")),
    ("the mode graph", ("modes.graph", "modes.lazy_graph")),
    ("eq. (3): the system", ("system", "control.switching")),
    ("eq. (13): prediction (numpy)", ("prediction",)),
    ("eq. (13): prediction (compiled)", ("kernels",)),
    ("the backend decision", ("backend",)),
    ("eq. (13): scheduling", ("scheduling",)),
    ("records", ("records",)),
    ("running", ("running",)),
    ("ROS 2 (extra ros)", ("ros",)),
    ("the hybridkit command", ("command", "__main__")),
)  # fmt: skip
"""hybridkit's layers, bottom first; a name is a module or a package (all it holds)."""


def module_names() -> dict[str, Path]:
    names = {}
    for path in sorted(CORE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of ``tree`` outside ``if TYPE_CHECKING:`` blocks (annotations only)."""
    found = []
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            stack.extend(node.orelse)
            continue
        found.append(node)
        stack.extend(ast.iter_child_nodes(node))
    return found


def import_graph() -> dict[str, set[str]]:
    """Every module of hybridkit and the hybridkit modules it imports anywhere it runs (at
    module level and inside functions, not under TYPE_CHECKING), each import also running the
    subpackage ``__init__`` files on its way (not the root's, the public facade, nor the
    importing module's own packages, whose ``__init__`` is already running)."""
    names = module_names()
    graph: dict[str, set[str]] = {}
    for name, path in names.items():
        targets: set[str] = set()
        for node in _runtime_nodes(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found = [node.module]
                found += [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            else:
                continue
            for target in found:
                if target in names and target != name:
                    targets.add(target)
                    parts = target.split(".")
                    packages = {".".join(parts[:k]) for k in range(2, len(parts))}
                    # a package's own modules run inside its __init__: no edge back to it
                    targets.update(p for p in packages if not name.startswith(p + "."))
        graph[name] = targets - {name, "hybridkit"}
    return graph


def layer_of(module: str) -> int:
    relative = module.removeprefix("hybridkit").removeprefix(".")
    if not relative:
        return len(LAYERS)  # the public facade imports every layer
    best, depth = None, -1
    for index, (_, members) in enumerate(LAYERS):
        for member in members:
            if (relative == member or relative.startswith(member + ".")) and member.count(
                "."
            ) > depth:
                best, depth = index, member.count(".")
    assert best is not None, f"{module} is in no layer of LAYERS"
    return best


def test_every_module_has_a_layer_and_none_imports_a_higher_one():
    graph = import_graph()
    assert len(graph) > 80
    upward = sorted(
        f"{module} ({LAYERS[layer_of(module)][0]}) imports {target} ({LAYERS[layer_of(target)][0]})"
        for module, targets in graph.items()
        for target in targets
        if layer_of(target) > layer_of(module)
    )
    assert upward == []


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                cycles.append(" -> ".join([*path[path.index(target) :], target]))
            elif target not in state:
                visit(target, [*path, target])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert cycles == []


def test_the_layer_check_sees_an_upward_import():
    """The check is not vacuous: the kernels import the system, a lower layer."""
    graph = import_graph()
    assert "hybridkit.system" in graph["hybridkit.kernels.plan"]
    assert layer_of("hybridkit.kernels.plan") > layer_of("hybridkit.system")
    assert layer_of("hybridkit.modes.graph") > layer_of("hybridkit.guards.base")


def test_docs_architecture_names_every_module():
    text = (ROOT / "docs" / "architecture.md").read_text()
    missing = [
        str(path.relative_to(CORE))
        for path in sorted(CORE.rglob("*.py"))
        if path.name != "__init__.py" and str(path.relative_to(CORE)) not in text
    ]
    assert missing == []
