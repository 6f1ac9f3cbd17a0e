"""Closed-loop hover runs: vehicle, trim, sensors, controller, events, metrics."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings

import mujoco
import numpy as np

from ..aero import AeroConfig
from . import trim as trim_mod
from .control import CascadedHover, HoverGains, OpenLoop, Sensors, Setpoint
from .drive import SUPPLY_V, VoltageCommand
from .vehicle import Hummingbird
from .wingbeat import update_schedule
from . import orbit as orbit_mod

__all__ = ["HoverResult", "run", "trim_for", "orbit_for"]

_TRIMS: dict = {}
_LINEAR: dict = {}
_ORBITS: dict = {}


def trim_for(variant: str, config: AeroConfig, progress=None, randomize: int | None = None):
    """The hover trim of ``variant`` with ``config`` (solved once per process), of the robot drawn from seed
    ``randomize`` if given (see :func:`flapsim.hover.vehicle.randomize_robot`)."""
    key = (variant, config, randomize)
    if key not in _TRIMS:
        from . import trim_cache

        vehicle = Hummingbird(variant, config=config, randomize=randomize)
        k = trim_cache.key(vehicle.model, config, {"solver": "newton", "beats": 2, "settle": 6,
                                                   "tol_force": trim_mod.trim_tolerance(vehicle)})
        tr = trim_cache.load(k, vehicle.command_type)
        if tr is None:
            tr = trim_mod.solve(vehicle, progress=progress)
            trim_cache.store(k, tr)
        elif progress:
            progress(f"trim: from the cache ({trim_cache.cache_dir()})")
        _TRIMS[key] = tr
    return _TRIMS[key]


def linear_for(variant: str, config: AeroConfig, progress=None, beats: int = 1, about: str = "held"):
    """The linear hover model of ``variant`` from ``beats``-wingbeat runs (once per process, and cached):
    ``about="held"`` (default; what the LQR is designed on) from held-body releases at the trim;
    ``"orbit"`` (the robot only) from flights that start on its orbit (:func:`orbit_for`), about the orbit's
    command and body pitch.  The held releases' input columns see the drive settled at the changed input
    (it flaps at it through the held wingbeats); one wingbeat from the orbit sees only the start of the
    motors' response to it, so its input columns are smaller (see the README)."""
    from . import linear

    if about not in ("orbit", "held"):
        raise ValueError(f"about must be 'held' or 'orbit', got {about!r}")
    if about == "orbit" and variant != "robot":
        raise ValueError(f"about='orbit': the {variant} variant has no orbit (the robot only)")
    use_orbit = about == "orbit"
    key = (variant, config, beats, use_orbit)
    if key not in _LINEAR:
        import hashlib

        from . import trim_cache

        vehicle = Hummingbird(variant, config=config)
        tr = trim_for(variant, config, progress)
        orb = orbit_for(variant, config, progress) if use_orbit else None
        settings = {"linear": True, "beats": beats, "settle": 6, "trim": tr.as_dict()}
        if orb is not None:
            settings["orbit"] = hashlib.sha256(orb.plugin.tobytes() + orb.parts["qpos"].tobytes()
                                               + orb.parts["qvel"].tobytes()).hexdigest()
        k = trim_cache.key(vehicle.model, config, settings)
        lm = trim_cache.load_linear(k, orbit_mod.on_orbit(tr, orb) if orb is not None else tr)
        if lm is None:
            lm = linear.linearise(vehicle, tr, beats=beats, progress=progress, orbit=orb)
            trim_cache.store_linear(k, lm)
        elif progress:
            progress(f"linearise: from the cache ({trim_cache.cache_dir()})")
        _LINEAR[key] = lm
    return _LINEAR[key]


def orbit_for(variant: str, config: AeroConfig, progress=None, randomize: int | None = None, level: bool = True):
    """The state on the free robot's hover motion that its runs start from (:mod:`flapsim.hover.orbit`), of
    the robot drawn from seed ``randomize`` if given; with ``level`` (default) its hover pitch levelled by the
    waveform's common split (:func:`flapsim.hover.orbit.level`, from the orbit without it), else with the common
    split 0 (Flappy's waveform as it is).  Found once per process and kept in the trim cache."""
    from . import trim_cache
    from .linear import LQRHover, LQRWeights

    from ..coupling import native

    key = (variant, config, randomize, bool(level))
    if key not in _ORBITS and not native.available():  # the orbit is the native engine's state
        if progress:
            progress("orbit: the native engine is not available here; the run starts from the held-body release")
        _ORBITS[key] = None
    if key in _ORBITS:
        return _ORBITS[key]
    base = orbit_for(variant, config, progress, randomize, level=False) if level else None
    if level and base is None:  # no orbit to level: the held-body release
        _ORBITS[key] = None
        return None
    vehicle = Hummingbird(variant, config=config, randomize=randomize, engine="native")
    tr = trim_for(variant, config, progress, randomize=randomize)
    lm = linear_for(variant, config, progress)  # (the LQR that flies it there)
    weights = LQRWeights(**orbit_mod.SETTLE_LQR)  # (the settling flight's own: orbit.SETTLE_LQR says why)
    settings = {"orbit": True, "seconds": orbit_mod.SETTLE_S, "trim": tr.as_dict(),
                "lqr": dataclasses.asdict(weights), "linear_A": lm.A.tolist()}
    if level:
        settings["level"] = {"tol": orbit_mod.LEVEL_TOL, "reserve": orbit_mod.YAW_RESERVE,
                             "step": orbit_mod.LEVEL_MAX_STEP, "continued": True}
    k = trim_cache.key(vehicle.model, config, settings)
    orb = trim_cache.load_orbit(k, vehicle.command_type)
    if orb is None:
        def fly(trim, start_from=None):
            return orbit_mod.find(vehicle, trim, LQRHover(lm, weights), seconds=orbit_mod.SETTLE_S,
                                  progress=progress, start_from=start_from)

        if level:  # a robot whose pitch stops tilt its hover: its common split levels it
            orb = orbit_mod.level(fly, tr, base, progress=progress)
        else:
            try:
                orb = fly(tr)
            except ValueError as e:  # the settling flight did not hover: start from the held body instead
                print(f"flapsim: {e}; this robot starts from the held-body release", file=sys.stderr)
                orb = None
        if orb is not None:
            trim_cache.store_orbit(k, orb)
    elif progress:
        progress(f"orbit: from the cache ({trim_cache.cache_dir()})")
    _ORBITS[key] = orb
    return orb


def make_controller(scenario, mass: float, progress=None):
    """The controller a scenario asks for: open loop, the cascaded controller or LQR, with its gains."""
    sc = scenario
    if sc.open_loop and sc.open_loop_after_s <= 0:
        return OpenLoop()
    if sc.open_loop:
        from .control import FreezeAfter

        return FreezeAfter(make_controller(dataclasses.replace(sc, open_loop=False), mass, progress),
                           sc.open_loop_after_s)
    if sc.controller == "lqr":
        from .linear import LQRHover, LQRWeights

        return LQRHover(linear_for(sc.variant, sc.aero_config(), progress), LQRWeights.for_variant(sc.variant, **sc.lqr))
    # the allocation on the nominal vehicle's control derivatives (a randomised robot's own trim is the feed-forward)
    nominal = trim_for(sc.variant, sc.aero_config(), progress)
    return CascadedHover(HoverGains.for_variant(sc.variant, **sc.gains), mass=mass, derivatives=nominal.derivatives)


@dataclasses.dataclass
class HoverResult:
    """Traces and figures of one run.

    Attributes
    ----------
    t : ndarray
        Time, s (one row per controller update).
    position : ndarray (n, 3)
        Centre-of-mass position, m.
    setpoint : ndarray (n, 3)
    tilt_deg : ndarray
    commands : ndarray (n, k)
        The command's inputs in order (``command_limits``): the robot's 4 voltage inputs (amplitude,
        differential, bias V, split cycle), the idealised variants' 6 wingbeat inputs.
    rpy_deg : ndarray (n, 3)
        Body roll, pitch, yaw, deg.
    summary : dict
    beat_lift : ndarray
        Mean vertical aerodynamic force of both wings over each whole wingbeat of the free flight, N.
    up : ndarray (n, 3)
        The body's z axis in the world frame (unit vectors; one row per controller update).
    """

    t: np.ndarray
    position: np.ndarray
    setpoint: np.ndarray
    tilt_deg: np.ndarray
    commands: np.ndarray
    rpy_deg: np.ndarray
    summary: dict
    beat_lift: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    command_limits: dict = dataclasses.field(default_factory=dict)  # the command type's input ranges
    up: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))  # body z axis, world (n, 3)


def _progress_bar(frac: float, wall: float, width: int = 30) -> str:
    n = int(frac * width)
    return f"\r[{'#' * n}{'.' * (width - n)}] {100 * frac:5.1f} %  {wall:6.1f} s"


def run(scenario, *, seconds: float | None = None, controller=None, rrd=None, progress: bool = False,
        video: dict | None = None, viewer: dict | None = None) -> HoverResult:
    """Fly ``scenario`` (a :class:`flapsim.scenario.Scenario`); see :mod:`flapsim.scenario` for its fields.

    ``video``: ``{"path": ".mp4 file", "slowdown": N, ...}`` (the keywords of
    :class:`flapsim.viz.video.VideoWriter`) writes a video of the flight from the model's tracking camera.
    ``viewer``: ``{"launch": f, "slowdown": N}`` shows the flight live: ``f(model, data)`` opens a viewer (as
    ``mujoco.viewer.launch_passive`` does: ``sync()``, ``is_running()``, ``close()``), synced 60 times a second of
    wall time and paced N times slower than real time; closing its window ends the run there (the summary's
    ``viewer_closed_at_s``)."""
    sc = scenario
    sim_s = float(seconds if seconds is not None else sc.seconds)
    cfg = sc.aero_config()
    say = (lambda msg: print(msg, file=sys.stderr, flush=True)) if progress else None
    drawn = sc.seed if sc.randomize_vehicle else None
    tr = trim_for(sc.variant, cfg, progress=say, randomize=drawn)
    # the robot starts on its free hover motion (flapsim.hover.orbit); the idealised variants from the held body
    orb = (orbit_for(sc.variant, cfg, progress=say, randomize=drawn, level=sc.level_trim) if sc.variant == "robot"
           else None)
    wind = sc.wind_function()
    # a recording logs every wing's loads and wake per step from the Python step's arrays: it flies on the
    # Python engine (the same step, bit for bit: tests/test_native.py; but one step at a time, so sampled
    # sensors are read every step, not once per stretch: the closed loop differs slightly); else the native one
    hb = Hummingbird(sc.variant, config=cfg, wind=wind, randomize=drawn, engine="python" if rrd is not None else "auto")
    if wind is not None and not isinstance(wind, np.ndarray):  # a gust: its start is scenario time (from t0)
        h = hb.model.opt.timestep
        start_t = orb.time if orb is not None else \
            int(round(sc.hold_beats / tr.command.frequency / h)) * h  # (the held start: hold_beats, then release)
        hb.set_wind(dataclasses.replace(wind, start=wind.start + start_t))
    ref = orbit_mod.on_orbit(tr, orb) if orb is not None else tr  # what the controller regulates about
    sp = Setpoint(tuple(sc.setpoint_position), math.radians(sc.setpoint_yaw_deg))
    if controller is None:
        controller = make_controller(sc, hb.mass, progress=say)
    if sc.sensor_kind == "robot":
        sensors = Sensors.robot(seed=sc.seed)
    else:
        sensors = Sensors.ideal(position_noise=sc.position_noise_m, attitude_noise=sc.attitude_noise_rad,
                                gyro_noise=sc.gyro_noise_rad_s, delay=sc.delay_s, seed=sc.seed)
    start_cmd = ref.command
    rpy = [math.radians(v) for v in sc.start_rpy_deg]
    if orb is None:
        rpy[1] += tr.body_pitch  # start_rpy_deg is relative to the trim attitude
        hb.reset(start_cmd, position=sc.start_position, rpy=tuple(rpy), velocity=sc.start_velocity)
    controller.reset(ref, sp)
    # the trim's settings (the robot's common split) are not control inputs: every command keeps the trim's, so a
    # controller that builds its commands afresh cannot drop them
    fixed, overridden = ref.command.settings(), False
    recorder = None
    if rrd is not None:
        from ..viz.recorder import RerunRecorder

        recorder = RerunRecorder(rrd, hb.aero, model_file=str(hb.model_file), scenario=sc.as_dict(), every=sc.rrd_every,
                                 extra_views={"centre of mass and setpoint (m)": ["position_m", "setpoint_m"],
                                              "position error (m)": ["position_error_m"],
                                              "attitude (deg)": ["attitude_deg"],
                                              f"command ({', '.join(type(tr.command).UNITS[:4])})": ["wingbeat"],
                                              # (the cascaded controller's own attitude error, if it flies)
                                              **({"attitude error (rad)": ["attitude_error_rad"]}
                                                 if isinstance(controller, CascadedHover) else {})})
    m, d = hb.model, hb.data
    h = m.opt.timestep
    handle = None
    if viewer is not None:
        handle = viewer["launch"](m, d)
        slow = float(viewer.get("slowdown", 1.0))
        sync_dt = 1.0 / (60.0 * slow)  # simulated seconds between syncs: 60 a second of wall time
    next_sync = view_wall0 = view_t0 = None
    closed_at = None
    writer = None
    if video is not None:
        from ..viz.video import VideoWriter

        writer = VideoWriter(video["path"], m, **{k: v for k, v in video.items() if k != "path"})
    events = sorted(sc.events, key=lambda e: e["t"])
    # pushes due at the start are part of it (the start ends with the mj_forward that fixes the first step's
    # loads: a push after it would change the state those loads were computed from)
    at_start = [e for e in events if e["kind"] == "push" and e["t"] <= 1e-12]
    events = [e for e in events if not any(e is a for a in at_start)]
    kicks = sum((np.asarray(e["velocity"], dtype=float) for e in at_start), np.zeros(3))
    native = hb.native
    if native is not None:  # the plugin's running sums (the wings' vertical impulse and work): the values before
        from ..coupling.native import S as _S  # the start's mj_forward adds the first step's

        nst, lift_i, work_i = native.state(d), _S["lift_impulse"], _S["work"]
    if orb is not None:
        orbit_mod.start(hb, orb, position=sc.start_position, rpy=tuple(rpy),
                        velocity=np.asarray(sc.start_velocity, dtype=float) + kicks)
        if recorder is not None:
            recorder.time_origin = float(d.time)  # the recording's sim_time is the scenario's time
        if native is not None:
            lift_prev, work_prev = orb.plugin[lift_i], orb.plugin[work_i]
    else:
        # as in the trim: the wings flap for whole wingbeats with the body held, so that the servos, the
        # passive hinges and the wake are on their periodic motion when the body is released
        hold_v = d.qvel[:6].copy()  # the scenario's start velocity, held while the wings settle
        hb.hold(sc.hold_beats, tr.command.frequency, velocity=hold_v)
        if native is not None:
            lift_prev, work_prev = nst[lift_i], nst[work_i]
        hb.release(velocity=hold_v[:3] + kicks, angular_velocity=hold_v[3:])
    t0 = float(d.time)
    n = int(round(sim_s / h))
    # the controller runs a whole number of times a wingbeat, at fixed wingbeat phases (update_schedule)
    per_beat, next_tick = update_schedule(controller.rate_hz, start_cmd.frequency, hb.pattern.phase)
    update_phases = []
    beat_lift, beat_now, beat_sum, beat_steps = [], None, 0.0, 0  # aerodynamic vertical force per wingbeat
    ev_i = 0
    rows_t, rows_p, rows_sp, rows_cmd, rows_rpy, rows_up = [], [], [], [], [], []
    power = 0.0
    worst_margin = math.inf
    cmd = start_cmd
    # stretches need the native engine, sensors with sample rates, and nothing that watches every step
    stretches = (native is not None and sensors.next_due() is not None and recorder is None and writer is None
                 and handle is None)
    if stretches:  # (a VoltageDrive: the native engine flies the robot)
        freq, drive_t0 = hb.pattern.frequency, hb.pattern.t0
    wall0 = time.perf_counter()
    last_print = wall0
    try:
        i = 0
        while i < n:
            t = d.time - t0  # scenario time
            while ev_i < len(events) and events[ev_i]["t"] <= t + 1e-12:
                ev = events[ev_i]
                if ev["kind"] == "push":
                    d.qvel[:3] += ev["velocity"]
                elif ev["kind"] == "setpoint":
                    sp = Setpoint(tuple(ev["position"]), sp.yaw)
                ev_i += 1
            # on the native engine, with sensors that sample at their own rates, fly whole stretches: up to the
            # next sample, arrival, controller update, wingbeat boundary or event (nothing changes in between)
            k = 1
            if stretches:
                # (the update ticks at the first step whose start is past its phase, as in per-step runs: drive()
                # leaves the clock at the last step's start)
                due = [sensors.next_due(now=d.time), drive_t0 + next_tick / freq + h,
                       drive_t0 + (math.floor(hb.pattern.phase) + 1.0) / freq]
                if ev_i < len(events):
                    due.append(t0 + events[ev_i]["t"])
                k = max(1, min([n - i] + [math.ceil((u - d.time) / h - 1e-6) for u in due]))
            sensors.take(*hb.readout(), k)
            tick = i == 0 or hb.pattern.phase >= next_tick
            if tick:
                if i:
                    update_phases.append(hb.pattern.phase)
                    next_tick += 1.0 / per_beat
                reading = sensors.read(d.time)
                if reading is not None:
                    cmd = controller.update(reading, sp)
                    if fixed and cmd.settings() != fixed:
                        if not overridden:
                            warnings.warn(f"flapsim: the controller's command has the settings {cmd.settings()}; the "
                                          f"trim's {fixed} are kept (trim settings, not control inputs)",
                                          RuntimeWarning, stacklevel=2)
                            overridden = True
                        cmd = type(cmd).saturated(**{**cmd.values(), **fixed})
                    hb.pattern.command(cmd)
                com = hb.com()
                rows_t.append(t)
                rows_p.append(com)
                rows_sp.append(np.asarray(sp.position, dtype=float))
                rows_up.append(d.xmat[hb.torso].reshape(3, 3)[:, 2].copy())  # (the tilt follows from it)
                rows_cmd.append(cmd.as_tuple())
                R = d.xmat[hb.torso].reshape(3, 3)
                rows_rpy.append(np.degrees([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1, min(1, R[2, 0]))),
                                            math.atan2(R[1, 0], R[0, 0])]))
                if recorder is not None:
                    recorder.log_point("body", com)
                    recorder.log_point("setpoint", sp.position)
                    recorder.log_scalars("position_m", com, names=["x", "y", "z"])
                    recorder.log_scalars("setpoint_m", sp.position, names=["x", "y", "z"])
                    recorder.log_scalars("wingbeat", cmd.as_tuple()[:4],
                                         names=["amplitude", "differential", "bias", "split_cycle"])
                    recorder.log_scalars("attitude_deg", rows_rpy[-1], names=["roll", "pitch", "yaw"])
                    recorder.log_scalars("position_error_m", np.asarray(sp.position) - com, names=["x", "y", "z"])
                    last = getattr(controller, "last", {}) or {}
                    if "attitude_error_rad" in last:
                        recorder.log_scalars("attitude_error_rad", last["attitude_error_rad"], names=["x", "y", "z"])
            hb.drive()
            hb.apply()
            beat = int(hb.pattern.phase)
            if beat != beat_now:
                if beat_now is not None and beat_steps:
                    beat_lift.append(beat_sum / beat_steps)
                beat_now, beat_sum, beat_steps = beat, 0.0, 0
            beat_steps += k
            if native is None:
                for w in hb.aero.wings:
                    beat_sum += float(d.xfrc_applied[w.body, 2])
                    vel = np.zeros(6)
                    _obj_vel(m, d, w.body, vel)
                    power -= float(d.xfrc_applied[w.body, :3] @ vel[3:] + d.xfrc_applied[w.body, 3:] @ vel[:3]) * h
            if tick or k > 1 or i % 7 == 0:
                worst_margin = min(worst_margin, hb.joint_limit_margin())
            if k == 1:
                mujoco.mj_step(m, d)
            else:
                mujoco.mj_step(m, d, nstep=k)
                hb.pattern.clock(d.time - h)  # where drive() leaves it after a single step: the last step's start
            if writer is not None:
                writer.maybe(d)
            if handle is not None and (next_sync is None or d.time >= next_sync - 1e-12):
                if next_sync is None:
                    next_sync, view_wall0, view_t0 = d.time, time.perf_counter(), float(d.time)
                if not handle.is_running():  # the user closed the window: the run ends here
                    closed_at = float(d.time) - t0
                    break
                handle.sync()
                next_sync += sync_dt
                lag = view_wall0 + (d.time - view_t0) * slow - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
            if native is not None:  # the plugin's running sums: the wings' vertical impulse and their work
                beat_sum += (nst[lift_i] - lift_prev) / h
                power -= nst[work_i] - work_prev
                lift_prev, work_prev = nst[lift_i], nst[work_i]
            i += k
            if tick or i >= n:  # (errors are kept until asked for: checked at the controller's rate)
                hb.after_step()
                if not np.all(np.isfinite(d.qpos)):
                    raise FloatingPointError(f"the simulation diverged at t = {d.time:.4f} s")
            if progress and time.perf_counter() - last_print > 0.5 and sim_s > 3:
                last_print = time.perf_counter()
                print(_progress_bar(i / n, last_print - wall0), end="", file=sys.stderr, flush=True)
    except BaseException:  # a failure or an interruption: the recording keeps what was logged, and is closed
        if handle is not None:
            handle.close()
        if recorder is not None:
            recorder.close({"status": "failed", "sim_time_s": float(d.time) - t0})
        if writer is not None:
            writer.close()  # the frames so far stay a playable video
        raise
    finally:
        if progress and sim_s > 3:
            print(file=sys.stderr)
    wall = time.perf_counter() - wall0
    t_arr, P, SP = np.array(rows_t), np.array(rows_p), np.array(rows_sp)
    # the angle between the body's z axis and the vertical, deg (as Hummingbird.tilt_deg)
    up = np.array(rows_up).reshape(-1, 3)
    rows_tilt = np.degrees(np.arccos(np.clip(up[:, 2], -1.0, 1.0)))
    err = np.linalg.norm(P - SP, axis=1)
    after = t_arr >= sc.settle_after_s
    band = sc.settle_band_m
    outside = np.flatnonzero(err > band)
    settle = float(t_arr[outside[-1]]) if outside.size else 0.0
    summary = {
        "scenario": sc.name,
        "variant": sc.variant,
        "sim_s": float(d.time) - t0,
        "wall_s": wall,
        # None (JSON null) when the run ends before settle_after_s: there is no window to measure
        "position_rms_m": float(np.sqrt(np.mean(err[after] ** 2))) if np.any(after) else None,
        "position_max_m": float(np.max(err[after])) if np.any(after) else None,
        "max_tilt_deg": float(np.max(np.array(rows_tilt)[after])) if np.any(after) else None,
        # the body's own hover attitude over the window (its mean tilt from the vertical: a randomised robot's
        # stops tilt it, and its common split levels it in pitch where its range allows: see the README), and
        # the largest tilt about that mean direction: how far the body rocks
        **_attitude_spread(up[after] if np.any(after) else np.zeros((0, 3))),
        "settle_s": settle,
        "settle_band_m": band,
        "settle_after_s": sc.settle_after_s,
        "mean_aero_power_W": power / max(float(d.time) - t0, 1e-12),
        "min_joint_limit_margin_rad": worst_margin,
        "trim": tr.as_dict(),
        # where the run started: on the free robot's hover motion (its command and mean body pitch, which the
        # controller regulates about), or released from the held body at the trim (the idealised variants)
        "start": ({"from": "orbit", "settled_s": orb.seconds, "body_pitch_deg": math.degrees(orb.body_pitch),
                   **{k: float(v) for k, v in dataclasses.asdict(orb.command).items()}}
                  if orb is not None else {"from": "held-body release", "hold_beats": sc.hold_beats}),
        "open_loop": bool(sc.open_loop),
        "controller": type(controller).__name__,
        "sensors": sc.sensor_kind,
        "controller_updates_per_wingbeat": per_beat,
        # spread of the wingbeat phase (in update periods) at which the controller ran: 0 = locked to the beat
        "controller_phase_spread": float(np.ptp(np.mod(np.array(update_phases) * per_beat, 1.0)))
        if update_phases else 0.0,
    }
    if isinstance(start_cmd, VoltageCommand) and rows_cmd:
        # the waveform's peak before the supply clips it: amplitude +- differential, plus the bias (V)
        C = np.array(rows_cmd)
        summary["peak_motor_voltage_V"] = float(np.max(np.abs(C[:, 0]) + np.abs(C[:, 1]) + np.abs(C[:, 2])))
        summary["supply_V"] = SUPPLY_V
    if sc.open_loop:
        tilt = np.array(rows_tilt)
        start = int(np.searchsorted(t_arr, sc.open_loop_after_s))  # from when the feedback stops
        over = np.flatnonzero(tilt[start:] > 80.0)
        cut = start + int(over[0]) if over.size else len(tilt)  # before the Euler angles flip
        if cut - start < 3:  # the run ended (or tipped over) before the feedback stopped: nothing to measure
            summary["open_loop_growth"] = {
                "mode": None, "method": None, "doubling_s": None,
                "why": f"fewer than 3 controller samples after the feedback stopped at {sc.open_loop_after_s:g} s "
                       f"(the run is {sim_s:g} s)"}
        else:
            summary["open_loop_growth"] = _growth(t_arr[start:cut], np.array(rows_rpy)[start:cut], P[start:cut],
                                                  beat_hz=tr.command.frequency)
    res = HoverResult(t_arr, P, SP, np.array(rows_tilt), np.array(rows_cmd), np.array(rows_rpy), summary,
                      beat_lift=np.array(beat_lift), command_limits=dict(type(tr.command).LIMITS),
                      up=up)
    if recorder is not None:
        summary["rrd_files"] = [str(f) for f in recorder.paths]  # one, or a long run's segments (RerunRecorder)
        recorder.close(summary)
    if handle is not None:
        handle.close()
        summary["viewer_closed_at_s"] = closed_at
    if writer is not None:
        writer.close()
        summary["video"] = {"path": str(writer.path), "frames": writer.frames, "slowdown": video.get("slowdown", 10.0)}
    return res


def _attitude_spread(up: np.ndarray) -> dict:
    """``mean_tilt_deg``: the angle from the vertical of the mean direction of the body's z axis ``up`` (n, 3);
    ``max_rocking_deg``: the largest angle between ``up`` and that mean direction.  None without rows."""
    if not len(up):
        return {"mean_tilt_deg": None, "max_rocking_deg": None}
    mean = up.mean(axis=0)
    mean /= np.linalg.norm(mean)
    return {"mean_tilt_deg": float(np.degrees(np.arccos(np.clip(mean[2], -1.0, 1.0)))),
            "max_rocking_deg": float(np.degrees(np.max(np.arccos(np.clip(up @ mean, -1.0, 1.0)))))}


def _growth(t, rpy_deg, P, beat_hz: float = 34.0) -> dict:
    """Which attitude runs away without feedback (pitch: the longitudinal mode, with x), and how fast.

    If the run swings through at least three extrema (an oscillatory divergence, as from a flying hover),
    the period is twice their mean spacing and the amplitude doubling time comes from the ratio of
    successive same-sign extrema (``method: "extrema"``).  Otherwise (a run that tips over in one go) a
    log-linear fit of the deviation from 1 to 30 deg (``method: "log-linear fit"``): for a rise that is
    not exponential, such as a constant-rate rotation from the release, that is only a rough rate.
    """
    dev = {"roll": np.radians(rpy_deg[:, 0] - rpy_deg[0, 0]), "pitch": np.radians(rpy_deg[:, 1] - rpy_deg[0, 1]),
           "yaw": np.radians(rpy_deg[:, 2] - rpy_deg[0, 2])}
    name = max(("roll", "pitch", "yaw"), key=lambda k: float(np.max(np.abs(dev[k]))))
    a = dev[name]
    # the swing, not the in-beat rocking: a moving average over one wingbeat (rows come at the control rate)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    k = max(1, int(round(1.0 / (beat_hz * dt))))
    sm = np.convolve(a, np.ones(k) / k, mode="same") if len(a) > k else a
    big = math.radians(2.0)
    ext = []
    for i in range(1, len(sm) - 1):
        if abs(sm[i]) > big and (sm[i] - sm[i - 1]) * (sm[i + 1] - sm[i]) <= 0 and sm[i] != sm[i - 1]:
            if ext and np.sign(sm[ext[-1]]) == np.sign(sm[i]):  # the same swing: keep its largest point
                if abs(sm[i]) > abs(sm[ext[-1]]):
                    ext[-1] = i
            else:
                ext.append(i)
    a = sm
    if len(ext) >= 3:
        te = t[ext]
        period = 2.0 * float(np.mean(np.diff(te)))
        ratios = [abs(a[ext[k + 2]]) / abs(a[ext[k]]) for k in range(len(ext) - 2)]
        growth = float(np.exp(np.mean(np.log(ratios))))  # per period
        return {"mode": name, "method": "extrema", "period_s": period,
                "doubling_s": period * math.log(2) / math.log(growth) if growth > 1 else None,
                "extrema_s": [float(v) for v in te], "extrema_deg": [float(np.degrees(a[i])) for i in ext]}
    m = np.abs(a)
    lo = np.flatnonzero(m > math.radians(1.0))
    hi = np.flatnonzero(m > math.radians(30.0))
    i0 = int(lo[0]) if lo.size else 0
    i1 = int(hi[0]) if hi.size and hi[0] > i0 + 2 else len(m) - 1
    if i1 <= i0 + 2:
        return {"mode": name, "method": "log-linear fit", "doubling_s": None}
    rate = float(np.polyfit(t[i0:i1 + 1], np.log(np.maximum(m[i0:i1 + 1], 1e-12)), 1)[0])
    return {"mode": name, "method": "log-linear fit", "doubling_s": math.log(2) / rate if rate > 0 else None,
            "fit_from_s": float(t[i0]), "fit_to_s": float(t[i1])}


def _obj_vel(m, d, body, out):
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, out, 0)  # [rot; lin] at the body COM, world

