"""Keep numba's on-disk kernel cache true to the source.

numba checks a cached function against its own source file only, not against the modules it calls or the
module constants it froze at compile time: after an edit of ``aero/compiled.py``, the cached native step
of ``coupling/fastpath.py`` (which inlines the aerodynamics kernel) would load unchanged and give the old
model's numbers with no sign.  :func:`refresh` removes the cached kernels of flapsim's compiled modules
whenever any of their sources changed (a SHA-256 over them, stamped beside the cache), so they are
compiled afresh once.  An installed release changes every file at once and needs none of this; an edited
checkout does.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

#: flapsim's modules with cached kernels, and the modules whose code or constants those kernels take in.
SOURCES = ("aero/compiled.py", "aero/model.py", "kinematics.py", "coupling/fastpath.py", "coupling/native.py",
           "coupling/rawmem.py")
STAMP = "flapsim-kernels.sha256"


def _cache_dirs(root: Path) -> list[Path]:
    dirs = {(root / s).parent / "__pycache__" for s in SOURCES}
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:  # numba's user-provided locator: the source's absolute folder under NUMBA_CACHE_DIR
        dirs |= {Path(user) / (root / s).parent.resolve().relative_to((root / s).anchor) for s in SOURCES}
    return sorted(dirs)


def refresh(root: Path | None = None) -> int:
    """Remove stale cached kernels (see the module docstring); returns how many files were removed.

    Never raises: a cache it cannot read or write is left to numba (which then compiles in memory)."""
    root = Path(__file__).resolve().parent if root is None else root
    try:
        h = hashlib.sha256()
        for s in SOURCES:
            h.update(s.encode())
            h.update((root / s).read_bytes())
        digest = h.hexdigest()
    except OSError:
        return 0
    stems = tuple(Path(s).stem + "." for s in SOURCES)
    removed = 0
    for d in _cache_dirs(root):
        stamp = d / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        try:
            d.mkdir(parents=True, exist_ok=True)
            for f in d.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.startswith(stems):
                    f.unlink(missing_ok=True)
                    removed += 1
            tmp = d / f"{STAMP}.{os.getpid()}"
            tmp.write_text(digest)
            os.replace(tmp, stamp)
        except OSError:
            continue
    return removed
