"""Where the fields that flapsim's native step reads sit inside MuJoCo's ``mjModel`` and ``mjData`` structs.

The native step (:mod:`flapsim.coupling.native`) is called by MuJoCo with bare ``mjModel*`` and ``mjData*``
pointers, so it reads their fields at byte offsets.  The offsets come from the C headers that the
``mujoco`` wheel ships (``mujoco/include/mujoco/mjmodel.h``, ``mjdata.h``): the struct's block of pointer
fields in declaration order, anchored by scanning one live struct for a field whose address the Python
bindings report.  Every offset is then checked against the bindings on probe models; if the headers and
the library disagree (a MuJoCo version with another layout), :class:`LayoutError` says so and flapsim
falls back to its Python step.
"""

from __future__ import annotations

import ctypes
import functools
import os
import re

import mujoco
import numpy as np

__all__ = ["LayoutError", "offsets", "INCLUDE"]

INCLUDE = os.path.join(os.path.dirname(mujoco.__file__), "include", "mujoco")

#: mjData fields the native step reads or writes (pointer fields unless named in _DATA_SCALARS).
DATA_FIELDS = ("qacc_warmstart", "plugin_state", "ctrl", "qfrc_applied", "xfrc_applied", "xpos", "xmat", "xipos",
               "subtree_com", "cvel", "qpos", "qvel")
#: mjModel pointer fields it reads.
MODEL_FIELDS = ("numeric_adr", "numeric_size", "numeric_data", "plugin_stateadr", "plugin_statenum", "plugin_attr",
                "plugin_attradr")


class LayoutError(RuntimeError):
    """The MuJoCo library's struct layout is not the one its headers describe (or could not be read)."""


def _struct_lines(header: str, struct: str) -> list[str]:
    with open(os.path.join(INCLUDE, header)) as f:
        text = f.read()
    start = text.index(f"typedef struct {struct}_ {{")
    end = text.index(f"}} {struct};", start)
    out = []
    for line in text[start:end].splitlines()[1:]:
        line = line.split("//")[0].strip()
        if line:
            out.append(line)
    return out


def _pointer_block(lines: list[str], first: str) -> list[str]:
    """Names of the consecutive pointer fields starting at ``first`` (``void* buffer``)."""
    names, started = [], False
    for line in lines:
        mt = re.fullmatch(r"(?:const\s+)?\w+\s*\*\s*(\w+)\s*;", line)
        if mt and mt.group(1) == first:
            started = True
        if started:
            if not mt:
                break
            names.append(mt.group(1))
    return names


def _size_block(lines: list[str]) -> list[str]:
    """Names of the leading ``mjtSize`` fields of mjModel (each 8 bytes, from offset 0)."""
    names = []
    for line in lines:
        mt = re.fullmatch(r"mjtSize\s+(\w+)\s*;", line)
        if not mt:
            break
        names.append(mt.group(1))
    return names


def _raw(address: int, nbytes: int) -> np.ndarray:
    return np.frombuffer(ctypes.string_at(address, nbytes), dtype=np.uint64)


def _anchor(obj, name: str, names: list[str], nbytes: int) -> int:
    """Byte offset of ``names[0]`` given that field ``name`` holds the address of ``obj.name``."""
    addr = getattr(obj, name).ctypes.data
    hits = np.flatnonzero(_raw(obj._address, nbytes) == addr) * 8
    base = [int(h) - 8 * names.index(name) for h in hits]
    if not base:
        raise LayoutError(f"could not find the {name} pointer in the struct")
    return base[-1]  # (a zero-size array before it may share the address; the field itself is the last hit)


_PROBE = """<mujoco>
  <custom><numeric name="a" data="1 2 3"/><numeric name="b" data="4 5"/></custom>
  <worldbody><body><freejoint/><geom size=".1"/><body pos="0 0 .2"><joint name="j" type="hinge"/><geom size=".05"/></body>
  </body></worldbody>
  <actuator><motor joint="j"/></actuator>
</mujoco>"""


@functools.lru_cache(maxsize=None)
def offsets() -> dict:
    """``{"data": {field: byte offset}, "model": {field: byte offset}}``, checked; raises LayoutError."""
    try:
        dlines, mlines = _struct_lines("mjdata.h", "mjData"), _struct_lines("mjmodel.h", "mjModel")
    except (OSError, ValueError) as e:
        raise LayoutError(f"MuJoCo's headers could not be read ({e})") from None
    dptr, mptr, msize = _pointer_block(dlines, "buffer"), _pointer_block(mlines, "buffer"), _size_block(mlines)
    for need, have, what in ((DATA_FIELDS, dptr, "mjData"), (MODEL_FIELDS, mptr, "mjModel"),
                             (("nnumeric", "nbody", "nv", "nu"), msize, "mjModel sizes")):
        missing = [f for f in need if f not in have]
        if missing:
            raise LayoutError(f"{what}: fields {missing} not found in the headers")
    m = mujoco.MjModel.from_xml_string(_PROBE)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    nbytes = 1 << 20
    dbase = _anchor(d, "qpos", dptr, nbytes)
    mbase = _anchor(m, "numeric_data", mptr, 1 << 16)
    out = {"data": {f: dbase + 8 * dptr.index(f) for f in DATA_FIELDS},
           "model": {f: mbase + 8 * mptr.index(f) for f in MODEL_FIELDS},
           "model_size": {f: 8 * msize.index(f) for f in ("nnumeric", "nbody", "nv", "nu")}}
    # the scalars: time (mjData) and opt.timestep (mjModel), found by unique values and checked
    d.time = 8191.123456789
    hits = np.flatnonzero(_raw(d._address, nbytes).view(np.float64) == d.time) * 8
    m.opt.timestep = 0.000123456789
    mhits = np.flatnonzero(_raw(m._address, 1 << 16).view(np.float64) == m.opt.timestep) * 8
    if len(hits) != 1 or len(mhits) != 1:
        raise LayoutError("could not find mjData.time or mjModel.opt.timestep")
    out["data"]["time"], out["model"]["timestep"] = int(hits[0]), int(mhits[0])
    _check(out, m, d)
    return out


def _check(off: dict, m, d) -> None:
    """Every offset in ``off`` against the bindings' view of ``m`` and ``d`` (fields of size 0 skipped)."""
    draw, mraw = _raw(d._address, max(off["data"].values()) + 8), _raw(m._address, max(
        list(off["model"].values()) + list(off["model_size"].values())) + 8)
    for f, o in off["data"].items():
        if f == "time":
            ok = draw.view(np.float64)[o // 8] == d.time
        elif getattr(d, f).size == 0:
            continue  # (no array in the probe: its pointer may be anything)
        else:
            ok = int(draw[o // 8]) == getattr(d, f).ctypes.data
        if not ok:
            raise LayoutError(f"mjData.{f} is not at the offset the headers give")
    for f, o in off["model"].items():
        if f == "timestep":
            ok = mraw.view(np.float64)[o // 8] == m.opt.timestep
        elif getattr(m, f).size == 0:
            continue
        else:
            ok = int(mraw[o // 8]) == getattr(m, f).ctypes.data
        if not ok:
            raise LayoutError(f"mjModel.{f} is not at the offset the headers give")
    for f, o in off["model_size"].items():
        if int(mraw[o // 8]) != int(getattr(m, f)):
            raise LayoutError(f"mjModel.{f} is not at the offset the headers give")
