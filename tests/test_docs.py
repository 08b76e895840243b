"""Every Python block in the README and docs/ runs (in a scratch folder), so the docs
cannot drift from the code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCKS = {page.name: re.findall(r"```python\n(.*?)```", page.read_text(), re.S) for page in PAGES}


def test_the_docs_have_python_examples():
    assert sum(len(blocks) for blocks in BLOCKS.values()) >= 3
    assert len(BLOCKS["tutorial.md"]) >= 8


@pytest.mark.parametrize("page", [name for name, blocks in BLOCKS.items() if blocks])
def test_every_python_block_runs(page, tmp_path, monkeypatch):
    """A page's blocks run in order in one namespace, as a reader runs them (the
    tutorial builds on its earlier blocks)."""
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__main__"}  # as a reader's script runs
    for number, block in enumerate(BLOCKS[page]):
        exec(compile(block, f"<{page} block {number}>", "exec"), namespace)


SPHINX_ROLE = re.compile(r":(?:class|func|meth|attr|data|exc|mod|obj|math):`")
SOURCES = [
    path
    for base in ("hybridkit", "examples/snake/hybridkit_snake", "examples/rover/hybridkit_rover")
    for path in sorted((ROOT / base).rglob("*.py"))
]


def test_no_docstring_uses_a_sphinx_role():
    """mkdocstrings renders [`name`][path] links and $maths$; a Sphinx role would show
    as literal text in the API pages."""
    found = [
        f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
        for path in SOURCES
        for number, line in enumerate(path.read_text().splitlines(), start=1)
        if SPHINX_ROLE.search(line)
    ]
    assert found == []


def test_the_docs_build_refuses_a_page_that_shows_a_sphinx_role():
    """The mkdocs hook that fails `mkdocs build` on a literal role in rendered HTML."""
    import importlib.util
    from types import SimpleNamespace

    from mkdocs.exceptions import PluginError

    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "tools" / "docs_hooks.py")
    assert spec is not None
    assert spec.loader is not None
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = SimpleNamespace(file=SimpleNamespace(src_uri="api/model.md"))
    assert hooks.on_page_content("<p>see <code>Mode</code></p>", page=page) is not None
    for literal in (":class:<code>Mode</code>", ":math:`x`", ":func:<code>f</code>"):
        with pytest.raises(PluginError, match=r"api/model\.md: a Sphinx role is shown literally"):
            hooks.on_page_content(f"<p>see {literal}</p>", page=page)


def test_every_module_is_on_an_api_page():
    pages = "".join(path.read_text() for path in (ROOT / "docs" / "api").glob("*.md"))
    documented = set(re.findall(r"^::: ([\w.]+)", pages, re.M))
    modules = set()
    for path in SOURCES:
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        parts = parts[2:] if parts[0] == "examples" else parts
        modules.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    assert modules - documented == set()
