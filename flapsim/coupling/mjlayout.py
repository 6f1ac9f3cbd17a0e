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
MODEL_FIELDS = ("numeric_adr", "numeric_data", "plugin_stateadr", "plugin_attr", "plugin_attradr")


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


def _first(address: int, value, limit: int, dtype=np.uint64) -> int:
    """Byte offset of the first 8-byte ``value`` from ``address`` on, read page by page (so that nothing past
    the struct is read once it is found), or -1 within ``limit`` bytes."""
    page = 4096
    for start in range(0, limit, page):
        hit = np.flatnonzero(_raw(address + start, page).view(dtype) == value)
        if hit.size:
            return start + 8 * int(hit[0])
    return -1


_PROBE = """<mujoco>
  <custom><numeric name="a" data="1 2 3"/><numeric name="b" data="4 5"/></custom>
  <worldbody><body><freejoint/><geom size=".1"/><body pos="0 0 .2"><joint name="j" type="hinge"/><geom size=".05"/></body>
  </body></worldbody>
  <actuator><motor joint="j"/></actuator>
  <sensor><jointpos joint="j"/></sensor>
</mujoco>"""
#: Checked as well (not read by the native step): with numeric_adr after them, they bracket the plugin fields,
#: which a model without plugins leaves empty.
_BRACKETS = ("sensor_plugin",)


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
    # mjData: time (a unique value), energy[2], then the pointer block in mjdata.h's order
    d.time = 8191.123456789
    t_off = _first(d._address, d.time, 1 << 20, np.float64)
    if t_off < 0:
        raise LayoutError("could not find mjData.time")
    dbase = t_off + 24
    # mjModel: the leading sizes, then (after the options) the pointer block, anchored at numeric_data
    k = mptr.index("numeric_data")
    hit = _first(m._address + 8 * k, m.numeric_data.ctypes.data, 1 << 16)
    if hit < 0:
        raise LayoutError("could not find mjModel.numeric_data")
    mbase = hit
    m.opt.timestep = 0.000123456789
    t_hits = np.flatnonzero(_raw(m._address, mbase).view(np.float64) == m.opt.timestep) * 8
    if len(t_hits) != 1:
        raise LayoutError("could not find mjModel.opt.timestep")
    out = {"data": {f: dbase + 8 * dptr.index(f) for f in DATA_FIELDS},
           "model": {f: mbase + 8 * mptr.index(f) for f in MODEL_FIELDS + _BRACKETS},
           "model_size": {f: 8 * msize.index(f) for f in ("nnumeric", "nbody", "nv", "nu")}}
    out["data"]["time"], out["model"]["timestep"] = t_off, int(t_hits[0])
    _check(out, m, d)
    for f in _BRACKETS:
        del out["model"][f]
    return out


def _check(off: dict, m, d) -> None:
    """Every offset in ``off`` against the bindings' view of ``m`` and ``d`` (fields of size 0 skipped)."""
    draw = _raw(d._address, max(off["data"].values()) + 8)
    mraw = _raw(m._address, max(list(off["model"].values()) + list(off["model_size"].values())) + 8)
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
