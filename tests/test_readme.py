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


def test_the_readmes_cluster_install_resolves_as_written():
    """The README's cluster command (`pip install ".[cluster]"` from the checkout) names an extra that exists
    and brings Ray: pip's dry run of it, as written, from the repository root (nothing is installed).  A
    misspelt extra is only a warning to pip (exit 0), so the test reads what pip says."""
    text = " ".join((ROOT / "README.md").read_text().split())  # (the command may be wrapped across lines)
    m = re.search(r"`pip install \"\.\[(\w+)\]\"` from this checkout", text)
    assert m, "the README no longer gives the cluster install command"
    extra = m.group(1)
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--dry-run", "--disable-pip-version-check",
                        f".[{extra}]"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-2000:]
    assert "does not provide the extra" not in out, out[-2000:]
    assert re.search(r"(?m)^(Requirement already satisfied: ray|Would install .*\bray-)", out), out[-2000:]
