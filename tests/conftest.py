"""Test-session settings: the trim cache in a folder of the session's own (hermetic runs)."""

import os
import tempfile

_CACHE = tempfile.mkdtemp(prefix="flapsim-test-cache-")
os.environ.setdefault("FLAPSIM_CACHE_DIR", _CACHE)

from flapsim._display import default_gl  # noqa: E402

default_gl()  # before any test imports dm_control: headless, MuJoCo renders through EGL (as flapsim's entry points set)
