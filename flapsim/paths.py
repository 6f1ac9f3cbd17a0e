"""Where flapsim's vehicle models and scenarios live.

In a source checkout (and an editable install) they are the top-level folders ``models/mjcf`` and
``scenarios`` beside the package; a wheel carries them as data files, installed under
``<prefix>/share/flapsim/`` (pyproject.toml, ``[tool.setuptools.data-files]``).
"""

from __future__ import annotations

import site
import sys
import sysconfig
from pathlib import Path

__all__ = ["REPO_ROOT", "DATA_ROOT", "MODELS_DIR", "SCENARIOS_DIR", "model_path", "data_root"]

REPO_ROOT = Path(__file__).resolve().parent.parent


def _has_data(root: Path) -> bool:
    return (root / "models" / "mjcf").is_dir() and (root / "scenarios").is_dir()


def data_root(source: Path = REPO_ROOT) -> Path:
    """The folder that holds ``models/mjcf`` and ``scenarios``: the source tree, else the installed data."""
    if _has_data(source):
        return source
    here = Path(__file__).resolve().parents  # <prefix>/lib/pythonX.Y/site-packages/flapsim/paths.py (or Lib/...)
    installed = [Path(sysconfig.get_paths()["data"]), Path(sys.prefix), Path(site.getuserbase()),
                 *(here[k] for k in (4, 3) if len(here) > k)]  # (an install under another prefix: --prefix)
    for base in installed:
        if _has_data(base / "share" / "flapsim"):
            return base / "share" / "flapsim"
    return source  # not found: model_path names the folder it looked in


DATA_ROOT = data_root()
MODELS_DIR = DATA_ROOT / "models" / "mjcf"
SCENARIOS_DIR = DATA_ROOT / "scenarios"


def model_path(relative: str) -> Path:
    """Path of a model file under ``models/mjcf`` (for example ``"robofly/robofly.xml"``)."""
    p = MODELS_DIR / relative
    if not p.is_file():
        raise FileNotFoundError(f"no model file {p}: flapsim's models are read from {MODELS_DIR} (the source tree's "
                                f"models/mjcf, or share/flapsim/models/mjcf of an installed wheel)")
    return p
