"""The README's Python examples run as written (from the repository root), so the README stays true."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Blocks that are fragments of the user's own loop by design (they name the user's variables).
FRAGMENTS = ("## Rerun in your own loop",)


def _blocks():
    text = (ROOT / "README.md").read_text()
    out = []
    for mt in re.finditer(r"```python\n(.*?)```", text, re.S):
        heading = text.rfind("\n## ", 0, mt.start())
        title = text[heading + 1:text.index("\n", heading + 1)]
        if title not in FRAGMENTS:
            out.append(pytest.param(mt.group(1), id=f"{title[3:]}@{text.count(chr(10), 0, mt.start()) + 1}"))
    return out


@pytest.mark.parametrize("code", _blocks())
def test_the_readme_example_runs(code, tmp_path):
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr[-2000:]
