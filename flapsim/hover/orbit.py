"""A state on the free robot's hover motion, to start a flight from (issue 12: "start on its orbit").

The trim (:mod:`flapsim.hover.trim`) flaps the wings with the body held, then releases it.  Released so, the
robot is far from the motion it hovers on: its body had no recoil while held, so within four wingbeats of
the release it tips by 21.7 deg with the trim's command (``python -m pytest tests/test_orbit.py -k drifts -s``).  Its
free hover attitude also differs from the held-body trim's (body pitch -6.3 deg held; the free robot hovers within
a degree of upright: +0.37 deg).

:func:`find` flies the free robot in closed loop, with noise-free sensors and an LQR, at its setpoint for
``seconds`` and keeps the whole simulation state at the next stroke reversal: body, drive, wing pitch and wake
(the native engine's plugin state), with the command in force.  :func:`start` puts a vehicle on it, moved to a
position and turned to an attitude.  ``sim.orbit_for`` flies it for 10 s with the velocity's acceptable deviation
0.015 m/s against the LQR's default 0.1 (:data:`SETTLE_S`, :data:`SETTLE_LQR`), and the state it ends in is periodic
to the settling flight's convergence: flown on with its command frozen, a wingbeat later the body's velocity is
within 1.6e-7 m/s of the start, its rates within 5.2e-5 rad/s and the wings' joint velocities within 3.5e-5
rad/s; in four wingbeats it tips by 2.1e-4 deg, where after the held-body release it tips by 21.7 deg and its
velocity changes by 118 mm/s.  It then leaves its hover as the linear model's unstable longitudinal mode says:
a growing swing in pitch (``tests/test_orbit.py``; README, "Hover").

This is a periodic orbit found by flying the closed loop until it converges, not by a shooting trim.  Before
commit 2703635 the settling flight was 3 s under the default weights, and its state moved by 4.4e-3 m/s, 4.1e-2
and 3.9e-2 rad/s in a wingbeat (0.20 deg and 15.9 mm/s in four): with the default weights the noise-free
closed loop does not converge at all.  Over 20 s its body's velocity at the same wingbeat phase still changes
by about 1e-2 m/s from one wingbeat to the next, and over 8 s it holds a longitudinal oscillation of about 18
wingbeats (0.53 s; body pitch -1.2 to +0.5 deg at the reversals, bias +-0.04 V, far inside the limits).  Single
changes of the other weights (design delay 2, angle 0.05 or 0.2 rad, rate 1 or 4 rad/s, input fraction 0.1 or
0.2, update rate 34 or 136 Hz) changed its size (pitch s.d. at the reversals 0.10-1.13 deg against 0.53 deg); a
velocity weight of 0.03 m/s left 0.07 deg over 12 s, and 0.015 m/s 0.02 deg, with the body's velocity changing
by 1.5e-5 m/s a wingbeat at the same phase after 10 s (scratch scripts).

What shooting trims met before (scratch scripts, Newton's method with central finite-difference Jacobians;
the figures are in the project's issue tracker):

* the robot's timestep is 1/(34 x 294) s (robot.xml), so the stepped simulation is periodic over one
  wingbeat: held at its trim pose the robot's per-wingbeat lift repeats to 1e-8 after 40 wingbeats (at
  1e-4 s, 294.12 steps a wingbeat, its simulation's period was 17 wingbeats, and the lift wandered by 0.35 %);
* over one wingbeat from mid-stroke, Newton on the body's state, the wing joints' and the four inputs (20
  unknowns; position and heading are neutral) with the wake carried as it is converges quadratically, to
  7e-13 in three steps (from a reversal it does not: a stroke angle moved by +-1e-6 rad moves the state a
  wingbeat on by the same amount whatever the size of the move, as the reversal's detection changes step);
* but the wake is then not periodic: flown on with the command frozen, the loads change by 2e-3 N (of 2.6 N)
  from one wingbeat to the next, and the robot leaves as from the settled state;
* taking the wake each time from the end of the flight (over 1 or 8 wingbeats) and solving again, the loads'
  change from one wingbeat to the next fell to 1.3e-4 N and then grew, the inputs drifting; Newton on the
  wake's own fixed point (the wingbeat replayed from the same body state until its loads repeat, to 3e-10 N)
  did not converge in four steps (residual 0.08, 0.14, 0.035, 0.013, 0.031).

The robot variant only (its voltage drive has no memory beyond the command; the servo variants' wingbeat
pattern latches and blends its commands).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types

import mujoco
import numpy as np

__all__ = ["Orbit", "find", "level", "start", "on_orbit", "shifted", "set_state", "place", "PARTS", "SETTLED_M",
           "SETTLED_M_S", "SETTLE_S", "SETTLE_LQR", "LEVEL_TOL", "LEVEL_MAX_STEP", "YAW_RESERVE",
           "PITCH_PER_COMMON_SPLIT"]

#: Seconds the free robot flies at its setpoint before its state is kept as the orbit (:func:`find`'s default),
#: and the LQR weights ``sim.orbit_for`` flies it with (noise-free sensors; the rest as
#: :class:`~flapsim.hover.linear.LQRWeights`).  With the default weights the noise-free closed loop holds a
#: longitudinal oscillation of about 18 wingbeats (body pitch -1.2 to +0.5 deg at the reversals) and its body
#: velocity at the same wingbeat phase changes by about 1e-2 m/s a wingbeat for as long as it flies; with the
#: velocity's acceptable deviation 0.015 m/s against 0.1 (the oscillation's damping) that change falls to about
#: 3e-5 m/s by 6 s and stays there (1.5e-5 at 10 s), and a flight from the state it ends in, its command frozen,
#: swings with the linear model's unstable mode (``tests/test_orbit.py``; scratch scripts measured the rest).
#: The body rates are weighed at 2 rad/s here, the weight it converged with (the robot's flights weigh them
#: at 1 rad/s, which rocks it less behind its noisy sensors: ``LQRWeights.for_variant``).
SETTLE_S = 10.0
SETTLE_LQR = types.MappingProxyType({"velocity_m_s": 0.015, "rate_rad_s": 2.0})

#: The settling flight must end this close to its setpoint (m) and this slow (m/s), or find() refuses it.
SETTLED_M, SETTLED_M_S = 0.05, 0.10

#: :func:`level` sets a robot's common split when its orbit's mean body pitch is beyond this (rad), and stops
#: once it is within it.  The nominal robot's orbit is within it (+0.37 deg): its common split stays 0.
LEVEL_TOL = math.radians(0.5)
#: The split cycle's range left to the yaw control: the common split and the split cycle of the orbit without
#: it (c = 0) together stay within 0.15 - YAW_RESERVE of 1/2 (each motor's first half-cycle within Flappy's
#: 0.35-0.65, flapsim.hover.drive.SIGMA_RANGE, with 0.03 of it to spare either way; in flight the split's own
#: range narrows to +-(0.15 - |c|): drive.split_range).
YAW_RESERVE = 0.03
#: The first guess of how the orbit's mean body pitch moves with the common split, rad per cycle fraction;
#: later steps use the secant of the orbits flown.  (Nominal robot, body held at its trim: c = +0.05 moves the
#: mean fore-aft force by +0.062 of the weight, which a pitch of about -0.062 rad turns vertical.)
PITCH_PER_COMMON_SPLIT = -1.2
#: The largest change of the common split from one levelling flight to the next (cycle fraction).
LEVEL_MAX_STEP = 0.04

#: The parts of the MjData an orbit keeps (besides the native plugin state): everything integration reads.
PARTS = {"time": mujoco.mjtState.mjSTATE_TIME, "qpos": mujoco.mjtState.mjSTATE_QPOS,
         "qvel": mujoco.mjtState.mjSTATE_QVEL, "act": mujoco.mjtState.mjSTATE_ACT,
         "warmstart": mujoco.mjtState.mjSTATE_WARMSTART, "history": mujoco.mjtState.mjSTATE_HISTORY}


@dataclasses.dataclass(frozen=True)
class Orbit:
    """A simulation state on the free robot's hover motion, at a stroke reversal.

    Attributes
    ----------
    parts : dict
        ``name -> array`` of the MjData parts in :data:`PARTS` (``mj_getState`` of each), SI units.
    plugin : ndarray
        The native engine's plugin state (wake, indicial states, previous-step values, drive slots).
    wings : slice
        Where the wings' state buffer lies in ``plugin`` (the Python engine's arena holds the same values).
    command : VoltageCommand
        The command in force.
    t0 : float
        The voltage waveform's time origin, s.
    body_pitch : float
        The body's mean pitch over the last second of the settling flight, rad.
    seconds : float
        How long the settling flight flew, s.
    """

    parts: dict
    plugin: np.ndarray
    wings: slice
    command: object
    t0: float
    body_pitch: float
    seconds: float

    @property
    def time(self) -> float:
        return float(self.parts["time"][0])

    @property
    def t_prev(self) -> float:
        """The time of the last step the wake saw, s."""
        from ..coupling.native import S

        return float(self.plugin[S["t_prev"]])


def find(vehicle, trim, controller, *, seconds: float = SETTLE_S, position=(0.0, 0.0, 0.3), progress=None,
         start_from: Orbit | None = None) -> Orbit:
    """Fly ``vehicle`` (the robot, native engine) free at ``position`` (m, world) under ``controller`` with
    noise-free sensors for ``seconds`` (s) from the held-body release at ``trim`` (or, given ``start_from``, from
    that orbit with ``trim``'s command: :func:`level` continues so), and keep its state at the next reversal.
    (The state is periodic only if the closed loop has converged: see :data:`SETTLE_LQR`.)"""
    from .control import Sensors, Setpoint
    from .drive import VoltageCommand
    from .wingbeat import update_schedule

    if vehicle.native is None or vehicle.command_type is not VoltageCommand:
        raise ValueError("orbit.find needs the robot on the native engine")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number of seconds, got {seconds!r}")
    m, d = vehicle.model, vehicle.data
    h = m.opt.timestep
    f = trim.command.frequency
    sp = Setpoint(tuple(float(v) for v in position), 0.0)
    if start_from is None:
        vehicle.reset(trim.command, position=sp.position, rpy=(0.0, trim.body_pitch, 0.0))
        controller.reset(trim, sp)
        vehicle.hold(6, f)
        vehicle.release()
    else:  # the controller about the orbit it starts on (its attitude), with trim's command
        start(vehicle, start_from, position=sp.position, command=trim.command)
        controller.reset(dataclasses.replace(trim, body_pitch=start_from.body_pitch), sp)
    sensors = Sensors.ideal()
    n = int(round(seconds / h))
    per_beat, next_tick = update_schedule(controller.rate_hz, f, vehicle.pattern.phase)  # (as sim.run's)
    cmd = trim.command
    pitches = []
    if progress:
        progress(f"orbit: flying the free robot for {seconds:g} s at its setpoint (noise-free sensors, "
                 f"{type(controller).__name__}{', from the orbit before' if start_from is not None else ''})")
    for i in range(n):
        sensors.take(*vehicle.readout())
        if i == 0 or vehicle.pattern.phase >= next_tick:
            if i:
                next_tick += 1.0 / per_beat
            reading = sensors.read(d.time)
            if reading is not None:
                cmd = controller.update(reading, sp)
                vehicle.pattern.command(cmd)
            if i * h >= seconds - 1.0:  # (the last second's attitudes: the mean body pitch)
                R = d.xmat[vehicle.torso].reshape(3, 3)
                pitches.append(-math.asin(max(-1.0, min(1.0, R[2, 0]))))
        vehicle.step()
        if i % 68 == 0:
            vehicle.after_step()
            if not np.all(np.isfinite(d.qpos)):
                raise FloatingPointError(f"orbit.find: the settling flight diverged at t = {d.time:.4f} s")
    # on to the next stroke reversal (the waveform's peak) with the command in force
    ph = vehicle.pattern.phase
    vehicle.fly(max(1, int(round((math.floor(ph + 1e-9) + 1.0 - ph) / f / h))))
    vehicle.after_step()
    parts = {}
    for name, bit in PARTS.items():
        arr = np.zeros(mujoco.mj_stateSize(m, bit))
        mujoco.mj_getState(m, d, arr, bit)
        parts[name] = arr
    na = vehicle.native
    plugin = na.state(d).copy()  # (taken right after a step: no loads pending for a state that start() will move)
    # the check after the snapshot: its mj_forward marks the next step's loads as computed
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    off = float(np.linalg.norm(d.subtree_com[vehicle.torso] - np.asarray(sp.position)))
    speed = float(np.linalg.norm(d.subtree_linvel[vehicle.torso]))
    if off > SETTLED_M or speed > SETTLED_M_S:  # not a hover to start from
        raise ValueError(f"orbit.find: after {seconds:g} s the robot is {100 * off:.1f} cm from its setpoint at "
                         f"{100 * speed:.1f} cm/s (at most {100 * SETTLED_M:g} cm and {100 * SETTLED_M_S:g} cm/s "
                         "for a state on its hover motion)")
    return Orbit(parts=parts, plugin=plugin, wings=na.wing_slice(), command=cmd,
                 t0=vehicle.pattern.t0, body_pitch=float(np.mean(pitches)) if pitches else 0.0, seconds=float(seconds))


def level(fly, trim, orbit: Orbit, *, tol: float = LEVEL_TOL, max_iter: int = 6, max_step: float = LEVEL_MAX_STEP,
          progress=None) -> Orbit:
    """The orbit of ``trim`` with the common split (flapsim.hover.drive) that makes the orbit's mean body pitch
    zero, to within ``tol`` (rad): ``orbit`` itself if it is within it already.

    ``fly(trim, orbit)`` finds the orbit of a trim, its settling flight starting on ``orbit`` (:func:`find` with
    its vehicle and controller and ``start_from``; it may raise ValueError when the settling flight does not
    hover).  The common split is found by the secant method on the orbits' mean pitch (its first step from
    :data:`PITCH_PER_COMMON_SPLIT`), each step at most ``max_step`` from the orbit it starts on (from the
    held-body release a step of 0.11 lost seed 1: 41 cm off after 10 s), at most ``max_iter`` orbits, within the
    range :data:`YAW_RESERVE` leaves with ``orbit``'s split cycle; the orbit of least pitch flown is returned
    (a flight that fails, ValueError or FloatingPointError, ends the search, said on stderr).  (A robot whose pitch stops
    tilt its hover forwards or back hovers level so; nothing in the waveform turns a roll.)"""
    if abs(orbit.body_pitch) <= tol:
        return orbit
    from .drive import split_range

    # |c| + |split| <= 0.15 is symmetric in the two: the common split's room is the split's range at c = split
    lim = max(0.0, split_range(orbit.command.split_cycle)[1] - YAW_RESERVE)
    c0 = float(trim.command.common_split)
    best, c_prev, th_prev, last = orbit, c0, orbit.body_pitch, orbit

    def clip(c):  # within the range, and at most max_step from the orbit the next flight starts on
        return min(max(c, c_prev - max_step, -lim), c_prev + max_step, lim)

    c = clip(c0 - th_prev / PITCH_PER_COMMON_SPLIT)
    for _ in range(max_iter):
        if c == c_prev:  # at the range's end
            break
        if progress:
            progress(f"orbit: levelling, common split {c:+.4f} (body pitch {math.degrees(th_prev):+.2f} deg at "
                     f"{c_prev:+.4f})")
        try:
            o = fly(dataclasses.replace(trim, command=dataclasses.replace(trim.command, common_split=c)), last)
        except (ValueError, FloatingPointError) as e:  # (a flight that left its hover, or diverged)
            print(f"flapsim: levelling stopped at common split {c:+.4f} ({e}); the robot keeps the orbit at "
                  f"{best.command.common_split:+.4f}", file=sys.stderr)
            break
        if abs(o.body_pitch) < abs(best.body_pitch):
            best = o
        if abs(o.body_pitch) <= tol or o.body_pitch == th_prev:
            break
        slope = (o.body_pitch - th_prev) / (c - c_prev)
        c_prev, th_prev, last = c, o.body_pitch, o
        c = clip(c - th_prev / slope) if slope != 0 else c
    if progress:
        progress(f"orbit: level to {math.degrees(best.body_pitch):+.2f} deg mean body pitch at common split "
                 f"{best.command.common_split:+.4f}")
    return best


def on_orbit(trim, orbit: Orbit):
    """``trim`` with the orbit's command and body pitch: the reference a controller flying from ``orbit``
    regulates about, and a linear model identified from it is about (the control derivatives stay the trim's)."""
    return dataclasses.replace(trim, command=orbit.command, body_pitch=orbit.body_pitch)


def shifted(orbit: Orbit, dt: float, layout) -> Orbit:
    """``orbit`` moved ``dt`` seconds along the clock: the MjData's time, the waveform's origin, the last step's
    time and each wing's absolute times (its last step and last reversal: everything else the wings keep is
    relative) all shifted, so that the same motion flies from another start time (a dm_control episode's t = 0).
    ``layout``: the wings' arena layout (``Aerodynamics._arena.layout``: the Python engine's and the native
    engine's are the same)."""
    from ..aero.model import _SCALARS
    from ..coupling.fastpath import _NH, _SC
    from ..coupling.native import S

    plugin = orbit.plugin.copy()
    for L in np.asarray(layout):
        base = orbit.wings.start + int(L[_NH + _SC])
        for name in ("time", "t_reversal"):
            plugin[base + _SCALARS.index(name)] += dt
    for name in ("t_prev", "t0"):
        plugin[S[name]] += dt
    parts = {**orbit.parts, "time": orbit.parts["time"] + dt}
    return dataclasses.replace(orbit, parts=parts, plugin=plugin, t0=orbit.t0 + dt)


def set_state(m, d, orbit: Orbit) -> None:
    """Reset ``d`` and put the orbit's MjData parts (not the wings' state: see :func:`start`) into it."""
    mujoco.mj_resetData(m, d)
    for name, bit in PARTS.items():
        arr = orbit.parts[name]
        if arr.size != mujoco.mj_stateSize(m, bit):
            raise ValueError(f"orbit.start: the orbit's {name} has {arr.size} values, this model {mujoco.mj_stateSize(m, bit)}"
                             ": an orbit of another model")
        mujoco.mj_setState(m, d, arr, bit)


def place(d, *, position=(0.0, 0.0, 0.3), rpy=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
          angular_velocity=(0.0, 0.0, 0.0)) -> None:
    """Move the floating body of ``d`` (its free joint first in qpos/qvel) rigidly, with everything on it: the
    torso frame to ``position`` (m), the attitude turned about the vertical to the heading ``rpy[2]`` and then by
    ``rpy[0]``, ``rpy[1]`` (roll, pitch, body axes); ``velocity`` (m/s, world) and ``angular_velocity`` (rad/s,
    body axes) added.  The wings' joints are relative and the angular velocity is in body axes: only the linear
    velocity and the free joint's warm-start acceleration turn with it."""
    q = d.qpos[3:7].copy()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    yaw_now = math.atan2(R[3], R[0])
    q_yaw, q_rp, q_new = np.zeros(4), np.zeros(4), np.zeros(4)
    mujoco.mju_axisAngle2Quat(q_yaw, np.array([0.0, 0.0, 1.0]), float(rpy[2]) - yaw_now)
    mujoco.mju_euler2Quat(q_rp, np.array([float(rpy[0]), float(rpy[1]), 0.0]), "XYZ")
    mujoco.mju_mulQuat(q_new, q_yaw, q)
    mujoco.mju_mulQuat(q_new, q_new.copy(), q_rp)
    q_new /= np.linalg.norm(q_new)
    R_new = np.zeros(9)
    mujoco.mju_quat2Mat(R_new, q_new)
    turn = R_new.reshape(3, 3) @ R.reshape(3, 3).T
    d.qpos[:3] = np.asarray(position, dtype=float)
    d.qpos[3:7] = q_new
    d.qvel[:3] = turn @ d.qvel[:3] + np.asarray(velocity, dtype=float)
    d.qvel[3:6] += np.asarray(angular_velocity, dtype=float)
    d.qacc_warmstart[:3] = turn @ d.qacc_warmstart[:3]


def start(vehicle, orbit: Orbit, *, position=(0.0, 0.0, 0.3), rpy=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
          angular_velocity=(0.0, 0.0, 0.0), command=None) -> None:
    """Put ``vehicle`` (the robot; either engine) on ``orbit``: its torso frame at ``position`` (m), its
    attitude the orbit's turned about the vertical to the heading ``rpy[2]`` (rad) and then by ``rpy[0]``,
    ``rpy[1]`` (roll, pitch, rad, body axes), ``velocity`` (m/s, world) and ``angular_velocity`` (rad/s, body
    axes) added to the body's, flying ``command`` (default: the orbit's).  The wings, drive and wake come with
    it."""
    from .drive import VoltageCommand, VoltageDrive

    if vehicle.command_type is not VoltageCommand:
        raise ValueError(f"orbit.start: the {vehicle.variant} variant has no orbit (the robot only)")
    m, d = vehicle.model, vehicle.data
    set_state(m, d, orbit)
    if vehicle.native is not None:
        st = vehicle.native.state(d)
        if st.size != orbit.plugin.size:
            raise ValueError("orbit.start: the orbit's native state does not fit this model")
        st[:] = orbit.plugin
    else:
        vehicle.aero.restore(orbit.plugin[orbit.wings], t_prev=orbit.t_prev)
    place(d, position=position, rpy=rpy, velocity=velocity, angular_velocity=angular_velocity)
    cmd = orbit.command if command is None else command
    vehicle.pattern = VoltageDrive(cmd, t0=orbit.t0)
    vehicle.pattern.clock(d.time)
    if vehicle.native is not None:
        na, data = vehicle.native, d
        na.command(data, cmd, t0=orbit.t0)
        na.wind(data)  # still air first: the orbit's own header is the settling flight's (found in still air)
        vehicle._native_wind()
        vehicle.pattern.on_command = lambda cmd: na.command(data, cmd)
    mujoco.mj_forward(m, d)
