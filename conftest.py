"""Keep the tests' compiled-code cache out of the user's home directory."""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("HYBRIDKIT_CACHE_DIR", tempfile.mkdtemp(prefix="hybridkit-test-cache-"))
