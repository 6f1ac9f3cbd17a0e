"""Which OpenGL backend MuJoCo's renderer uses when the user has not chosen one."""

from __future__ import annotations

import os


def default_gl() -> None:
    """Without a display, MuJoCo's offscreen renderer through EGL (``MUJOCO_GL=egl``), unless ``MUJOCO_GL`` is
    set already.  Call it before dm_control or Gymnasium's MuJoCo renderer is imported: they read it once,
    and on a headless machine their default (GLFW) fails when asked for a frame."""
    if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"
