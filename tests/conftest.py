"""Test-session settings: the trim cache in a folder of the session's own (hermetic runs)."""

import os
import tempfile

_CACHE = tempfile.mkdtemp(prefix="flapsim-test-cache-")
os.environ.setdefault("FLAPSIM_CACHE_DIR", _CACHE)
