"""The paper's validation case: Dickinson's Robofly, advanced rotation, 4 cycles (Sections 8-9).

:func:`run` flies ``models/mjcf/robofly/robofly.xml`` in MuJoCo with the
servos following the wingbeat pattern, and returns the force traces; the
build-up of the paper's Section 9 is one run per stage.  Lift is the vertical
force; drag is Dickinson's: the horizontal force opposing the wing's motion
(paper Section 9.2 with the errata's sign: -F_H sign(u_HT)).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import mujoco
import numpy as np

from .aero import COMPONENT_NAMES, AeroConfig, Components
from .coupling import Aerodynamics, NonFiniteForceError, SimulationDivergedError
from .coupling.servos import JointServos
from .kinematics import PitchShape, StrokeShape, WingbeatPattern
from .paths import model_path

__all__ = ["ROBOFLY", "STAGES", "RoboflyRun", "run", "pattern", "build_up", "MEASURED_LIFT_N", "MEASURED_DRAG_N",
           "RoboflyError", "NotPeriodicError", "DivergedError", "PAPER_WINDOW_CYCLES"]

ROBOFLY = "robofly/robofly.xml"
FREQUENCY_HZ = 0.168  # paper Section 8
STROKE_AMPLITUDE = math.radians(80.0)  # each side of mid-stroke, paper Section 8.2
ALPHA = math.radians(45.0)  # mid-stroke angle of attack, paper Section 9.1
STROKE_SHARPNESS = 0.95  # K of the smoothed triangle (approximate: "near-triangular", Section 8.2)
MEASURED_LIFT_N = 0.40  # paper Section 9.1
MEASURED_DRAG_N = 0.60  # paper Section 9.2
PAPER_WINDOW_CYCLES = 4  # the paper's data: 8 strokes in 4 cycles (Section 9.1)
#: Convergence of the periodic state: the per-cycle mean lift and drag change by at most this fraction
#: from one cycle to the next, twice running (fraction of max(|mean|, 0.1 x the cycle's RMS)).
PERIODIC_TOLERANCE = 0.005
MAX_CYCLES = 40
_KUSSNER = COMPONENT_NAMES.index("kussner")  # (its row in the per-component arrays)


class RoboflyError(RuntimeError):
    """A Robofly run that gave no valid result."""


class NotPeriodicError(RoboflyError):
    """The per-cycle means did not settle within the cycles allowed.  ``lift``, ``drag``: the last cycle's means,
    N; ``cycles``: how many were flown."""

    def __init__(self, message: str, *, lift: float = math.nan, drag: float = math.nan, cycles: int = 0):
        super().__init__(message)
        self.lift, self.drag, self.cycles = lift, drag, cycles


class DivergedError(RoboflyError):
    """The simulation diverged (non-finite state or MuJoCo's bad-acceleration warning)."""

#: The paper's build-up (Section 9): stage name -> (components, Kutta-Joukowski fraction, the paper's words).
STAGES = {
    "quasi-steady": (("quasi_steady",), 1.0, "lift ~2x measured (Fig. 9); almost no drag (Fig. 24)"),
    "+ Polhamus": (("quasi_steady", "polhamus"), 1.0, "lift still ~2x (Fig. 11); drag ~2x (Fig. 25)"),
    "+ primary wake": (("quasi_steady", "polhamus", "wagner"), 1.0, "lift much reduced (Fig. 13)"),
    "+ secondary wake": (("quasi_steady", "polhamus", "wagner", "kussner"), 1.0, "lift 0.37 N (Fig. 15, 19)"),
    "+ added mass": (COMPONENT_NAMES, 1.0, "mean unchanged, 0.37 N (Fig. 17); drag 1.00 N (Fig. 29)"),
    "+ added mass, 1/2 KJ": (COMPONENT_NAMES, 0.5, "best fit (Fig. 22): 0.37 N"),
}
#: Robofly's video plays 4x faster than real time (``slowdown`` 0.25): its 5.95 s wingbeat in 1.5 s.
VIDEO_SLOWDOWN = 0.25

PAPER_MEAN = {"+ secondary wake": (0.37, None), "+ added mass": (0.37, 1.00), "+ added mass, 1/2 KJ": (0.37, None)}


def pattern(timing: str | tuple[float, float] = "advanced", start_phase: float = 0.0, *,
            amplitude: float = STROKE_AMPLITUDE, alpha: float = ALPHA,
            sharpness: float = STROKE_SHARPNESS) -> WingbeatPattern:
    """The Robofly wingbeat: 0.168 Hz, +-80 deg near-triangular stroke, 45 deg, a rotation timing.

    ``timing`` is a name of :data:`flapsim.kinematics.ROTATION_TIMINGS` or (flip duration, flip start)
    in cycle fractions; ``start_phase`` is the cycle fraction at t = 0 (0: the rear reversal);
    ``amplitude`` (rad, each side of mid-stroke), ``alpha`` (rad, mid-stroke angle of attack) and
    ``sharpness`` (the smoothed triangle's K, dimensionless) default to the paper's case.
    """
    if isinstance(timing, str):
        pitch = PitchShape.timing(timing, alpha)
    else:
        pitch = PitchShape(alpha=alpha, flip_duration=float(timing[0]), flip_start=float(timing[1]))
    return WingbeatPattern(FREQUENCY_HZ, StrokeShape(amplitude, sharpness=sharpness), pitch, phase=start_phase)


@dataclasses.dataclass
class RoboflyRun:
    """Traces of one Robofly run (arrays over the steps).

    Attributes
    ----------
    t : ndarray
        Time, s.
    lift, drag : ndarray
        Total vertical force and Dickinson's drag, N.
    lift_by, drag_by : dict of str to ndarray
        The same per component (every component, whether or not it acted).
    tracking_deg : float
        Largest |measured - commanded| joint angle over the run, deg.
    wall_s : float
        Wall time of the simulation loop, s.
    steps : int
    steps_per_cycle : int
    converged_after : int or None
        Cycles after which the per-cycle means had settled (see :data:`PERIODIC_TOLERANCE`); None for a
        run of a fixed length.
    rrd_files : tuple of str
        A recorded run's files: the ``.rrd`` asked for, then any segments a long recording went on in
        (:class:`flapsim.viz.RerunRecorder`'s ``segment_rows``).
    video : dict or None
        With ``video``: the MP4's path, its frames and its slowdown.
    """

    t: np.ndarray
    lift: np.ndarray
    drag: np.ndarray
    lift_by: dict
    drag_by: dict
    tracking_deg: float
    wall_s: float
    steps: int
    recorder_s: float = 0.0
    steps_per_cycle: int = 0
    converged_after: int | None = None
    rrd_files: tuple = ()  # the recording's files: one, or a long run's segments (RerunRecorder)
    video: dict | None = None  # a video's path, frames and slowdown

    @property
    def mean_lift(self) -> float:
        """Mean lift over the whole run, N."""
        return float(np.mean(self.lift))

    @property
    def mean_drag(self) -> float:
        """Mean drag over the whole run, N."""
        return float(np.mean(self.drag))

    def cycle_means(self, y: np.ndarray | None = None) -> np.ndarray:
        """Mean of ``y`` (default: the lift) over each whole cycle from t = 0."""
        y = self.lift if y is None else y
        k = len(y) // self.steps_per_cycle
        return y[: k * self.steps_per_cycle].reshape(k, self.steps_per_cycle).mean(axis=1)

    def phase_average(self, y: np.ndarray | None = None, skip: int = 1):
        """One cycle of ``y`` (default: the lift) averaged over the run's whole cycles at equal phase, the
        first ``skip`` left out (the start from rest; all but the last are kept if the run is shorter).
        Returns ``(t_over_T, mean, low, high, cycles)``: the cycle phase of each step (0 to 1), the
        phase average, the lowest and highest value at that phase, and how many cycles were averaged."""
        y = self.lift if y is None else np.asarray(y)
        spc = self.steps_per_cycle
        k = len(y) // spc
        if k == 0:
            raise ValueError("phase_average needs at least one whole cycle")
        first = min(skip, k - 1)
        cycles = y[first * spc: k * spc].reshape(k - first, spc)
        return np.arange(spc) / spc, cycles.mean(axis=0), cycles.min(axis=0), cycles.max(axis=0), k - first

    @property
    def cycle_mean_lift(self) -> float:
        """Mean lift over the last whole cycle, N: the periodic state once converged."""
        return float(self.cycle_means(self.lift)[-1])

    @property
    def cycle_mean_drag(self) -> float:
        """Mean drag over the last whole cycle, N."""
        return float(self.cycle_means(self.drag)[-1])

    def window_mean(self, y: np.ndarray | None = None) -> float | None:
        """Mean of ``y`` (default lift) over the paper's window, the first 4 cycles (8 strokes); None if shorter."""
        y = self.lift if y is None else y
        n = PAPER_WINDOW_CYCLES * self.steps_per_cycle
        return float(np.mean(y[:n])) if len(y) >= n else None


def _load(timestep: float | None, strips: int | None) -> mujoco.MjModel:
    xml = model_path(ROBOFLY).read_text()
    if strips is not None:
        if "strips=20" not in xml:
            raise RuntimeError("robofly.xml no longer declares strips=20; update flapsim.robofly._load")
        xml = xml.replace("strips=20", f"strips={int(strips)}")
    model = mujoco.MjModel.from_xml_string(xml)
    if timestep is not None:
        model.opt.timestep = float(timestep)
    return model


#: Robofly's driven joints and the pattern angle each follows (joint angle = paper angle).
JOINTS = {"stroke": "theta", "deviation": "psi", "pitch": "beta"}


def servos(model: mujoco.MjModel) -> JointServos:
    """The servos of Robofly's three joints (build them before the aerodynamics, see JointServos)."""
    return JointServos(model, JOINTS)


def run(
    *,
    components=COMPONENT_NAMES,
    kutta_fraction: float = 1.0,
    timing: str | tuple[float, float] = "advanced",
    cycles: float | None = 4.0,
    timestep: float | None = None,
    strips: int | None = None,
    config: AeroConfig | None = None,
    mujoco_fluid: bool = False,
    start_phase: float = 0.0,
    rrd: str | Path | None = None,
    rrd_every: int = 1,
    rrd_strip_arrows: bool = False,
    video: dict | None = None,
    wingbeat: WingbeatPattern | None = None,
    max_cycles: int = MAX_CYCLES,
    tolerance: float = PERIODIC_TOLERANCE,
    model: mujoco.MjModel | None = None,
    wake_log: list | None = None,
) -> RoboflyRun:
    """Fly Robofly for ``cycles`` wingbeats; return the traces.

    ``components`` and ``kutta_fraction`` set the model (ignored when
    ``config`` is given).  With ``mujoco_fluid=True`` flapsim is off and
    MuJoCo's own ellipsoid fluid model acts on the wing instead.
    ``start_phase`` (cycle fraction) starts the run elsewhere than at the
    rear reversal: the joints start on the pattern, angle and rate.
    ``rrd`` writes a Rerun recording of the run there (every ``rrd_every``-th
    step, reversals always); the run's ``recorder_s`` is the time spent in it.
    ``video``, ``{"path": ".mp4 file", "slowdown": N, ...}`` (the keywords of
    :class:`flapsim.viz.video.VideoWriter`; camera ``side``, slowdown :data:`VIDEO_SLOWDOWN` by default),
    writes a video of the run, rendered offscreen.
    ``cycles=None`` flies whole cycles until the per-cycle mean lift and drag have settled (two
    cycle-to-cycle changes in a row within ``tolerance``, see :data:`PERIODIC_TOLERANCE`), at least
    the paper's 4 and at most ``max_cycles``; :class:`NotPeriodicError` if they do not.
    ``wingbeat`` replaces the pattern that ``timing`` and ``start_phase`` give; ``model`` a Robofly
    model of your own (e.g. another planform; ``timestep`` and ``strips`` then unused).
    A diverging run raises :class:`DivergedError`.
    ``wake_log``, a list, receives one dict per finished stroke (see :class:`WakeLog`).
    """
    if model is None:
        model = _load(timestep, strips)
        if video is not None:  # robofly.xml has no light of its own (scene.xml adds one): the headlight's
            model.vis.headlight.ambient[:] = 0.3
            model.vis.headlight.diffuse[:] = 0.6
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("start").id)
    pat = wingbeat if wingbeat is not None else pattern(timing, start_phase)
    drive = servos(model)
    q0 = pat(0.0)
    for key, adr in drive.qpos_addresses().items():  # qpos and qvel addresses coincide for hinges from the root
        data.qpos[adr], data.qvel[adr] = q0[key][0], q0[key][1]
    cfg = config or AeroConfig(components=Components.only(*components), kutta_fraction=kutta_fraction)
    wing_body = model.body("wing").id
    probe = None
    if mujoco_fluid:
        model.geom_fluid[model.geom("wing").id, 0] = 1.0  # fluidshape="ellipsoid" with default coefficients
        aero = None
        probe = _FluidProbe(model, wing_body)
    else:
        aero = Aerodynamics(model, config=cfg)
    writer = None
    if video is not None:  # rendered after every accepted step (the coupling's observer), from the side camera
        if aero is None:
            raise ValueError("a video of the run needs flapsim's aerodynamics (not mujoco_fluid)")
        from .viz.video import VideoWriter

        writer = VideoWriter(video["path"], model, **{"camera": "side", "slowdown": VIDEO_SLOWDOWN,
                                                      **{k: v for k, v in video.items() if k != "path"}})
        aero.add_observer(lambda _aero, d: writer.maybe(d))
        mujoco.mj_forward(model, data)  # (the first frame is rendered before the first step: its camera and bodies)
    recorder = None
    if rrd is not None:
        if aero is None:
            raise ValueError("a Rerun recording needs flapsim's aerodynamics (not mujoco_fluid)")
        from .viz.recorder import RerunRecorder

        recorder = RerunRecorder(rrd, aero, model_file=str(model_path(ROBOFLY)), every=rrd_every,
                                 strip_arrows=rrd_strip_arrows, cycle_views=("lift", "drag"),
                                 scenario={"case": "robofly", "timing": timing, "cycles": cycles,
                                           "components": list(cfg.components.enabled()),
                                           "kutta_fraction": cfg.kutta_fraction, "start_phase": start_phase})
    h = model.opt.timestep
    spc = int(round(1.0 / (pat.frequency * h)))  # steps per cycle
    converge = cycles is None
    if converge and not (isinstance(max_cycles, int) and max_cycles >= PAPER_WINDOW_CYCLES):
        raise ValueError(f"max_cycles must be an integer >= {PAPER_WINDOW_CYCLES}, got {max_cycles!r}")
    n = spc * max_cycles if converge else int(round(cycles / pat.frequency / h))
    t_out = np.empty(n)
    lift, drag = np.empty(n), np.empty(n)
    # one array per quantity, a row per component (the loop writes a column a step); the dicts hold the rows
    by = np.empty((2, len(COMPONENT_NAMES), n))
    lift_by = {c: by[0, k] for k, c in enumerate(COMPONENT_NAMES)}
    drag_by = {c: by[1, k] for k, c in enumerate(COMPONENT_NAMES)}
    worst = 0.0
    wall0 = time.perf_counter()
    converged_after = None
    log = None if wake_log is None or aero is None else WakeLog(aero, wake_log)
    try:
        if not converge:
            worst = _loop(0, n, data, model, drive, pat, aero, recorder, probe, wing_body, t_out, lift, drag,
                          by, log)
            _check_diverged(data, lift, drag, n)
        else:
            calm = 0
            for k in range(max_cycles):
                worst = max(worst, _loop(k * spc, (k + 1) * spc, data, model, drive, pat, aero, recorder, probe,
                                         wing_body, t_out, lift, drag, by, log))
                _check_diverged(data, lift, drag, (k + 1) * spc)
                if k >= 1:
                    calm = calm + 1 if _settled(lift, drag, k, spc, tolerance) else 0
                if calm >= 2 and k + 1 >= PAPER_WINDOW_CYCLES:
                    converged_after = k + 1
                    break
            if converged_after is None:
                last_l, last_d = _cmean(lift, max_cycles - 1, spc), _cmean(drag, max_cycles - 1, spc)
                raise NotPeriodicError(
                    f"the per-cycle mean lift and drag did not settle to {100 * tolerance:g} % within "
                    f"{max_cycles} cycles (last means: lift {last_l:.4g} N, drag {last_d:.4g} N)",
                    lift=last_l, drag=last_d, cycles=max_cycles)
            n = converged_after * spc
            t_out, lift, drag = t_out[:n], lift[:n], drag[:n]
            lift_by = {c: v[:n] for c, v in lift_by.items()}
            drag_by = {c: v[:n] for c, v in drag_by.items()}
    except (SimulationDivergedError, NonFiniteForceError) as exc:
        if recorder is not None:
            recorder.close({"status": "failed", "sim_time_s": float(data.time)})
        raise DivergedError(f"{exc}") from None
    except BaseException:
        if recorder is not None:
            recorder.close({"status": "failed", "sim_time_s": float(data.time)})
        raise
    finally:
        if writer is not None:
            writer.close()  # (a failed or interrupted run: the frames so far stay a playable video)
    wall = time.perf_counter() - wall0
    if aero is None:
        lift_by = {c: np.zeros(n) for c in COMPONENT_NAMES}
        drag_by = {c: np.zeros(n) for c in COMPONENT_NAMES}
    out = RoboflyRun(t_out, lift, drag, lift_by, drag_by, math.degrees(worst), wall, n, steps_per_cycle=spc,
                     converged_after=converged_after)
    if writer is not None:
        out.video = {"path": str(writer.path), "frames": writer.frames,
                     "slowdown": float(video.get("slowdown", VIDEO_SLOWDOWN))}
    if recorder is not None:
        if n >= spc:  # the paper's plot: one cycle, phase-averaged (RoboflyRun.phase_average), per component
            for what, total, parts in (("lift", out.lift, out.lift_by), ("drag", out.drag, out.drag_by)):
                series = {**{c: parts[c] for c in cfg.components.enabled()}, "total": total}
                avg = {c: out.phase_average(y) for c, y in series.items()}  # (once per series)
                recorder.log_cycle(what, avg["total"][0] / pat.frequency, {c: a[1] for c, a in avg.items()})
        out.recorder_s = recorder.wall_s
        out.rrd_files = tuple(str(f) for f in recorder.paths)
        recorder.close({"mean_lift_N": out.mean_lift, "mean_drag_N": out.mean_drag,
                        "measured_mean_lift_N": MEASURED_LIFT_N, "measured_mean_drag_N": MEASURED_DRAG_N,
                        "servo_tracking_max_error_deg": out.tracking_deg, "wall_s": wall,
                        "recorder_share_of_wall": recorder.wall_s / wall})
    return out


def _cmean(y, k, spc):
    return float(np.mean(y[k * spc:(k + 1) * spc]))


def _settled(lift, drag, k, spc, tol) -> bool:
    """Whether cycle k's mean lift and drag are within ``tol`` of cycle k-1's (see PERIODIC_TOLERANCE)."""
    for y in (lift, drag):
        cur, prev = _cmean(y, k, spc), _cmean(y, k - 1, spc)
        rms = float(np.sqrt(np.mean(y[k * spc:(k + 1) * spc] ** 2)))
        if abs(cur - prev) > tol * max(abs(cur), 0.1 * rms):
            return False
    return True


def _check_diverged(data, lift, drag, n) -> None:
    bad = int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
    if bad or not (np.isfinite(lift[:n]).all() and np.isfinite(drag[:n]).all()):
        raise DivergedError(f"the simulation diverged by t = {data.time:.3f} s (MuJoCo bad-acceleration warnings: "
                            f"{bad}); try a smaller --timestep")


class WakeLog:
    """Per-stroke instrumentation of the returning wake, at the wing's maximum-chord strip.

    Each finished stroke appends to ``rows`` a dict: ``stroke`` (its number, from 1), ``t_s`` (time of the
    reversal that ended it, s), ``downwash_m_s`` (u_i or the filaments' mean descent speed, m/s),
    ``filament_z_m`` (the held filaments' heights below the wing's hinge, m, newest first),
    ``filament_gamma_m2_s`` (each filament's summed |Gamma| at that strip, m^2/s, newest first),
    ``mean_w_N_m_s`` (the mean normal velocity the filaments induced at the leading edge over the stroke,
    m/s) and ``mean_kussner_lift_N`` (the mean lift of the Küssner component over the stroke, N).
    """

    def __init__(self, aero, rows: list):
        self.wing = aero.wings[0]
        self.ref = int(self.wing.aero._ref)
        self.rows = rows
        self._w = self._k = 0.0
        self._n = 0

    def step(self, kussner_lift: float) -> None:
        w = self.wing
        loads = w.out.loads
        if w.out.reversal and self._n:
            st, wk = w.state, w.state.wake
            order = [(wk.head - 1 - j) % wk.count for j in range(wk.count)]
            self.rows.append({
                "stroke": int(st.strokes), "t_s": float(st.t_reversal), "downwash_m_s": float(st.downwash),
                "filament_z_m": [float(wk.z[k, 0, self.ref]) for k in order],
                "filament_gamma_m2_s": [float(np.abs(wk.gamma[k, :, self.ref]).sum()) for k in order],
                "mean_w_N_m_s": self._w / self._n, "mean_kussner_lift_N": self._k / self._n})
            self._w = self._k = 0.0
            self._n = 0
        self._w += float(loads.w_N[self.ref])
        self._k += kussner_lift
        self._n += 1


def _loop(i0, n, data, model, drive, pat, aero, recorder, probe, wing_body, t_out, lift, drag, by, log=None):
    """Fly steps i0..n-1, writing each step's lift and drag (N) into ``lift``, ``drag`` and, per component
    (rows in COMPONENT_NAMES order), into ``by[0]`` (lift) and ``by[1]`` (drag); returns the servos' worst
    tracking error (rad)."""
    worst = 0.0
    adrs = drive.qpos_addresses()
    ws = aero.wings[0].out if aero is not None else None
    for i in range(i0, n):
        q = pat(data.time)
        drive.apply(data, q)
        if recorder is not None:
            recorder.log_scalars("commanded_deg", [math.degrees(q[k][0]) for k in ("theta", "psi", "beta")],
                                 names=["theta", "psi", "beta"])
        if aero is not None:
            aero.apply(data)
            # lift along the stroke plane's up, drag against the stroke direction: whole wing and per component
            ws.lift_and_drag_into(i, -1.0 if data.qvel[0] < 0.0 else 1.0, lift, drag, by)
            if log is not None:
                log.step(by[0, _KUSSNER, i])
        else:
            mujoco.mj_forward(model, data)
            F = probe.force(data)
            up = np.array([0.0, 0.0, 1.0])
            span = data.xmat[wing_body].reshape(3, 3)[:, 1]
            H = np.cross(up, span - (span @ up) * up)
            H /= np.linalg.norm(H)
            sgn = math.copysign(1.0, data.qvel[0]) if data.qvel[0] != 0.0 else 1.0
            lift[i], drag[i] = F @ up, -(F @ H) * sgn
        t_out[i] = data.time
        for key, adr in adrs.items():
            worst = max(worst, abs(data.qpos[adr] - q[key][0]))
        mujoco.mj_step(model, data)
    return worst


class _FluidProbe:
    """MuJoCo's ellipsoid fluid force on the wing, read from a free-floating copy of it.

    MuJoCo reports its fluid forces only as generalised forces; on a free
    body set to the wing's pose and velocity they are the wing's whole wrench.
    """

    def __init__(self, model: mujoco.MjModel, body: int):
        g = model.geom("wing").id
        mid = int(model.geom_dataid[g])
        adr, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        verts = " ".join(f"{v:.7g}" for v in model.mesh_vert[adr: adr + nv].ravel())
        pos = " ".join(f"{v:.9g}" for v in model.geom_pos[g])
        quat = " ".join(f"{v:.9g}" for v in model.geom_quat[g])
        ipos = " ".join(f"{v:.9g}" for v in model.body_ipos[body])
        iquat = " ".join(f"{v:.9g}" for v in model.body_iquat[body])
        inertia = " ".join(f"{v:.9g}" for v in model.body_inertia[body])
        xml = f"""<mujoco><option density="{model.opt.density}" viscosity="{model.opt.viscosity}" gravity="0 0 0"/>
          <asset><mesh name="w" vertex="{verts}"/></asset>
          <worldbody><body name="probe"><freejoint/>
            <inertial pos="{ipos}" quat="{iquat}" mass="{model.body_mass[body]}" diaginertia="{inertia}"/>
            <geom type="mesh" mesh="w" pos="{pos}" quat="{quat}" fluidshape="ellipsoid" contype="0" conaffinity="0"/>
          </body></worldbody></mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.body = body
        self._main_model = model

    def force(self, data: mujoco.MjData) -> np.ndarray:
        """World-frame fluid force on the wing, N (``data`` must be forwarded)."""
        b = self.body
        self.data.qpos[:3] = data.xpos[b]
        self.data.qpos[3:] = data.xquat[b]
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self._main_model, data, mujoco.mjtObj.mjOBJ_XBODY, b, vel, 1)  # local frame
        R = data.xmat[b].reshape(3, 3)
        self.data.qvel[:3] = R @ vel[3:]
        self.data.qvel[3:] = vel[:3]
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_fluid[:3].copy()


def build_up(*, timing: str = "advanced", cycles: float | None = None, timestep: float | None = None,
             **kwargs) -> dict:
    """Every stage of the paper's build-up: stage name -> RoboflyRun (default: each to its periodic state)."""
    return {name: run(components=comps, kutta_fraction=kf, timing=timing, cycles=cycles, timestep=timestep, **kwargs)
            for name, (comps, kf, _) in STAGES.items()}


def stage_key(name: str) -> str:
    """A stage name as an identifier: ``"+ added mass, 1/2 KJ"`` -> ``"plus_added_mass_1_2_kj"``."""
    out = "".join(ch if ch.isalnum() else "_" for ch in name.replace("+", "plus").lower())
    return "_".join(part for part in out.split("_") if part)


def save_traces(path: Path, runs: dict) -> Path:
    """Write every stage's lift and drag traces, total and per component, to an NPZ file.

    Keys: ``<stage_key>__t``, ``__lift``, ``__drag``, ``__lift_<component>``, ``__drag_<component>``.
    """
    arrays = {}
    for name, r in runs.items():
        key = stage_key(name)
        arrays[f"{key}__t"] = r.t
        arrays[f"{key}__lift"] = r.lift
        arrays[f"{key}__drag"] = r.drag
        for c in COMPONENT_NAMES:
            arrays[f"{key}__lift_{c}"] = r.lift_by[c]
            arrays[f"{key}__drag_{c}"] = r.drag_by[c]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    return path
