"""Where flapsim's vehicle models and scenarios live."""

from __future__ import annotations

from pathlib import Path

__all__ = ["REPO_ROOT", "MODELS_DIR", "SCENARIOS_DIR", "model_path"]

REPO_ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = REPO_ROOT / "models" / "mjcf"
SCENARIOS_DIR = REPO_ROOT / "scenarios"


def model_path(relative: str) -> Path:
    """Path of a model file under ``models/mjcf`` (for example ``"robofly/robofly.xml"``)."""
    p = MODELS_DIR / relative
    if not p.is_file():
        raise FileNotFoundError(f"no model file {p}; flapsim's models are read from the source tree ({MODELS_DIR})")
    return p
