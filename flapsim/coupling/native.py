"""The native step: flapsim's aerodynamics and a vehicle's drive as a MuJoCo engine plugin, no Python per step.

MuJoCo calls a plugin's ``compute`` inside every ``mj_forward`` (here in ``mj_passive``, after the positions
and velocities, before the actuators and accelerations) and its ``advance`` once per accepted step, after
the integration.  flapsim registers one plugin, ``flapsim.aero``, whose callbacks are numba ``cfunc``s
(native code; MuJoCo calls them with no Python and no GIL):

* ``compute``: the first call of a step runs :func:`flapsim.coupling.fastpath.session_step` (every wing's
  kinematics, loads and wrench into ``xfrc_applied``; the added-mass stabiliser's torque from
  ``qacc_warmstart`` into ``qfrc_applied``) and the drive (the robot's voltage waveform into ``ctrl``),
  then marks the step done.  Further calls in the same step (RK4's three stages, an extra ``mj_forward``)
  change nothing: the wrench, torque and controls are already written.
* ``advance``: clears the mark, so the next step computes again.  So the wake advances exactly once per
  accepted step under Euler, implicit, implicitfast and RK4.
* ``reset`` (from ``mj_resetData``, also on MuJoCo's auto-reset after a divergence): the initial state.

Where things live:

* The constants (geometry, options, the layout) are a custom numeric field of the model,
  ``flapsim.native`` (:data:`NUMERIC`): they travel with the model (``mj_copyModel``, MJB files).
* Everything a step changes (wake, indicial states, previous-step values, outputs, the command slot, the
  error flags) is the plugin's state, ``mjData.plugin_state``: each MjData owns its own, so one model flies
  many MjData at once, in threads; ``mj_copyData`` and ``mj_getState``/``mj_setState`` with
  ``mjSTATE_PLUGIN`` (part of ``mjSTATE_FULLPHYSICS``) copy it, and ``mujoco.rollout`` carries it.

Build a model with :func:`compile_model` (adds the plugin instance and the numeric to a spec), then bind it with
:class:`NativeAerodynamics`, which fills the numeric.  The numpy/numba path of
:class:`flapsim.coupling.Aerodynamics` stays the reference (tested equal).
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
import weakref

import mujoco
import numba
import numpy as np
from numba import types

from ..kinematics import gust_ramp, motor_sigma, motor_voltage
from . import fastpath, rawmem
from .mjlayout import LayoutError, offsets

__all__ = ["PLUGIN", "NUMERIC", "available", "register", "compile_model", "NativeAerodynamics", "NativeUnavailable", "S"]

PLUGIN = "flapsim.aero"
NUMERIC = "flapsim.native"
MAGIC = 7.31105e15  # first value of the numeric: marks it as flapsim's
VERSION = 2.0  # 2: the wings' status words in the state (before: allocated per step)

#: Slots of the state header (plugin_state), then the stabiliser's torque, the wings' status words (int64 bit
#: patterns, one per wing, scratch of the step), then the wings' state buffer.
S = {name: i for i, name in enumerate((
    "pending", "have_prev", "t_prev", "status", "steps", "error", "error_t",
    "drive", "amplitude", "differential", "bias", "split_cycle", "frequency", "t0",
    "wind_x", "wind_y", "wind_z", "gust_x", "gust_y", "gust_z", "gust_start", "gust_duration",
    "lift_impulse", "work", "fingerprint", "first",
    "hold", "hold_qadr", "hold_vadr", *(f"hold_q{i}" for i in range(7)), *(f"hold_v{i}" for i in range(6)),
    "wind_now_x", "wind_now_y", "wind_now_z", "common_split",
))}
NS = 64  # header size
assert len(S) <= NS
#: Error bits in S["error"] (the first failure's bits; its time in S["error_t"]).
ERR_KINEMATICS, ERR_LOADS, ERR_LAYOUT = fastpath.BAD_KINEMATICS, fastpath.BAD_LOADS, fastpath.BAD_LAYOUT
#: The state changed after this step's loads were computed (an mj_forward, then a new qpos/qvel, then mj_step).
ERR_STALE = 64
#: The model's numeric was written by another version of this layout (a saved model not bound again).
ERR_VERSION = 128
_BADQACC, _ERROR = int(mujoco.mjtWarning.mjWARN_BADQACC), S["error"]
DRIVE_NONE, DRIVE_VOLTAGE = 0.0, 1.0

# the constants numeric: a header, then the layout table, stabiliser dofs and inertias, motor ids, constants
C = {name: i for i, name in enumerate((
    "magic", "version", "nstate", "ready", "nwings", "nbody", "nv", "nu", "nstab", "rows", "cols",
    "off_layout", "off_stab_dofs", "off_stab_inertia", "off_motors", "nmotors", "off_const", "nconst",
    "off_state", "nwstate", "off_reset", "nreset", "supply", "off_status",
))}
NC = 32
# the slots as module constants (numba reads those, not dicts)
(C_MAGIC, C_VERSION, C_NSTATE, C_READY, C_NWINGS, C_NBODY, C_NV, C_NU, C_NSTAB, C_ROWS, C_COLS, C_OFF_LAYOUT,
 C_OFF_STAB_DOFS, C_OFF_STAB_INERTIA, C_OFF_MOTORS, C_NMOTORS, C_OFF_CONST, C_NCONST, C_OFF_STATE, C_NWSTATE,
 C_OFF_RESET, C_NRESET, C_SUPPLY, C_OFF_STATUS) = range(len(C))


class NativeUnavailable(RuntimeError):
    """The native step cannot run here (the reason says why); the Python step still can."""


# raw memory (MuJoCo's structs, the plugin state): typed pointers and arrays that hold no reference
_f64p, _i64p, _i32p, _u8p = rawmem.f64p, rawmem.i64p, rawmem.i32p, rawmem.u8p
_load_ptr, _f64 = rawmem.load_ptr, rawmem.f64_view


_lock = threading.Lock()
_registered = {}


# ---- the callbacks --------------------------------------------------------------------------------------
# The kernels are module-level and cached on disk (numba cache=True), and so are the five thin cfuncs that
# MuJoCo calls (closures over the struct offsets, which the kernels take as ``O``: see _build).

#: Positions in the offsets tuple O (see _offsets_tuple).
(O_TIME, O_QACCW, O_PS, O_CTRL, O_QFRC, O_XFRC, O_XPOS, O_XMAT, O_XIPOS, O_SCOM, O_CVEL, O_QPOS, O_QVEL,
 O_NNUM, O_NUMADR, O_NUMDATA, O_PSADR, O_H, O_ATTR, O_ATTRADR) = range(20)


def _offsets_tuple() -> tuple:
    off = offsets()
    D, M, MS = off["data"], off["model"], off["model_size"]
    return tuple(int(v) for v in (
        D["time"], D["qacc_warmstart"], D["plugin_state"], D["ctrl"], D["qfrc_applied"], D["xfrc_applied"],
        D["xpos"], D["xmat"], D["xipos"], D["subtree_com"], D["cvel"], D["qpos"], D["qvel"],
        MS["nnumeric"], M["numeric_adr"], M["numeric_data"], M["plugin_stateadr"], M["timestep"], M["plugin_attr"],
        M["plugin_attradr"]))


(P_PENDING, P_HAVE, P_TPREV, P_STATUS, P_STEPS, P_ERR, P_ERRT, P_DRIVE, P_AMP, P_DIFF, P_BIAS, P_SPLIT, P_FREQ,
 P_T0) = (S[k] for k in ("pending", "have_prev", "t_prev", "status", "steps", "error", "error_t", "drive", "amplitude",
                         "differential", "bias", "split_cycle", "frequency", "t0"))
P_WIND, P_GUST, P_GT0, P_GDUR = S["wind_x"], S["gust_x"], S["gust_start"], S["gust_duration"]
P_LIFT, P_WORK, P_FINGER, P_FIRST = (S[k] for k in ("lift_impulse", "work", "fingerprint", "first"))
P_HOLD, P_HQADR, P_HVADR, P_HQ, P_HV = S["hold"], S["hold_qadr"], S["hold_vadr"], S["hold_q0"], S["hold_v0"]
P_WNOW, P_COMMON = S["wind_now_x"], S["common_split"]
_BADK, _BADL, _BADLAY = fastpath.BAD_KINEMATICS, fastpath.BAD_LOADS, fastpath.BAD_LAYOUT


@numba.njit(nogil=True, cache=True)
def _constants_addr(m, O):
    """Address of flapsim's numeric in the model (0 if none)."""
    nnum = numba.carray(_i64p(m + O[O_NNUM]), 1)[0]
    if nnum <= 0:
        return 0
    adr = numba.carray(_i32p(_load_ptr(m + O[O_NUMADR])), nnum)
    data = _load_ptr(m + O[O_NUMDATA])
    for k in range(nnum):
        a = data + 8 * adr[k]
        head = _f64(a, 2)
        if head[0] == MAGIC:
            return a
    return 0


@numba.njit(nogil=True, cache=True)
def _nstate(m, instance, O):
    """The instance's attribute ``nstate`` (decimal): MuJoCo asks while compiling, before the numeric is in."""
    adr = numba.carray(_i32p(_load_ptr(m + O[O_ATTRADR])), instance + 1)[instance]
    text = _load_ptr(m + O[O_ATTR]) + adr
    n = 0
    for i in range(12):
        ch = numba.carray(_u8p(text + i), 1)[0]
        if ch < 48 or ch > 57:
            break
        n = 10 * n + (ch - 48)
    return n


@numba.njit(nogil=True, cache=True)
def _reset_wings(c, st):
    """The stabiliser's torque and every wing's state to their initial values (the header kept)."""
    so, n = int(c[C_OFF_STATE]), int(c[C_NWSTATE])
    for i in range(NS, so + n):
        st[i] = 0.0
    ro, nr = int(c[C_OFF_RESET]), int(c[C_NRESET])
    for j in range(nr):  # theta_min = +inf, theta_max = -inf of each wing
        st[so + int(c[ro + 2 * j])] = math.inf
        st[so + int(c[ro + 2 * j + 1])] = -math.inf


@numba.njit(nogil=True, cache=True)
def _reset(m, state, data, instance, O):
    """mj_resetData: the header to zero (no drive, no wind, no previous step); the next step then starts the wings
    from their initial state (_step does, whenever have_prev is 0)."""
    a = _constants_addr(m, O)
    if a == 0 or state == 0:
        return
    st = _f64(state, NS)
    for i in range(NS):
        st[i] = 0.0


@numba.njit(nogil=True, cache=True)
def _fingerprint(c, d, nbody, O):
    """A weighted sum of the wing bodies' positions and velocities: what this step's loads were computed from."""
    xpos = _f64(_load_ptr(d + O[O_XPOS]), 3 * nbody)
    cvel = _f64(_load_ptr(d + O[O_CVEL]), 6 * nbody)
    lo, cols = int(c[C_OFF_LAYOUT]), int(c[C_COLS])
    table = c[lo:].view(np.int64)  # (the layout's int64 bit patterns, see _pack)
    f = 0.0
    for k in range(int(c[C_NWINGS])):
        b = table[k * cols + 6]
        for j in range(6):
            f += (j + 1.0 + 7.0 * k) * cvel[6 * b + j] + (j + 2.0 + 7.0 * k) * xpos[3 * b + j % 3]
    return f


@numba.njit(nogil=True, cache=True, error_model="numpy")
def drive_step(st, ctrl, left, right, supply, t):
    """The drive of one step: both motors' voltages (V) of the command in the state header ``st`` (amplitude,
    differential, bias, split cycle, common split, frequency, time origin) at time ``t`` (s) into ``ctrl[left]``
    and ``ctrl[right]``, clipped to +-``supply`` V (drive.waveform's law; ``flapsim bench`` times it alone)."""
    f = st[P_FREQ]
    T = 1.0 / f
    tp = (t - st[P_T0]) % T
    A, dA, split, bias, common = st[P_AMP], st[P_DIFF], st[P_SPLIT], st[P_BIAS], st[P_COMMON]
    ctrl[left] = motor_voltage(A + dA, motor_sigma(common - split), bias, f, tp, supply)
    ctrl[right] = motor_voltage(A - dA, motor_sigma(common + split), bias, f, tp, supply)


@numba.njit(nogil=True, cache=True, error_model="numpy")
def _step(m, d, instance, O):
    a = _constants_addr(m, O)
    if a == 0:
        return
    c = _f64(a, NC)
    if c[C_READY] == 0.0:
        return  # prepared but not bound yet: apply nothing
    if c[C_VERSION] != VERSION:  # another layout's numeric: refused, and said by check() (the header's error
        # slots are the same in every version)
        psadr = numba.carray(_i32p(_load_ptr(m + O[O_PSADR])), instance + 1)[instance]
        head = _f64(_load_ptr(d + O[O_PS]) + 8 * psadr, NS)
        if head[P_ERR] == 0.0:
            head[P_ERRT] = numba.carray(_f64p(d + O[O_TIME]), 1)[0]
        head[P_ERR] = float(int(head[P_ERR]) | ERR_VERSION)
        return
    c = _f64(a, int(c[C_OFF_CONST]) + int(c[C_NCONST]))
    psadr = numba.carray(_i32p(_load_ptr(m + O[O_PSADR])), instance + 1)[instance]
    st = _f64(_load_ptr(d + O[O_PS]) + 8 * psadr, int(c[C_NSTATE]))
    t = numba.carray(_f64p(d + O[O_TIME]), 1)[0]
    nbody = int(c[C_NBODY])
    if st[P_PENDING] != 0.0:  # this step's loads and controls are written
        if t != st[P_TPREV] or _fingerprint(c, d, nbody, O) == st[P_FINGER]:
            return  # an RK4 stage (those come at later times) or another mj_forward of the same state
        # the state was changed after the mj_forward that computed this step's loads
        if st[P_FIRST] == 0.0:  # they are stale: said by check(), not applied silently
            if st[P_ERR] == 0.0:
                st[P_ERRT] = t
            st[P_ERR] = float(int(st[P_ERR]) | ERR_STALE)
            return
        st[P_HAVE] = 0.0  # the first step from the initial state: computed again, exactly, from the new one
    h = numba.carray(_f64p(m + O[O_H]), 1)[0]
    have = st[P_HAVE] != 0.0
    if have and t < st[P_TPREV] - (1e-9 * h + 1e-12 * abs(t)):
        have = False  # time went back without the plugin state (a user's restore): start afresh
    if not have:  # the first step: from the initial state, whenever (and whether) the reset ran
        _reset_wings(c, st)
        for k in (P_STATUS, P_STEPS, P_ERR, P_ERRT, P_LIFT, P_WORK):
            st[k] = 0.0
    nv = int(c[C_NV])
    dt = t - st[P_TPREV] if have else 0.0
    # the drive: the robot's voltage waveform (drive.waveform), held over the step
    if st[P_DRIVE] == DRIVE_VOLTAGE:
        mo = int(c[C_OFF_MOTORS])
        drive_step(st, _f64(_load_ptr(d + O[O_CTRL]), int(c[C_NU])), int(c[mo]), int(c[mo + 1]), c[C_SUPPLY], t)
    # the wind: steady + a smooth-edged gust (flapsim.scenario.WindProfile)
    wind = st[P_WNOW:P_WNOW + 3]  # (a slot of the state: nothing is allocated per step)
    up = gust_ramp(t, st[P_GT0], st[P_GDUR])
    for k in range(3):
        wind[k] = st[P_WIND + k] + (st[P_GUST + k] * up if up != 0.0 else 0.0)
    xpos = _f64(_load_ptr(d + O[O_XPOS]), 3 * nbody).reshape((nbody, 3))
    xmat = _f64(_load_ptr(d + O[O_XMAT]), 9 * nbody).reshape((nbody, 9))
    cvel = _f64(_load_ptr(d + O[O_CVEL]), 6 * nbody).reshape((nbody, 6))
    scom = _f64(_load_ptr(d + O[O_SCOM]), 3 * nbody).reshape((nbody, 3))
    xipos = _f64(_load_ptr(d + O[O_XIPOS]), 3 * nbody).reshape((nbody, 3))
    xfrc = _f64(_load_ptr(d + O[O_XFRC]), 6 * nbody).reshape((nbody, 6))
    qaccw = _f64(_load_ptr(d + O[O_QACCW]), nv)
    qfrc = _f64(_load_ptr(d + O[O_QFRC]), nv)
    nstab = int(c[C_NSTAB])
    # the integer tables are stored as int64 bit patterns (see _pack): read in place, nothing converted per step
    stab_dofs = numba.carray(_i64p(a + 8 * int(c[C_OFF_STAB_DOFS])), nstab)
    stab_inertia = c[int(c[C_OFF_STAB_INERTIA]):int(c[C_OFF_STAB_INERTIA]) + nstab]
    stab_torque = st[NS:NS + nstab]
    nw, rows, cols = int(c[C_NWINGS]), int(c[C_ROWS]), int(c[C_COLS])
    layout = numba.carray(_i64p(a + 8 * int(c[C_OFF_LAYOUT])), (rows, cols))
    status = numba.carray(_i64p(st.ctypes.data + 8 * int(c[C_OFF_STATUS])), nw)
    co, so = int(c[C_OFF_CONST]), int(c[C_OFF_STATE])
    cbuf = c[co:]
    sbuf = st[so:so + int(c[C_NWSTATE])]
    bits = fastpath.session_step(xpos, xmat, cvel, scom, xipos, xfrc, qaccw, qfrc, stab_dofs, stab_inertia,
                                 stab_torque, have, wind, dt, cbuf, sbuf, layout, status)
    # what the runner reads between native stretches: vertical aerodynamic impulse and work on the wings
    lift = 0.0
    work = 0.0
    for k in range(nw):
        b = layout[k, 6]
        root = layout[k, 7]
        lift += xfrc[b, 2]
        wx, wy, wz = cvel[b, 0], cvel[b, 1], cvel[b, 2]
        rx, ry, rz = xipos[b, 0] - scom[root, 0], xipos[b, 1] - scom[root, 1], xipos[b, 2] - scom[root, 2]
        vx = cvel[b, 3] + wy * rz - wz * ry
        vy = cvel[b, 4] + wz * rx - wx * rz
        vz = cvel[b, 5] + wx * ry - wy * rx
        work += (xfrc[b, 0] * vx + xfrc[b, 1] * vy + xfrc[b, 2] * vz
                 + xfrc[b, 3] * wx + xfrc[b, 4] * wy + xfrc[b, 5] * wz) * h
    st[P_LIFT] += lift * h
    st[P_WORK] += work
    if (bits & (_BADK | _BADL | _BADLAY)) != 0 and st[P_ERR] == 0.0:
        st[P_ERR] = float(bits & (_BADK | _BADL | _BADLAY))
        st[P_ERRT] = t
    st[P_STATUS] = float(int(st[P_STATUS]) | bits)
    st[P_STEPS] += 1.0
    st[P_TPREV] = t
    st[P_HAVE] = 1.0
    st[P_FINGER] = _fingerprint(c, d, nbody, O)
    st[P_FIRST] = 0.0 if have else 1.0
    st[P_PENDING] = 1.0


@numba.njit(nogil=True, cache=True)
def _advance(m, d, instance, O):
    """After the integration: the step is done; a held free body is put back (NativeAerodynamics.hold)."""
    a = _constants_addr(m, O)
    if a == 0:
        return
    c = _f64(a, NC)
    psadr = numba.carray(_i32p(_load_ptr(m + O[O_PSADR])), instance + 1)[instance]
    st = _f64(_load_ptr(d + O[O_PS]) + 8 * psadr, int(c[C_NSTATE]))
    st[P_PENDING] = 0.0
    if st[P_HOLD] != 0.0:
        qa, va = int(st[P_HQADR]), int(st[P_HVADR])
        qpos = _f64(_load_ptr(d + O[O_QPOS]), qa + 7)
        qvel = _f64(_load_ptr(d + O[O_QVEL]), va + 6)
        for k in range(7):
            qpos[qa + k] = st[P_HQ + k]
        for k in range(6):
            qvel[va + k] = st[P_HV + k]


def _build():
    """The callbacks MuJoCo calls: thin cfuncs over the kernels, closures over the struct offsets ``O``.

    numba caches a closure under a key that hashes its cells' contents (numba.core.caching, ``_index_key``).
    ``O`` is the same in every process of one MuJoCo build, so the callbacks load from the disk cache like the
    kernels, and a MuJoCo whose structs moved gets callbacks of its own (a new key), not stale ones.  The
    kernels take ``O`` as a tuple of ints (a value, not a pointer into this process)."""
    O = _offsets_tuple()

    @numba.cfunc(types.int32(types.intp, types.int32), nogil=True, cache=True)
    def nstate(m, instance):
        return _nstate(m, instance, O)

    @numba.cfunc(types.int32(types.intp, types.intp, types.int32), nogil=True, cache=True)
    def init(m, d, instance):
        return 0

    @numba.cfunc(types.void(types.intp, types.intp, types.intp, types.int32), nogil=True, cache=True)
    def reset(m, state, data, instance):
        _reset(m, state, data, instance, O)

    @numba.cfunc(types.void(types.intp, types.intp, types.int32, types.int32), nogil=True, cache=True)
    def compute(m, d, instance, capability):
        _step(m, d, instance, O)

    @numba.cfunc(types.void(types.intp, types.intp, types.int32), nogil=True, cache=True)
    def advance(m, d, instance):
        _advance(m, d, instance, O)

    return {"nstate": nstate, "init": init, "reset": reset, "compute": compute, "advance": advance}


class _mjpPlugin(ctypes.Structure):
    """mjpPlugin of mjplugin.h (MuJoCo 4): the name, attributes, capabilities and callbacks."""

    _fields_ = ([("name", ctypes.c_char_p), ("nattribute", ctypes.c_int),
                 ("attributes", ctypes.POINTER(ctypes.c_char_p)), ("capabilityflags", ctypes.c_int),
                 ("needstage", ctypes.c_int)]
                + [(n, ctypes.c_void_p) for n in (
                    "nstate", "nsensordata", "init", "destroy", "copy", "reset", "compute", "advance", "visualize",
                    "actuator_act_dot", "sdf_distance", "sdf_gradient", "sdf_staticdistance", "sdf_attribute",
                    "sdf_aabb")])


def _library():
    lib_dir = os.path.dirname(mujoco.__file__)
    names = [n for n in os.listdir(lib_dir) if n.startswith("libmujoco.so") or n.startswith("libmujoco.")]
    if not names:
        raise NativeUnavailable("MuJoCo's shared library was not found beside the mujoco package")
    return ctypes.CDLL(os.path.join(lib_dir, sorted(names)[0]))


def register() -> None:
    """Register the ``flapsim.aero`` plugin with MuJoCo (once per process; compiles the callbacks on first use)."""
    with _lock:
        if _registered:
            return
        try:
            fns = _build()
        except LayoutError as e:
            raise NativeUnavailable(str(e)) from None
        lib = _library()
        existing = lib.mjp_getPlugin
        existing.restype = ctypes.c_void_p
        existing.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
        if existing(PLUGIN.encode(), None):
            raise NativeUnavailable(f"another '{PLUGIN}' plugin is already registered in this process")
        plug = _mjpPlugin()
        lib.mjp_defaultPlugin(ctypes.byref(plug))
        plug.name = PLUGIN.encode()
        plug.capabilityflags = int(mujoco.mjtPluginCapabilityBit.mjPLUGIN_PASSIVE)
        attrs = (ctypes.c_char_p * 1)(b"nstate")
        plug.nattribute, plug.attributes = 1, ctypes.cast(attrs, ctypes.POINTER(ctypes.c_char_p))
        for name, f in fns.items():
            if not name.startswith("_"):
                setattr(plug, name, f.address)
        lib.mjp_registerPlugin.argtypes = [ctypes.c_void_p]
        slot = lib.mjp_registerPlugin(ctypes.byref(plug))
        if slot < 0:
            raise NativeUnavailable("MuJoCo refused to register the flapsim.aero plugin")
        _registered.update(fns=fns, plugin=plug, attributes=attrs, slot=slot)  # kept alive: MuJoCo holds their addresses


def available() -> bool:
    """Whether the native step can run in this process (registers the plugin)."""
    try:
        register()
    except NativeUnavailable:
        return False
    return True


def _pack(aero, model) -> tuple[np.ndarray, int]:
    """The constants numeric of a bound :class:`flapsim.coupling.Aerodynamics` (compiled backend), and the
    plugin state length."""
    arena = aero._arena
    rows, cols = arena.layout.shape
    nstab = len(aero._stab_dofs)
    motors = [model.actuator(n).id for n in ("motor_left", "motor_right")
              if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) >= 0]
    resets = [v for pair in arena.reset_positions() for v in pair]
    # integer tables as int64 bit patterns in the float64 numeric: the native step reads them in place
    parts = [("layout", np.ascontiguousarray(arena.layout, dtype=np.int64).ravel().view(np.float64)),
             ("stab_dofs", np.asarray(aero._stab_dofs, dtype=np.int64).view(np.float64)),
             ("stab_inertia", np.asarray(aero._stab_inertia, float)), ("motors", np.asarray(motors, float)),
             ("reset", np.asarray(resets, float))]
    head = np.zeros(NC)
    pos = NC
    body = []
    for name, arr in parts:
        head[C["off_" + name]] = pos
        body.append(arr)
        pos += arr.size
    head[C["off_const"]] = pos
    head[C["nconst"]] = arena.constants.size
    body.append(arena.constants)
    nw = len(aero.wings)
    nstate = NS + nstab + nw + arena.state.size
    head[C["magic"]], head[C["version"]], head[C["nstate"]], head[C["ready"]] = MAGIC, VERSION, nstate, 1.0
    head[C["nwings"]], head[C["nbody"]], head[C["nv"]], head[C["nu"]] = len(aero.wings), model.nbody, model.nv, model.nu
    head[C["nstab"]], head[C["rows"]], head[C["cols"]] = nstab, rows, cols
    head[C["nmotors"]], head[C["nreset"]] = len(motors), len(resets) // 2
    head[C["off_status"]] = NS + nstab
    head[C["off_state"]], head[C["nwstate"]] = NS + nstab + nw, arena.state.size
    # the waveform's clip: the motors' control range (the supply voltage, 18 V on the robot)
    head[C["supply"]] = float(min(model.actuator_ctrlrange[k, 1] for k in motors)) if motors else 0.0
    return np.concatenate([head] + body), nstate


def compile_model(spec: mujoco.MjSpec, *, config=None, stabilise_added_mass: bool = True) -> mujoco.MjModel:
    """Compile ``spec`` with the native step built in (the spec gains the plugin instance and the numeric).

    Bind the result with :class:`NativeAerodynamics` (same ``config``) before flying it; until then the
    plugin applies nothing.  The model may be edited in between (masses, springs: a randomised robot), but
    not its wings' declarations.
    """
    from .session import Aerodynamics

    register()
    plain = spec.compile()
    const, nstate = _pack(Aerodynamics(plain, config=config, backend="compiled",
                                       stabilise_added_mass=stabilise_added_mass), plain)
    head = np.zeros(const.size)
    head[C["magic"]], head[C["version"]], head[C["nstate"]] = MAGIC, VERSION, nstate
    spec.add_numeric(name=NUMERIC, data=head.tolist())
    spec.activate_plugin(PLUGIN)
    instance = spec.add_plugin(name="flapsim_aero", plugin_name=PLUGIN, active=True)
    instance.config = {"nstate": str(int(nstate))}
    return spec.compile()


class NativeAerodynamics:
    """The native step bound to a model from :func:`compile_model`: fills its constants, and reads and
    writes each MjData's native state.

    It keeps a :class:`flapsim.coupling.Aerodynamics` of the same model (``reference``) for what is not
    per step: the wings' names and declarations, the stabiliser (its artificial armature is added to the
    model here, as the Python step does), and views of a state copied out of an MjData (:meth:`sync`).

    Parameters
    ----------
    model : mujoco.MjModel
        From :func:`compile_model`.
    config : AeroConfig, optional
        The same options the model was compiled with.
    stabilise_added_mass : bool
        As :class:`flapsim.coupling.Aerodynamics`.
    """

    def __init__(self, model: mujoco.MjModel, *, config=None, stabilise_added_mass: bool = True):
        from .session import Aerodynamics

        register()
        self.model = model
        try:
            k = model.numeric(NUMERIC).id
        except KeyError:
            raise ValueError(f"the model has no '{NUMERIC}' numeric: compile it with "
                             "flapsim.coupling.native.compile_model") from None
        self.reference = Aerodynamics(model, config=config, backend="compiled",
                                      stabilise_added_mass=stabilise_added_mass)
        const, nstate = _pack(self.reference, model)
        adr, size = int(model.numeric_adr[k]), int(model.numeric_size[k])
        if size != const.size or int(model.numeric_data[adr + C["nstate"]]) != nstate:
            raise ValueError("the model's native layout does not match these wings and options: compile it with "
                             "compile_model and the same config")
        model.numeric_data[adr:adr + size] = const
        self._const = model.numeric_data[adr:adr + size]
        ours = [i for i in range(model.nplugin) if int(model.plugin[i]) == _registered["slot"]]
        if not ours:
            raise ValueError("the model has no flapsim.aero plugin instance")
        self._instance = ours[0]
        self._psadr = int(model.plugin_stateadr[self._instance])
        self.nstate = nstate
        self.wings = self.reference.wings
        # per MjData (dropped with it): the views check() reads and the bad-acceleration warnings it has seen
        self._badqacc: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    # -- the state of one MjData ------------------------------------------------------------------------
    def state(self, data: mujoco.MjData) -> np.ndarray:
        """The native state of ``data`` (a writable view of its plugin_state)."""
        return data.plugin_state[self._psadr:self._psadr + self.nstate]

    def wing_slice(self) -> slice:
        """Where the wings' state buffer lies in :meth:`state`: the same values, in the same order, as the
        Python engine's arena (``Aerodynamics.restore`` takes them)."""
        start = int(self._const[C["off_state"]])
        return slice(start, start + int(self._const[C["nwstate"]]))

    def command(self, data: mujoco.MjData, cmd, *, t0: float | None = None) -> None:
        """Drive ``data``'s motors with the voltage waveform of ``cmd`` (a VoltageCommand) from its next step;
        ``t0``: the waveform's time origin, s (default: keep the current one)."""
        if int(self._const[C["nmotors"]]) != 2:  # the step writes both motors' controls through raw pointers
            raise ValueError("command: the model has no motor_left and motor_right actuators to drive")
        st = self.state(data)
        st[S["drive"]] = DRIVE_VOLTAGE
        st[S["amplitude"]], st[S["differential"]], st[S["bias"]], st[S["split_cycle"]], st[S["common_split"]] = (
            cmd.amplitude, cmd.differential, cmd.bias, cmd.split_cycle, cmd.common_split)
        st[S["frequency"]] = cmd.frequency
        if t0 is not None:
            st[S["t0"]] = t0

    def wind(self, data: mujoco.MjData, steady=(0.0, 0.0, 0.0), gust=(0.0, 0.0, 0.0), start: float = 0.0,
             duration: float = 0.0) -> None:
        """The wind of ``data``: ``steady`` (m/s, world) plus ``gust`` (m/s) over [start, start + duration] s
        with smooth edges (see :class:`flapsim.scenario.WindProfile`)."""
        st = self.state(data)
        vals = np.concatenate([np.asarray(steady, float), np.asarray(gust, float), [start, duration]])
        if vals.shape != (8,) or not np.all(np.isfinite(vals)) or duration < 0:
            raise ValueError(f"wind: steady and gust must be three finite m/s each, start and duration finite "
                             f"(duration >= 0), got {steady!r}, {gust!r}, {start!r}, {duration!r}")
        st[S["wind_x"]:S["gust_duration"] + 1] = vals

    def hold(self, data: mujoco.MjData, joint: int, qpos=None, qvel=None) -> None:
        """Hold free joint ``joint`` of ``data`` at ``qpos`` (7) and ``qvel`` (6; default its current ones) after
        every step, inside MuJoCo (as setting them from Python after each ``mj_step`` would); see :meth:`free`."""
        m = self.model
        if int(m.jnt_type[joint]) != int(mujoco.mjtJoint.mjJNT_FREE):
            raise ValueError(f"hold: joint {joint} is not a free joint")
        qa, va = int(m.jnt_qposadr[joint]), int(m.jnt_dofadr[joint])
        q = data.qpos[qa:qa + 7] if qpos is None else np.asarray(qpos, dtype=float)
        v = data.qvel[va:va + 6] if qvel is None else np.asarray(qvel, dtype=float)
        st = self.state(data)
        st[S["hold_qadr"]], st[S["hold_vadr"]] = qa, va
        st[S["hold_q0"]:S["hold_q0"] + 7] = q
        st[S["hold_v0"]:S["hold_v0"] + 6] = v
        st[S["hold"]] = 1.0

    def free(self, data: mujoco.MjData) -> None:
        """End :meth:`hold`."""
        self.state(data)[S["hold"]] = 0.0

    def check(self, data: mujoco.MjData) -> None:
        """Raise the error of the steps since the last check: a non-finite wing load or kinematics
        (NonFiniteForceError), or MuJoCo's auto-reset after a bad acceleration (SimulationDivergedError).

        Per-step runs (the trim's held flights, the orbit's settling flight) check after every step, so the
        common case, nothing new, reads two numbers through views kept per MjData."""
        seen = self._badqacc.get(data)
        if seen is None:  # [the warning counters (a view), the plugin state (a view), BADQACC count seen]
            seen = self._badqacc[data] = [data.warning.number, self.state(data), 0]
        warn, st, count = seen
        bad = int(warn[_BADQACC])
        err = int(st[_ERROR])
        if bad == count and not err:
            return
        from .session import NonFiniteForceError, auto_reset

        diverged = auto_reset(bad, count, data.time, self.model.opt.timestep)
        seen[2] = bad
        if diverged is not None:
            raise diverged
        if err & ERR_STALE:
            raise RuntimeError(
                f"the state was changed after the mj_forward at t = {st[S['error_t']]:.6g} s that computed that "
                "step's aerodynamic loads (the native step computes them once per step, at the first mj_forward): "
                "set qpos/qvel before calling mj_forward, or call mj_resetData")
        if err & ERR_VERSION:
            raise RuntimeError("this model's flapsim.native numeric was written by another flapsim version (a saved "
                               "model): bind it again with NativeAerodynamics(model) before stepping it; nothing "
                               "was applied")
        if err & ERR_LAYOUT:
            raise RuntimeError(f"at t = {st[S['error_t']]:.6g} s the native step found its wing state not matching "
                               "its layout (a bug: please report it); nothing was applied from then on")
        if err:
            what = "kinematics" if err & ERR_KINEMATICS else "load"
            raise NonFiniteForceError(f"a wing's {what} became non-finite at t = {st[S['error_t']]:.6g} s; "
                                      "its force was set to zero from then on")

    def step(self, data: mujoco.MjData, n: int = 1) -> None:
        """``mj_step(model, data, nstep=n)`` (MuJoCo's own loop: the native step runs inside), then :meth:`check`."""
        mujoco.mj_step(self.model, data, nstep=int(n))
        self.check(data)

    def sync(self, data: mujoco.MjData):
        """Copy ``data``'s wing states into :attr:`reference`'s arrays, so that its ``wing(name)`` views show
        them (for logging); returns the reference."""
        c = self._const
        so, n = int(c[C["off_state"]]), int(c[C["nwstate"]])
        self.reference._arena.state[:] = self.state(data)[so:so + n]
        self.reference._counter[0] += 1  # the lazily built loads are stale
        return self.reference
