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
