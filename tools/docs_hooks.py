"""mkdocs hooks: fail the build on a Sphinx role left in a rendered page.

The docstrings use mkdocstrings' cross-references
(``[`Mode`][hybridkit.modes.space.Mode]``) and arithmatex maths (``$x$``); a Sphinx role
(``:class:`Mode```) renders as literal text, so any page that still shows one is an
error, named with its page and context.
"""

from __future__ import annotations

import re
from typing import Any

from mkdocs.exceptions import PluginError

SPHINX_ROLE = re.compile(r":(?:class|func|meth|attr|data|exc|mod|obj|math):(?:<code>|`)")


def on_page_content(html: str, page: Any, **_: Any) -> str:
    """Refuse a page whose HTML shows a Sphinx role."""
    found = SPHINX_ROLE.search(html)
    if found:
        start = max(0, found.start() - 60)
        raise PluginError(
            f"{page.file.src_uri}: a Sphinx role is shown literally: "
            f"...{html[start : found.end() + 60]}... (write [`name`][path] or $maths$)"
        )
    return html
