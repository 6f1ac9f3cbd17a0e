"""The hover trim (and the linear model about it) kept between runs: each run would otherwise spend seconds
trimming and identifying the same vehicle.

A trim is stored as JSON under the user's cache directory, keyed by the SHA-256 of the compiled vehicle
model (MuJoCo's binary MJB: every mass, joint, actuator and declaration, so a randomised robot is its own
entry), of the aerodynamic configuration, of the trim's settings, of flapsim's version and of its source
files (so an edited checkout never reads a trim of other code).  Where:
``$FLAPSIM_CACHE_DIR`` if set (``off`` or empty: no cache), else ``$XDG_CACHE_HOME/flapsim``, else
``~/.cache/flapsim``.  A file that cannot be read, or does not match the key, is ignored and replaced.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import mujoco
import numpy as np

from .. import __version__
from .trim import Trim

__all__ = ["cache_dir", "key", "load", "store", "load_linear", "store_linear", "load_orbit", "store_orbit"]


def cache_dir() -> Path | None:
    """The trim cache's folder, or None when caching is off."""
    env = os.environ.get("FLAPSIM_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "flapsim"


def key(model: mujoco.MjModel, config, settings: dict) -> str:
    """The cache key of a trim of ``model`` with aerodynamic ``config`` and solver ``settings``."""
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    h = hashlib.sha256(buf.tobytes())
    h.update(repr(config).encode())
    h.update(json.dumps(settings, sort_keys=True).encode())
    h.update(__version__.encode())
    h.update(f"mujoco {mujoco.__version__}".encode())  # (a trim or orbit is the physics of one MuJoCo version)
    h.update(_source_digest().encode())  # a change of flapsim's code (same version) is a new key
    return h.hexdigest()


_SOURCE = None


def _source_digest() -> str:
    """SHA-256 of flapsim's own source files (computed once per process)."""
    global _SOURCE
    if _SOURCE is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent.parent
        for f in sorted(root.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
        _SOURCE = h.hexdigest()
    return _SOURCE


def _read(prefix: str, k: str) -> dict | None:
    """The cached entry ``prefix`` of key ``k`` (its JSON), or None (no cache, no file, another key, unreadable)."""
    d = cache_dir()
    if d is None:
        return None
    try:
        data = json.loads((d / f"{prefix}-{k[:32]}.json").read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("key") == k else None


def _atomic(name: str, write) -> Path | None:
    """``write(tmp_path)`` a file, then move it to ``name`` in the cache folder (atomically; a failed write
    leaves nothing behind).  None when caching is off or the folder is not writable."""
    d = cache_dir()
    if d is None:
        return None
    f = d / name
    tmp = f.with_name(f".{f.stem}.{os.getpid()}.tmp{f.suffix}")
    try:
        d.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, f)
        return f
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
        return None


def _write(prefix: str, k: str, data: dict) -> Path | None:
    """Write entry ``prefix`` of key ``k`` atomically; None when caching is off or the folder is not writable."""
    text = json.dumps({"key": k, "flapsim_version": __version__, **data}, indent=1)
    return _atomic(f"{prefix}-{k[:32]}.json", lambda tmp: tmp.write_text(text))


def load(k: str, command_type) -> Trim | None:
    """The cached trim of key ``k`` (its command a ``command_type``), or None."""
    data = _read("trim", k)
    if data is None or data.get("command_type") != command_type.__name__:
        return None
    try:
        return Trim(command=command_type(**data["command"]), body_pitch=float(data["body_pitch"]),
                    residual=np.array(data["residual"]), derivatives=np.array(data["derivatives"]),
                    weight=float(data["weight"]), beats=int(data["beats"]), evaluations=int(data["evaluations"]))
    except (ValueError, KeyError, TypeError):
        return None


def store(k: str, trim: Trim) -> Path | None:
    """Write ``trim`` under key ``k`` (atomically); None when caching is off or the folder is not writable."""
    return _write("trim", k, {
        "command_type": type(trim.command).__name__, "command": dataclasses.asdict(trim.command),
        "body_pitch": trim.body_pitch, "residual": trim.residual.tolist(), "derivatives": trim.derivatives.tolist(),
        "weight": trim.weight, "beats": trim.beats, "evaluations": trim.evaluations})


def load_linear(k: str, trim: Trim):
    """The cached linear hover model (flapsim.hover.linear.LinearModel) of key ``k`` about ``trim``, or None."""
    from .linear import LinearModel

    data = _read("linear", k)
    if data is None:
        return None
    try:
        return LinearModel(A=np.array(data["A"]), B=np.array(data["B"]), Phi=np.array(data["Phi"]),
                           Gamma=np.array(data["Gamma"]), period=float(data["period"]), trim=trim,
                           inputs=tuple(data["inputs"]), input_units=tuple(data["input_units"]),
                           about=str(data.get("about", "held")))
    except (ValueError, KeyError, TypeError):
        return None


def store_linear(k: str, lm) -> Path | None:
    """Write linear model ``lm`` under key ``k`` (atomically); None when caching is off or not writable."""
    return _write("linear", k, {"A": lm.A.tolist(), "B": lm.B.tolist(), "Phi": lm.Phi.tolist(),
                                "Gamma": lm.Gamma.tolist(), "period": lm.period, "inputs": list(lm.inputs),
                                "input_units": list(lm.input_units), "about": lm.about})


def load_orbit(k: str, command_type):
    """The cached :class:`flapsim.hover.orbit.Orbit` of key ``k`` (its command a ``command_type``), or None.
    (A NumPy ``.npz`` of plain arrays, read with ``allow_pickle=False``: data, never code.)"""
    from .orbit import PARTS, Orbit

    d = cache_dir()
    if d is None:
        return None
    try:
        with open(d / f"orbit-{k[:32]}.npz", "rb") as fh, np.load(fh, allow_pickle=False) as z:  # (fh: closed
            # even when a truncated file makes np.load fail)
            if str(z["key"]) != k or str(z["command_type"]) != command_type.__name__:
                return None
            names = [str(n) for n in z["command_names"]]
            cmd = command_type(**dict(zip(names, (float(v) for v in z["command"]))))
            w = z["wings"]
            return Orbit(parts={n: z["part_" + n].copy() for n in PARTS}, plugin=z["plugin"].copy(),
                         wings=slice(int(w[0]), int(w[1])), command=cmd, t0=float(z["t0"]),
                         body_pitch=float(z["body_pitch"]), seconds=float(z["seconds"]))
    except Exception:  # unreadable, truncated (zipfile.BadZipFile, EOFError), another layout: computed again
        return None


def store_orbit(k: str, orbit) -> Path | None:
    """Write ``orbit`` under key ``k`` (atomically); None when caching is off or the folder is not writable."""
    cmd = dataclasses.asdict(orbit.command)
    return _atomic(f"orbit-{k[:32]}.npz", lambda tmp: np.savez(
        tmp, key=np.array(k), command_type=np.array(type(orbit.command).__name__),
        command_names=np.array(list(cmd)), command=np.array(list(cmd.values()), dtype=float),
        plugin=orbit.plugin, wings=np.array([orbit.wings.start, orbit.wings.stop]), t0=orbit.t0,
        body_pitch=orbit.body_pitch, seconds=orbit.seconds, **{"part_" + n: a for n, a in orbit.parts.items()}))
