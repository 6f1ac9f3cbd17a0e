"""Headless video of a flight: MuJoCo's offscreen renderer, encoded to H.264 MP4 by PyAV, slowed down so that the
wingbeat can be seen.

A wingbeat of the robot lasts 29 ms: at real speed a video shows a blur.  A video slowed ``slowdown`` times
shows it at 34 / slowdown Hz, sampled ``fps`` times a second of video (the defaults, 10x and 30 fps: 3.4
visible wingbeats a second, 8.8 frames each).  Frames are rendered from the model's own camera (``track``
on the hummingbirds, ``side`` on Robofly) with MuJoCo's ``Renderer``; without a display set ``MUJOCO_GL=egl``
(the ``flapsim`` command does so itself) or ``osmesa``.  The encoder is PyAV (``pip install "flapsim[video]"``,
the FFmpeg libraries in one wheel); a run that fails or is interrupted closes the file, which then holds the
frames so far.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["VideoWriter", "VideoError", "check_path"]


class VideoError(RuntimeError):
    """A video cannot be written (the reason says why: the path, the encoder or the renderer)."""


def check_path(path) -> Path:
    """``path`` as a Path, refused (VideoError) unless an .mp4 file can be created there."""
    p = Path(path)
    if p.suffix.lower() != ".mp4":
        raise VideoError(f"--video {p}: the video is an MP4 file; give a path ending in .mp4")
    if p.exists() and p.is_dir():
        raise VideoError(f"--video {p}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise VideoError(f"--video {p}: {parent} is a file, not a folder")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise VideoError(f"--video {p}: cannot create its folder ({e.strerror or e})") from None
    if not os.access(parent, os.W_OK):
        raise VideoError(f"--video {p}: the folder {parent} is not writable")
    return p


class VideoWriter:
    """Renders ``data`` at fixed simulated times and encodes the frames.

    Parameters
    ----------
    path : str or Path
        The .mp4 file (written as the frames come; closed by :meth:`close`).
    model : mujoco.MjModel
    camera : str
        The model's camera to render from.
    slowdown : float
        How many times slower than real time the video plays (> 0).  Default 10.
    fps : int
        Video frames per second (of video).  Default 30.
    width, height : int
        Pixels.  Default 480 x 360 (MuJoCo's offscreen buffer must hold them: 640 x 480 by default).
    """

    def __init__(self, path, model, *, camera: str = "track", slowdown: float = 10.0, fps: int = 30,
                 width: int = 480, height: int = 360):
        if not (isinstance(slowdown, (int, float)) and math.isfinite(slowdown) and slowdown > 0):
            raise VideoError(f"video slowdown must be a positive number, got {slowdown!r}")
        if not (isinstance(fps, int) and 1 <= fps <= 240):
            raise VideoError(f"video fps must be an integer from 1 to 240, got {fps!r}")
        for name, v in (("width", width), ("height", height)):
            if not (isinstance(v, int) and 16 <= v <= 4096 and v % 2 == 0):
                raise VideoError(f"video {name} must be an even number of pixels from 16 to 4096, got {v!r}")
        self.path = check_path(path)
        try:
            import av
        except ImportError:
            raise VideoError('videos need PyAV: pip install "flapsim[video]" (or pip install av)') from None
        import mujoco

        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            cams = [model.camera(i).name for i in range(model.ncam)]
            raise VideoError(f"the model has no camera {camera!r}; it has {cams or 'none'}")
        try:
            self._renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # no GL context: say how to get one
            raise VideoError(f"MuJoCo's offscreen renderer could not start ({e}); without a display set "
                             "MUJOCO_GL=egl (or osmesa) before starting Python") from None
        self._av = av
        self._out = av.open(str(self.path), "w")
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        self._stream = self._out.add_stream(codec, rate=fps)
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, "yuv420p"
        self.camera = camera
        self.period = 1.0 / (fps * slowdown)  # simulated seconds between frames
        self.frames = 0
        self._next = None

    def maybe(self, data) -> None:
        """Render and encode a frame if one is due at ``data.time`` (call after every step)."""
        t = float(data.time)
        if self._next is None:
            self._next = t
        if t + 1e-12 < self._next:
            return
        self._renderer.update_scene(data, camera=self.camera)
        frame = self._av.VideoFrame.from_ndarray(self._renderer.render(), format="rgb24")
        for packet in self._stream.encode(frame):
            self._out.mux(packet)
        self.frames += 1
        self._next += self.period * max(1, math.floor((t - self._next) / self.period) + 1)

    def close(self) -> None:
        """Flush the encoder and close the file (safe to call twice)."""
        if self._out is None:
            return
        try:
            for packet in self._stream.encode():
                self._out.mux(packet)
        finally:
            self._out.close()
            self._out = None
            self._renderer.close()
