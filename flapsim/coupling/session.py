"""The MuJoCo coupling: kinematics out of MjData, wrenches into ``xfrc_applied``.

:class:`Aerodynamics` binds the wings declared in an MJCF model to the
indicial-Polhamus model.  One mechanism, :meth:`Aerodynamics.apply`, reads the
current kinematics of every wing, advances each wing's wake state when (and
only when) the simulation has moved on to a new accepted step, and writes one
wrench per wing body.  Three ways in use it:

* :meth:`Aerodynamics.step` -- an explicit step for your own loop;
* :meth:`Aerodynamics.installed` -- a context manager that installs a global
  control callback, so that any loop that calls ``mj_step`` flies, the passive
  viewer included;
* :class:`DmControlHook` -- ``before_substep(physics, random_state)`` for
  dm_control, which recompiles its model on reset.

Once per accepted step: MuJoCo calls the control callback once per RK4 stage
(at t, t+h/2, t+h/2, t+h) and on every ``mj_forward``.  The wake state advances
on the first call at a new time; the RK4 stages of that step and any further
``mj_forward`` at the same time re-apply the same wrench (the aerodynamic
loads are held over the step).  A call at an earlier time (``mj_resetData``,
or restoring an earlier state) resets the wake state.

flapsim owns the ``xfrc_applied`` rows of the wing bodies: they are
overwritten at every call.  MuJoCo's own fluid model is switched off (the
density is read, then ``opt.density`` and ``opt.viscosity`` are set to 0 in
the model flapsim is given) so that it does not act on top.  flapsim keeps
what it changed in a model (the density, the stabiliser's armature) with the
model, so that a second :class:`Aerodynamics` of the same model binds to the
same fluid and adds no armature twice.

One :class:`Aerodynamics` carries the wake state of one simulation: stepping a
second ``MjData`` with it is an error (bind one per ``MjData``).  MuJoCo's
automatic reset of a diverged simulation (bad acceleration) is an error, not a
user reset.  The integrator and timestep are read at every step, so changing
them after binding (as MuJoCo's viewer lets one) is handled.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import sys
import warnings
import weakref
from typing import Callable

import mujoco
import numpy as np

from ..aero import COMPONENT_NAMES, AeroConfig, StripKinematics, WingAero, WingLoads
from ..aero.model import resolve_backend
from .declaration import WingDeclaration, parse_declarations

__all__ = ["Aerodynamics", "DmControlHook", "NonFiniteForceError", "SimulationDivergedError", "WingState",
           "MIN_STEPS_PER_WINGBEAT"]

#: Fewer steps per wingbeat than this and the mean lift moves by more than 1 % (measured on Robofly,
#: see README "Convergence"); a warning is given below it.
MIN_STEPS_PER_WINGBEAT = 200


fastpath = None  # flapsim.coupling.fastpath, imported with the first compiled session (numba)

#: What flapsim changed in each model it bound: {"density", "viscosity"} as the user gave them, and the
#: artificial armature added per dof {dof: inertia}.  Kept with the model (weakly), not with a binding.
_BOUND_MODELS: "weakref.WeakKeyDictionary[mujoco.MjModel, dict]" = weakref.WeakKeyDictionary()


class SimulationDivergedError(RuntimeError):
    """MuJoCo reset a diverged simulation (bad acceleration): the run's results after that are not valid."""
fastpath_REVERSAL = 1  # the status bit of a stroke reversal (= fastpath.REVERSAL, without importing numba)


def auto_reset(bad: int, seen: int, t: float, timestep: float):
    """The error for MuJoCo's auto-reset after a bad acceleration, or None: ``bad`` is the data's
    mjWARN_BADQACC count now, ``seen`` the count at the last look (a lower count now: the counters were
    cleared by mj_resetData, a user reset: counted from 0 again)."""
    if bad < seen:
        seen = 0
    if bad <= seen:
        return None
    return SimulationDivergedError(
        f"MuJoCo reset the simulation after a bad acceleration (warning {bad}, now at t = {t:.6g} s): it "
        f"diverged; try a smaller timestep (now {timestep:g} s)")


_ANNOUNCED = False


def _announce_compilation() -> None:
    """Say so once per process if numba has no cached kernels yet (the first call then compiles for ~20 s).

    The cache is beside the sources (``__pycache__``), or under ``$NUMBA_CACHE_DIR`` when that is set (numba
    then keeps it there, in a folder per source tree)."""
    global _ANNOUNCED
    if _ANNOUNCED:
        return
    _ANNOUNCED = True
    from pathlib import Path

    kernel = fastpath.session_step.py_func
    cache = Path(kernel.__code__.co_filename).resolve().parent / "__pycache__"
    index = f"fastpath.session_step-{kernel.__code__.co_firstlineno}.py{sys.version_info[0]}{sys.version_info[1]}.nbi"
    import os

    where = os.environ.get("NUMBA_CACHE_DIR")
    if where:
        cache = Path(where)
        cached = cache.is_dir() and any(cache.rglob(index))
    else:
        cached = (cache / index).exists()
    if not cached:
        print("flapsim: compiling the aerodynamics kernels for this machine (once, about 20 s; cached in "
              f"{cache})", file=sys.stderr, flush=True)


class NonFiniteForceError(FloatingPointError):
    """A wing's force or wake state became NaN or infinite."""


class WingState:
    """What the coupling knows about one wing after the last accepted step (for logging).

    Every attribute is a fresh copy (the coupling reuses its buffers from step to step).

    Attributes
    ----------
    loads : WingLoads or None
        Every component's strip loads (built when first asked for).
    force, torque : ndarray, shape (3,)
        The wrench written to ``xfrc_applied`` (world frame, N and N m about the body's COM).
    strip_points : ndarray, shape (n, 3)
        World positions of the strip hinge points, m.
    normal, chord, span, up, stroke_dir : ndarray, shape (3,)
        World unit vectors of the wing (normal, LE->TE, root->tip), of the stroke-plane normal and of
        the +theta direction at the wing.
    theta, psi, beta : float
        Stroke, deviation and pitch angles, rad (paper Fig. 35).
    reversal : bool
        A stroke reversal happened at the last step.
    """

    def __init__(self, n: int = 0, status=None, index: int = 0, counter=None):
        self._wrench = np.zeros(6)
        self._P = np.zeros((n, 3))
        self._vec = np.zeros((5, 3))  # normal, chord, span, up, stroke direction
        self._ang = np.zeros(3)  # theta, psi, beta
        # the session's per-wing status bits (fastpath.REVERSAL, ...) and its accepted-step counter
        self._status = np.zeros(1, dtype=np.int64) if status is None else status
        self._index = index
        self._counter = np.zeros(1, dtype=np.int64) if counter is None else counter
        self._loads: WingLoads | None = None
        self._loads_step = -1
        self._make_loads: Callable[[], WingLoads] | None = None
        self._arrays = (None, None)  # (component loads (6, 3, n), total (3, n)) of the last step, not copied

    @property
    def _stepped(self) -> bool:
        return bool(self._counter[0] > 0)

    @property
    def reversal(self) -> bool:
        return bool(self._status[self._index] & 1)

    @property
    def loads(self) -> WingLoads | None:
        step = int(self._counter[0])
        if self._make_loads is not None and step > 0 and self._loads_step != step:
            self._loads, self._loads_step = self._make_loads(), step
        return self._loads

    force = property(lambda self: self._wrench[:3].copy())
    torque = property(lambda self: self._wrench[3:].copy())
    strip_points = property(lambda self: self._P.copy() if self._stepped else None)
    normal = property(lambda self: self._vec[0].copy())
    chord = property(lambda self: self._vec[1].copy())
    span = property(lambda self: self._vec[2].copy())
    up = property(lambda self: self._vec[3].copy())
    stroke_dir = property(lambda self: self._vec[4].copy())
    theta = property(lambda self: float(self._ang[0]))
    psi = property(lambda self: float(self._ang[1]))
    beta = property(lambda self: float(self._ang[2]))

    def strip_forces(self, names=None) -> np.ndarray:
        """World force on each strip, N, shape (n, 3): the total, or the sum of component ``names``."""
        tot = self.loads.total(names)
        F_N, F_P = tot.F_N, tot.F_P
        return F_N[:, None] * self._vec[0][None, :] - F_P[:, None] * self._vec[1][None, :]

    def lift_and_drag_into(self, i: int, sign: float, lift: np.ndarray, drag: np.ndarray, by: np.ndarray) -> None:
        """Write the last step's lift (along :attr:`up`) and drag (against :attr:`stroke_dir` times ``sign``, N)
        into ``lift[i]`` and ``drag[i]``, and each component's (COMPONENT_NAMES order) into ``by[0, :, i]`` and
        ``by[1, :, i]``: one compiled call, nothing copied (a traced run's loop: flapsim.robofly)."""
        arr = self._arrays[0] if self._stepped else None
        if arr is None:
            arr = self.loads.array
        if fastpath is None:  # numba not imported (reference sessions only): the same in numpy
            up, H = self._vec[3], self._vec[4]
            vec = self.component_forces()
            by[0, :, i], by[1, :, i] = vec @ up, -(vec @ H) * sign
            lift[i], drag[i] = self._wrench[:3] @ up, -(self._wrench[:3] @ H) * sign
            return
        fastpath.lift_and_drag(arr, self._vec, self._wrench, float(sign), int(i), lift, drag, by)

    def component_forces(self) -> np.ndarray:
        """World force of every component (in COMPONENT_NAMES order) on the whole wing, N, shape (6, 3).

        Read from the last step's arrays as they are (:attr:`loads` would copy them into a WingLoads)."""
        arr = self._arrays[0] if self._stepped else None
        if arr is None:
            arr = self.loads.array
        sums = arr[:, :2].sum(axis=2)  # (F_N, F_P) of each component, summed over the strips
        return sums[:, 0, None] * self._vec[0] - sums[:, 1, None] * self._vec[1]


class _Wing:
    """One declared wing bound to its model: geometry resolved once, state carried."""

    def __init__(self, decl: WingDeclaration, model: mujoco.MjModel, rho: float, config: AeroConfig, backend: str,
                 status=None, index: int = 0, counter=None):
        self.decl = decl
        self.name = decl.name
        self.body = decl.body_id
        self.root = int(model.body_rootid[decl.body_id])
        self.aero = WingAero(decl.wing, rho=rho, config=config, backend=backend)
        self.state = self.aero.initial_state()
        w = decl.wing
        n = w.n_strips
        self.p_body = decl.origin[None, :] + w.r[:, None] * decl.span[None, :]  # strip hinge points, body frame
        self.e_c, self.e_s = decl.chord_axis, decl.span
        self.e_n = np.cross(decl.span, decl.chord_axis)  # "upper" normal: (e_c, e_n, e_s) right-handed
        self.E_body = np.column_stack([self.e_c, self.e_s, self.e_n])
        self.up_body = decl.up_body
        self.u_N_prev = np.zeros(n)
        self.beta_dot_prev = np.zeros(n)
        self.e_ref = None  # reference radial direction in the up-body frame (stroke angle 0)
        self.out = WingState(n, status, index, counter)
        # buffers of the compiled step: strip kinematics, loads
        self.kin = np.zeros((6, n))  # u_P, u_N, beta_dot, u_N_dot, beta_ddot, beta
        self.loads_buf = np.zeros((len(COMPONENT_NAMES), 3, n))
        self.total_buf = np.zeros((3, n))
        self.w_N_buf = np.zeros(n)
        self.up_local = np.array(decl.up, dtype=float)

    def reset(self) -> None:
        self.state.reset()
        self.u_N_prev[:] = 0.0
        self.beta_dot_prev[:] = 0.0


def _frame(data, body):
    return data.xpos[body], data.xmat[body].reshape(3, 3)


def _cross(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs ~40 us in a hot loop)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class Aerodynamics:
    """The indicial-Polhamus aerodynamics of every wing declared in ``model``.

    Parameters
    ----------
    model : mujoco.MjModel
        A model with ``flapsim.wing.*`` declarations (see
        :mod:`flapsim.coupling.declaration`).  Its ``opt.density`` and
        ``opt.viscosity`` are set to 0 after the density has been read.
    config : AeroConfig, optional
        Model options, the same for every wing.
    wind : array_like (3,) or callable, optional
        Uniform wind velocity in the world frame, m/s, or a function of
        simulation time returning it.  Default still air.
    stabilise_added_mass : bool, optional
        The added-mass forces use accelerations of the previous step (an
        explicit, loosely coupled scheme), which diverges when the added
        inertia outweighs the wing's own (as PteraSoftware found when coupling to MuJoCo: all wings in oil,
        insect wings in air).  With this on (default), each declared wing joint
        gets an artificial inertia M~ of half its largest added inertia in
        ``dof_armature``, cancelled by ``qfrc_applied = M~ qacc`` of the previous
        step, so that the coupling's loop gain stays below 1 whatever the
        added-mass ratio; the physics is unchanged to first order in the step.
        flapsim then owns those ``qfrc_applied`` entries.
    backend : {"auto", "compiled", "reference"}
        ``"compiled"``: each wing's step (kinematics, loads, wrench) is one
        numba kernel (:mod:`flapsim.coupling.fastpath`); ``"reference"``: the
        numpy code, the definition the compiled path is tested against.
        ``"auto"`` (default): compiled when numba imports.
    """

    def __init__(self, model: mujoco.MjModel, *, config: AeroConfig | None = None,
                 wind: np.ndarray | Callable[[float], np.ndarray] | None = None,
                 stabilise_added_mass: bool = True, backend: str = "auto"):
        self.model = model
        bound = _BOUND_MODELS.get(model)
        if bound is None or float(model.opt.density) > 0.0:  # the model's own fluid (again, if the user set it)
            bound = {"density": float(model.opt.density), "viscosity": float(model.opt.viscosity),
                     "armature": {} if bound is None else bound["armature"]}
        decls = parse_declarations(model, density=bound["density"])
        _BOUND_MODELS[model] = bound
        self._bound = bound
        self.rho = bound["density"]
        self.config = AeroConfig() if config is None else config
        model.opt.density = 0.0
        model.opt.viscosity = 0.0
        self._status = np.zeros(max(len(decls), 1), dtype=np.int64)  # per-wing status bits of the last step
        self._counter = np.zeros(1, dtype=np.int64)  # accepted steps since the last reset (for lazy loads)
        self.wings = [_Wing(d, model, self.rho, self.config, backend, self._status, k, self._counter)
                      for k, d in enumerate(decls)]
        for w in self.wings:
            w.make_loads = (lambda w=w: self._loads_from_buffers(w))
        self.backend = self.wings[0].aero.backend if self.wings else resolve_backend(backend)
        self._views = None  # (MjData, its arrays) for the compiled step
        if self.backend == "compiled":
            global fastpath
            from . import fastpath

            _announce_compilation()
        self._wind = wind
        self._steady_wind = None
        self._wind_now = self._wind_at(0.0)
        self._rk4 = int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
        self._h = float(model.opt.timestep)
        self._t_commit: float | None = None
        self._pending_stages = 0
        self._error: BaseException | None = None
        self._warned_resolution = False
        self._data_addr = None  # the MjData whose wake state this binding carries
        self._badqacc = 0  # MuJoCo's bad-acceleration warnings seen so far
        self.steps = 0
        self._init_reference()
        self._arena = None
        if self.backend == "compiled":
            self._arena = fastpath.Arena(self.wings, status=self._status)  # every array the kernel touches
            for w in self.wings:
                w.state.__dict__.pop("_kernel_args", None)
                w.out._make_loads, w.out._arrays = w.make_loads, (w.loads_buf, w.total_buf)
        self._observers: list = []
        self._stab_dofs = np.zeros(0, dtype=int)
        self._stab_inertia = np.zeros(0)
        self._stab_torque = np.zeros(0)
        if stabilise_added_mass:
            self._init_stabiliser()

    # -- set-up --------------------------------------------------------------
    def set_wind(self, wind) -> None:
        """Replace the wind (as the constructor's ``wind``) from the next step on."""
        self._wind = wind
        self._steady_wind = None

    def _wind_at(self, t: float) -> np.ndarray:
        w = self._wind
        if not callable(w):
            if self._steady_wind is None:  # validated once
                self._steady_wind = np.zeros(3) if w is None else self._checked_wind(w)
            return self._steady_wind
        return self._checked_wind(w(t))

    @staticmethod
    def _checked_wind(value) -> np.ndarray:
        try:
            v = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"wind must be three finite numbers (m/s, world frame), got {value!r}") from None
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"wind must be three finite numbers (m/s, world frame), got {v!r}")
        return v

    def _init_reference(self) -> None:
        """Stroke angle 0: each wing's span direction in the model's reference pose (qpos0)."""
        d = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, d)
        for w in self.wings:
            _, R = _frame(d, w.body)
            _, Ru = _frame(d, w.up_body)
            up = Ru @ w.decl.up
            e = R @ w.e_s
            e = e - (e @ up) * up
            n = np.linalg.norm(e)
            if n < 1e-9:
                raise ValueError(f"wing '{w.name}': the span axis is along the stroke-plane normal 'up'")
            w.e_ref = Ru.T @ (e / n)

    def _init_stabiliser(self) -> None:
        """Artificial joint inertia M~ = half the largest added inertia of each wing joint (see class doc)."""
        m, d = self.model, mujoco.MjData(self.model)
        mujoco.mj_kinematics(m, d)
        kf = self.config.kutta_fraction
        dofs, inertia = [], []
        for w in self.wings:
            wing = w.decl.wing
            b, a, dr = wing.b, wing.a, wing.dr
            m_n = (1.0 + 2.0 * kf) * math.pi * self.rho * b * b * dr  # normal added mass per strip, kg (eqs. 67, 70)
            # added inertia about the hinge per strip, kg m^2 (eqs. 88, 92 with the errata's factor)
            i_h = math.pi * self.rho * b**4 * dr * np.abs((a * a + 0.125) - kf * (2 * a - 0.5) * (0.5 - a))
            xp, R = _frame(d, w.body)
            P = xp + w.p_body @ R.T
            for j in (w.decl.stroke_joint, w.decl.deviation_joint, w.decl.pitch_joint):
                if j is None:
                    continue
                axis, anchor = d.xaxis[j], d.xanchor[j]
                arm = P - anchor
                dist2 = np.sum(arm * arm, axis=1) - (arm @ axis) ** 2  # squared distance from the axis
                # largest: wing normal along the motion of every strip, plus the hinge inertia about the axis
                I_add = float(np.sum(m_n * dist2) + np.sum(i_h) * (float(axis @ (R @ w.e_s)) ** 2))
                dofs.append(int(m.jnt_dofadr[j]))
                inertia.append(0.5 * I_add)
        self._stab_dofs = np.array(dofs, dtype=int)
        self._stab_inertia = np.array(inertia)
        self._stab_torque = np.zeros(len(dofs))
        added = self._bound.setdefault("armature", {})
        for dof, inertia in zip(self._stab_dofs, self._stab_inertia):
            # a second binding of the same model finds the armature already there: it adds only the difference
            extra = float(inertia) - added.get(int(dof), 0.0)
            if extra > 0.0:
                m.dof_armature[dof] += extra
                added[int(dof)] = float(inertia)
        self._stab_inertia = np.array([added[int(d)] for d in self._stab_dofs])

    def add_observer(self, fn: Callable[["Aerodynamics", mujoco.MjData], None]) -> None:
        """Call ``fn(aero, data)`` after every accepted step's loads are computed (for logging).

        ``data`` then holds the state the loads belong to, whichever way in
        (explicit step, callback, dm_control) drives the simulation.
        """
        self._observers.append(fn)

    def remove_observer(self, fn) -> None:
        self._observers.remove(fn)

    @property
    def wing_names(self) -> list[str]:
        return [w.name for w in self.wings]

    def wing(self, name: str) -> WingState:
        """What the last accepted step gave for wing ``name``."""
        for w in self.wings:
            if w.name == name:
                return w.out
        raise KeyError(f"no wing named {name!r}; wings: {', '.join(self.wing_names)}")

    def restore(self, state: np.ndarray, *, t_prev: float) -> None:
        """Take the wings' whole state (wake, indicial states, previous-step values) from ``state``, the
        native engine's buffer of the same wings (``NativeAerodynamics.state(d)[wing_slice()]``), whose last
        step was at ``t_prev`` (s): the next step at ``t_prev`` + h continues that simulation.  Set the
        MjData's own state (``mj_setState``, the warm start included) to the same moment."""
        if self._arena is None:
            raise ValueError("restore needs the compiled backend (the native engine's layout)")
        state = np.asarray(state, dtype=float)
        if state.shape != self._arena.state.shape:
            raise ValueError(f"restore: {state.size} values for a wing state of {self._arena.state.size}")
        self._arena.state[:] = state
        self._t_commit = float(t_prev)
        self._pending_stages = 0
        self._data_addr = None  # (the MjData set to that moment binds at its next step)

    def reset(self) -> None:
        """Forget every wake state; the next step starts impulsively."""
        for w in self.wings:
            w.reset()
        self._t_commit = None
        self._pending_stages = 0
        self.steps = 0

    # -- the mechanism ---------------------------------------------------------
    def apply(self, data: mujoco.MjData, *, kinematics_ready: bool = False, _in_callback: bool = False) -> None:
        """Write the wings' wrenches for the current state of ``data``.

        Advances the wake states if ``data.time`` is a new accepted step (see
        the module docstring); otherwise re-applies the current wrenches.
        ``kinematics_ready`` says that ``data``'s positions and velocities are
        already computed for its state (inside a MuJoCo callback they are).
        """
        if self._error is not None:
            raise self._error
        opt = self.model.opt
        self._h = float(opt.timestep)  # read every step: the viewer lets a user change them
        self._rk4 = int(opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
        addr = data._address
        if self._data_addr is not None and addr != self._data_addr and self._t_commit is not None:
            raise RuntimeError(
                "this Aerodynamics carries the wake state of another MjData: bind one Aerodynamics per MjData "
                "(Aerodynamics(model) again for each simulation)")
        self._data_addr = addr
        bad = int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        diverged = auto_reset(bad, self._badqacc, data.time, self._h)
        self._badqacc = bad
        if diverged is not None:
            self._error = diverged
            raise self._error
        t = float(data.time)
        eps = 1e-9 * self._h + 1e-12 * abs(t)
        tc = self._t_commit
        if tc is not None and t < tc - eps:
            self.reset()  # time went back: mj_resetData or a restored earlier state
            tc = None
        if tc is not None:
            if self._pending_stages and tc + eps < t <= tc + self._h + eps:
                self._pending_stages -= 1  # an RK4 stage of the committed step
                self._write(data)
                return
            if abs(t - tc) <= eps:
                self._write(data)  # another mj_forward at the same time
                return
        if not kinematics_ready:
            mujoco.mj_kinematics(self.model, data)
            mujoco.mj_comPos(self.model, data)
            mujoco.mj_comVel(self.model, data)
        dt = 0.0 if tc is None else t - tc
        if self._stab_dofs.size and self._arena is None:
            # cancel the artificial inertia with last step's acceleration (0 after a reset); the compiled
            # step does this itself
            self._stab_torque = self._stab_inertia * (data.qacc_warmstart[self._stab_dofs] if tc is not None else 0.0)
        self._have_prev = tc is not None
        self._advance(data, t, dt)
        self._t_commit = t
        # inside mj_step with RK4 three stage calls follow (t+h/2, t+h/2, t+h); without a callback none do
        self._pending_stages = 3 if (self._rk4 and _in_callback) else 0
        if self._arena is None:
            self._write(data)  # (the compiled step has written the wrenches and the stabiliser's torque)
        for fn in self._observers:
            fn(self, data)

    def step(self, data: mujoco.MjData, n: int = 1) -> None:
        """Advance the simulation by ``n`` steps of ``mj_step`` with the aerodynamics applied."""
        for _ in range(int(n)):
            self.apply(data)
            mujoco.mj_step(self.model, data)

    def _write(self, data) -> None:
        xf = data.xfrc_applied
        for w in self.wings:
            xf[w.body] = w.out._wrench
        if self._stab_dofs.size:
            data.qfrc_applied[self._stab_dofs] = self._stab_torque

    def _advance(self, data, t: float, dt: float) -> None:
        self._wind_now = self._wind_at(t)
        if self.backend == "compiled":
            self._step_compiled(data, t, dt)
        else:
            results = [self._wing_step_reference(w, data, t, dt) for w in self.wings]
            for w, wrench in zip(self.wings, results):
                w.out._wrench[:] = wrench
            self._any_status = int(self._status.any())
        self.steps += 1
        self._counter[0] += 1  # never reset: it keys the wings' lazily built loads
        if not self._warned_resolution and self._any_status:
            self._check_resolution(t)

    def _step_compiled(self, data, t: float, dt: float) -> None:
        views = self._views
        if views is None or views[0] is not data:
            views = self._views = (data, (data.xpos, data.xmat, data.cvel, data.subtree_com, data.xipos,
                                          data.xfrc_applied, data.qacc_warmstart, data.qfrc_applied, self._stab_dofs,
                                          self._stab_inertia, self._stab_torque))
        self._any_status = self._arena.step(*views[1], self._have_prev, self._wind_now, dt)
        if self._any_status:  # a reversal, or a failure to report
            if self._any_status & fastpath.BAD_LAYOUT:
                raise RuntimeError("flapsim's compiled step found its wing state buffers not matching their layout "
                                   "(a bug: please report it); nothing was applied")
            for w, st in zip(self.wings, self._status):
                if st & fastpath.BAD_KINEMATICS:
                    raise NonFiniteForceError(f"wing '{w.name}' at t = {t:.6g} s: its kinematics became non-finite")
                if st & fastpath.BAD_LOADS:
                    w.out._wrench[:] = 0.0
                    self._raise_non_finite(w, w.loads_buf, t)

    def _loads_from_buffers(self, w: _Wing) -> WingLoads:
        st, o = w.state, w.out
        return WingLoads(w.loads_buf.copy(), w.aero._mask, beta=w.kin[5].copy(), b=w.aero._b, a=w.aero._a,
                         time=st.time, downwash=st.downwash, w_N=w.w_N_buf.copy(), s=st.s.copy(),
                         stroke=st.strokes, reversal=o.reversal, total=w.total_buf.copy())

    @staticmethod
    def _raise_non_finite(w: _Wing, array, t: float):
        bad = [n for i, n in enumerate(COMPONENT_NAMES) if not np.all(np.isfinite(array[i]))]
        raise NonFiniteForceError(
            f"wing '{w.name}': the {', '.join(bad) or 'total'} load became non-finite at t = {t:.6g} s; "
            "no force was written"
        )

    def _wing_step_reference(self, w: _Wing, data, t: float, dt: float):
        xp, R = _frame(data, w.body)
        P = xp + w.p_body @ R.T  # strip hinge points, world
        E = R @ w.E_body  # columns: chord (LE->TE), span (root->tip), normal, world
        E_c, E_s, E_n = E[:, 0], E[:, 1], E[:, 2]
        ox, oy, oz = data.cvel[w.body, :3]
        # v(P) = v_c + omega x (P - c), c the subtree COM of the tree (MuJoCo's com-based cvel)
        skew_T = np.array([[0.0, oz, -oy], [-oz, 0.0, ox], [oy, -ox, 0.0]])
        v = data.cvel[w.body, 3:] + (P - data.subtree_com[w.root]) @ skew_T
        v_rel = self._wind_now - v  # fluid relative to the strips
        u_P = v_rel @ E_c
        u_N = v_rel @ E_n
        beta_dot = np.full(u_N.shape, -(ox * E_s[0] + oy * E_s[1] + oz * E_s[2]))  # u_NE = u_N + b bd (zeta - a)
        if dt > 0.0:
            u_N_dot = (u_N - w.u_N_prev) / dt  # rate of change in the wing frame (eq. 62), backward difference
            beta_ddot = (beta_dot - w.beta_dot_prev) / dt
        else:
            u_N_dot = np.zeros_like(u_N)
            beta_ddot = np.zeros_like(u_N)
        # stroke-plane angles (paper Fig. 35): theta about 'up', psi positive downwards, beta of the chord
        Ru = data.xmat[w.up_body].reshape(3, 3)
        up = Ru @ w.decl.up
        s_up = float(E_s @ up)
        psi = -math.asin(max(-1.0, min(1.0, s_up)))
        e_p = E_s - s_up * up
        e_p /= max(math.sqrt(float(e_p @ e_p)), 1e-12)
        e_ref = Ru @ w.e_ref
        H = _cross(up, e_p)  # +theta direction at the wing
        theta = math.atan2(float(e_ref @ _cross(e_p, up)), float(e_ref @ e_p))  # (e_ref x e_p) . up
        beta = math.atan2(-float(E_c @ up), float(E_c @ H))
        kin = StripKinematics(u_P=u_P, u_N=u_N, beta_dot=beta_dot, u_N_dot=u_N_dot, beta_ddot=beta_ddot,
                              beta=np.full_like(u_N, beta), theta=theta, psi=psi)
        try:
            with np.errstate(over="ignore", invalid="ignore"):  # non-finite results are caught below
                loads = w.aero.step(w.state, kin, dt)
        except ValueError as exc:
            raise NonFiniteForceError(f"wing '{w.name}' at t = {t:.6g} s: {exc}") from None
        F_N, F_P, M = loads._total
        with np.errstate(over="ignore", invalid="ignore"):
            sN, sP = float(F_N.sum()), float(F_P.sum())
            force = sN * E_n - sP * E_c  # F_P points to the LE (-e_c)
            arm = P - data.xipos[w.body]
            # sum_i arm_i x (F_N,i E_n - F_P,i E_c) - M E_s (the hinge moment pitches up about -E_s)
            torque = _cross(F_N @ arm, E_n) - _cross(F_P @ arm, E_c) - float(M.sum()) * E_s
        o = w.out
        if not (np.all(np.isfinite(force)) and np.all(np.isfinite(torque))):
            o._wrench[:] = 0.0
            self._raise_non_finite(w, loads.array, t)
        w.u_N_prev[:] = u_N
        w.beta_dot_prev[:] = beta_dot
        o._loads, o._make_loads = loads, None
        self._status[self.wings.index(w)] = fastpath_REVERSAL if loads.reversal else 0
        o._arrays = (loads.array, loads._total)
        o._P[:] = P
        o._vec[:] = (E_n, E_c, E_s, up, H)
        o._ang[:] = (theta, psi, beta)
        return np.concatenate([force, torque])

    def _check_resolution(self, t: float) -> None:
        if self._warned_resolution:
            return
        strokes = [w.state for w in self.wings if w.state.strokes >= 4]  # past any start-up transient
        if not strokes:
            return
        hist = list(strokes[0].history)  # the last two strokes
        d0, d1 = hist[0][1], hist[1][1]
        steady = 0.8 * d1 <= d0 <= 1.25 * d1
        swept = min(h[3] - h[2] for h in hist) > 0.05  # rad: a stroke, not a chattering or undriven wing
        if not (steady and swept):  # not (yet) a wingbeat: no verdict
            return
        beat = d0 + d1
        if beat / self._h < MIN_STEPS_PER_WINGBEAT:
            self._warned_resolution = True
            warnings.warn(
                f"flapsim: {beat / self._h:.0f} steps per wingbeat (timestep {self._h:g} s); the aerodynamics need "
                f"at least {MIN_STEPS_PER_WINGBEAT} for 1 % accuracy in mean lift",
                RuntimeWarning,
                stacklevel=3,
            )

    # -- the global callback ----------------------------------------------------
    @contextlib.contextmanager
    def installed(self, data: mujoco.MjData):
        """Install a global MuJoCo control callback that flies ``data`` while the block runs.

        The callback is a C function pointer (ctypes), so that models can still
        be compiled while it is installed: calls for any other ``MjData`` (the
        compiler's, a renderer's copy) do nothing.  Errors inside the callback
        (a non-finite force) stop the forces, and are raised by the next call
        into this object and when the block ends.
        """
        _Registry.add(data, self)
        try:
            yield self
        finally:
            _Registry.remove(data)
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def _from_callback(self, data) -> None:
        if self._error is not None:
            for w in self.wings:
                data.xfrc_applied[w.body] = 0.0
            return
        try:
            self.apply(data, kinematics_ready=True, _in_callback=True)
        except BaseException as exc:  # never let an exception cross the C callback
            self._error = exc
            for w in self.wings:
                data.xfrc_applied[w.body] = 0.0
            print(f"flapsim: aerodynamics stopped: {exc}", file=sys.stderr)


_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


class _Registry:
    """The process-wide control callback, dispatching on the MjData address."""

    sessions: dict[int, tuple] = {}
    c_function = None

    @classmethod
    def add(cls, data, session) -> None:
        addr = data._address
        if addr in cls.sessions:
            raise RuntimeError("flapsim is already installed for this MjData")
        if not cls.sessions:
            current = mujoco.get_mjcb_control()
            if current is not None and current is not cls.c_function:
                raise RuntimeError("another MuJoCo control callback is installed; flapsim will not replace it")
            cls.c_function = _CALLBACK(cls._dispatch)
            mujoco.set_mjcb_control(cls.c_function)
        cls.sessions[addr] = (session, data)

    @classmethod
    def remove(cls, data) -> None:
        cls.sessions.pop(data._address, None)
        if not cls.sessions:
            mujoco.set_mjcb_control(None)

    @staticmethod
    def _dispatch(m_ptr, d_ptr) -> None:
        entry = _Registry.sessions.get(d_ptr)
        if entry is not None:
            entry[0]._from_callback(entry[1])


class DmControlHook:
    """The aerodynamics as a dm_control ``before_substep`` hook.

    dm_control (composer) recompiles the model on reset, so the hook binds
    itself anew whenever ``physics.model`` changes (the wake state starts
    fresh), and switches off MuJoCo's own fluid model on each new model.

    Use it from an Entity or a Task::

        hook = DmControlHook(config=AeroConfig())
        def initialize_episode(self, physics, random_state):
            hook.initialize_episode(physics, random_state)
        def before_substep(self, physics, random_state):
            hook.before_substep(physics, random_state)
    """

    def __init__(self, *, config: AeroConfig | None = None, wind=None):
        self.config = config
        self.wind = wind
        self.aero: Aerodynamics | None = None
        self._model_address = None

    def _bind(self, physics) -> bool:
        model = physics.model.ptr
        if self._model_address == model._address:
            return False
        self.aero = Aerodynamics(model, config=self.config, wind=self.wind)
        self._model_address = model._address
        return True

    def initialize_episode(self, physics, random_state=None) -> None:
        """Bind to the (possibly recompiled) model and start the wake afresh; call after the episode's state is set."""
        if not self._bind(physics):
            self.aero.reset()
        physics.forward()  # the mass matrix with the stabiliser's armature

    def before_substep(self, physics, random_state=None) -> None:
        if self._bind(physics):
            physics.forward()
        self.aero.apply(physics.data.ptr)
