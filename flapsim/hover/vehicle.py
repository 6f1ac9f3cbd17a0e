"""The hummingbird robot in MuJoCo: joint drive from wingbeat targets, sensors, one step.

All model names live here (the vehicle's constants).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re

import mujoco
import numpy as np

from ..aero import AeroConfig
from ..coupling import Aerodynamics
from ..coupling.servos import JointServos
from ..paths import model_path
from .drive import VoltageCommand, VoltageDrive
from .wingbeat import ModulatedWingbeat, WingbeatCommand

__all__ = ["Hummingbird", "VARIANTS", "Measurement", "SERVO_JOINTS", "servos_for", "place_wings", "drive",
           "flap_held", "release", "randomize_robot"]

#: "robot": the robot as built (motor-driven stroke at resonance, free pitch hinge; models/mjcf/hummingbird/
#: robot.xml); "actuated" and "passive": the idealised vehicles whose stroke (and pitch) are servo-driven.
VARIANTS = {"robot": "hummingbird/scene_robot.xml", "actuated": "hummingbird/scene.xml",
            "passive": "hummingbird/scene_passive.xml"}
#: The variants driven by servos on a wingbeat pattern (WingbeatCommand); the robot takes volts (VoltageCommand).
SERVO_VARIANTS = ("actuated", "passive")
SIDES = ("left", "right")
TORSO = "torso"
KEYFRAME = "hover"


@dataclasses.dataclass(frozen=True)
class Measurement:
    """What the flight controller reads: IMU and a motion-capture pose.

    Attributes
    ----------
    t : float
        Time the measurement was taken, s.
    position : ndarray (3,)
        IMU site position in the world, m.
    quaternion : ndarray (4,)
        IMU site orientation (w, x, y, z).
    gyro : ndarray (3,)
        Body angular velocity in the IMU frame, rad/s.
    accelerometer : ndarray (3,)
        Specific force in the IMU frame, m/s^2.
    """

    t: float
    position: np.ndarray
    quaternion: np.ndarray
    gyro: np.ndarray
    accelerometer: np.ndarray


#: Servo-driven joints (name) -> their target key in the wingbeat pattern's output (side, angle).
SERVO_JOINTS = {f"{joint}_{side}": (side, key) for side in SIDES
                for key, joint in (("theta", "stroke"), ("psi", "deviation"), ("beta", "pitch"))}


def servos_for(model: mujoco.MjModel) -> JointServos:
    """The wing servos of a hummingbird model (call before the aerodynamics add their armature)."""
    return JointServos(model, SERVO_JOINTS, keyframe=model.key(KEYFRAME).id)


def _flat(targets: dict) -> dict:
    return {(side, key): targets[side][key] for side in SIDES for key in targets[side]}


def place_wings(model: mujoco.MjModel, data: mujoco.MjData, servos: JointServos, targets: dict) -> None:
    """Put every wing joint at the pattern's angle (the passive pitch hinges too)."""
    for (side, key), adr in servos.qpos_addresses().items():
        data.qpos[adr] = targets[side][key][0]
    for side in SIDES:
        data.qpos[int(model.joint(f"pitch_{side}").qposadr[0])] = targets[side]["beta"][0]


def drive(servos: JointServos, data: mujoco.MjData, targets: dict) -> None:
    """Command every servo from the pattern's output ``targets``."""
    servos.apply(data, _flat(targets))


def flap_held(step, data: mujoco.MjData, steps: int, velocity=None) -> None:
    """``steps`` calls of ``step()`` with the floating body held at its pose (and ``velocity``, the free joint's
    six, default at rest): the wings, servos and wake settle while the body does not move."""
    q = data.qpos[:7].copy()
    v = np.zeros(6) if velocity is None else np.asarray(velocity, dtype=float)
    for _ in range(int(steps)):
        step()
        data.qpos[:7], data.qvel[:6] = q, v


def release(model: mujoco.MjModel, data: mujoco.MjData, velocity=(0.0, 0.0, 0.0),
            angular_velocity=(0.0, 0.0, 0.0)) -> None:
    """Free a floating body that was held while the wings flapped, momentum-consistently.

    Holding the torso at rest while the wings move leaves the vehicle's total
    momentum that of the wings alone (at a stroke reversal the flipping wings
    carry a large pitch angular momentum); releasing it so would hand the body
    that momentum.  Instead the free joint's velocity is set so that the
    generalised momentum of the floating base, ``M[:6, :] qvel`` (the vehicle's
    total linear and angular momentum), equals that of the whole vehicle moving
    rigidly at ``velocity`` (m/s, world) and ``angular_velocity`` (rad/s, body
    axes): ``qvel[:6] = v0 - M[:6, :6]^-1 M[:6, 6:] qvel[6:]``.
    """
    mujoco.mj_fwdPosition(model, data)  # the mass matrix (not mj_forward: that would fix this step's loads)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    v0 = np.concatenate([np.asarray(velocity, dtype=float), np.asarray(angular_velocity, dtype=float)])
    data.qvel[:6] = v0 - np.linalg.solve(M[:6, :6], M[:6, 6:] @ data.qvel[6:])
    mujoco.mj_forward(model, data)


def randomize_robot(model: mujoco.MjModel, seed: int) -> dict:
    """Draw one robot from the build-to-build spread and apply it to ``model`` (compiled, not yet bound).

    As Flappy's ``FWMAV.randomize`` (purdue-biorobotics/flappy, flappy/envs/fwmav/fwmav.py): each stroke
    spring x N(1, 0.07); each pitch stop x N(1, 0.07) about the vertical, drawn independently; each
    mid-stroke N(0, 0.05) rad; each body's mass and inertia x N(1, 0.1); each motor's resistance
    x (1 + |N(0, 0.1)|), which scales the actuator's gain and back-EMF bias by 1/R.  Returns what was drawn.
    """
    rng = np.random.default_rng([int(seed), 12])
    drawn = {}
    for side in SIDES:
        js = model.joint(f"stroke_{side}")
        k = float(rng.normal(1.0, 0.07))
        model.jnt_stiffness[js.id] *= k
        mid = float(rng.normal(0.0, 0.05))
        model.qpos_spring[int(js.qposadr[0])] = mid
        jp = model.joint(f"pitch_{side}")
        lo, hi = model.jnt_range[jp.id]
        c = np.pi / 2
        f_lo, f_hi = float(rng.normal(1.0, 0.07)), float(rng.normal(1.0, 0.07))
        model.jnt_range[jp.id] = (c - (c - lo) * f_lo, c + (hi - c) * f_hi)
        a = model.actuator(f"motor_{side}").id
        r = 1.0 + abs(float(rng.normal(0.0, 0.1)))
        model.actuator_gainprm[a, 0] /= r
        model.actuator_biasprm[a, 2] /= r
        drawn[side] = {"spring_factor": k, "mid_stroke_rad": mid, "pitch_stop_factors": (f_lo, f_hi),
                       "resistance_factor": r}
    masses = {}
    for b in range(1, model.nbody):
        f = float(rng.normal(1.0, 0.1))
        model.body_mass[b] *= f
        model.body_inertia[b] *= f
        masses[model.body(b).name] = f
    drawn["mass_factors"] = masses
    return drawn


class Hummingbird:
    """The Purdue hummingbird robot with flapsim's aerodynamics.

    Parameters
    ----------
    variant : {"robot", "actuated", "passive"}
        The robot as built (its commands are :class:`~flapsim.hover.drive.VoltageCommand`), or one of the
        idealised servo-driven vehicles (commands :class:`~flapsim.hover.wingbeat.WingbeatCommand`): pitch
        driven by a servo, or a passive torsional-spring hinge.
    config : AeroConfig, optional
        The aerodynamic options; a default ``shedding_buffer`` becomes :attr:`SHEDDING_BUFFER` (a stroke of
        this vehicle fits it: the same wake, a smaller state).
    wind : array (3,) or callable of time, optional
        World-frame wind, m/s.
    aerodynamics : {"flapsim", "mujoco-fluid", "none"}
        flapsim's indicial-Polhamus model (default); MuJoCo's own ellipsoid
        fluid model on the wings (the torso gets MuJoCo's inertia-box model);
        or none (the wings move in vacuum).  The last two are for comparison:
        ``aero`` is then None.
    strips : int, optional
        Strips per wing instead of the model file's 16.
    backend : {"auto", "compiled", "reference"}
        See :class:`flapsim.coupling.Aerodynamics`.
    randomize : int or None
        The robot only: a seed that draws this vehicle from the robot's build-to-build spread
        (:func:`randomize_robot`; ``drawn`` holds what was drawn); None (default): the nominal robot.
    engine : {"auto", "native", "python"}
        ``"native"``: MuJoCo steps the aerodynamics and the motors' voltage waveform itself (the
        ``flapsim.aero`` plugin, :mod:`flapsim.coupling.native`): ``mj_step`` alone flies the robot, with no
        Python per step.  ``"python"``: flapsim's Python step before each ``mj_step`` (the reference; the two
        fly bit-identical trajectories, ``tests/test_native.py``).  ``"auto"`` (default): native for the robot
        with flapsim's aerodynamics on the compiled backend, a steady wind or a :class:`WindProfile`, where
        the native step can run; python otherwise.
    """

    AERODYNAMICS = ("flapsim", "mujoco-fluid", "none")
    #: The shedding buffer the vehicle gives AeroConfig when the caller leaves it at its default.
    SHEDDING_BUFFER = 512

    def __init__(self, variant: str = "robot", *, config: AeroConfig | None = None, wind=None,
                 aerodynamics: str = "flapsim", strips: int | None = None, backend: str = "auto",
                 randomize: int | None = None, engine: str = "auto"):
        if engine not in ("auto", "native", "python"):
            raise ValueError(f"engine must be 'auto', 'native' or 'python', got {engine!r}")
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}")
        if aerodynamics not in self.AERODYNAMICS:
            raise ValueError(f"aerodynamics must be one of {', '.join(self.AERODYNAMICS)}, got {aerodynamics!r}")
        if strips is not None and (isinstance(strips, bool) or not isinstance(strips, int) or strips < 1):
            raise ValueError(f"strips must be an integer >= 1, got {strips!r}")
        self.variant = variant
        self.model_file = model_path(VARIANTS[variant])
        spec = mujoco.MjSpec.from_file(str(self.model_file))
        if strips is not None:
            for t in spec.texts:
                if t.name.startswith("flapsim.wing.") and "strips=" in t.data:
                    t.data = re.sub(r"strips=\d+", f"strips={strips}", t.data)
        self.engine = self._choose_engine(engine, variant, aerodynamics, backend, wind)
        config = AeroConfig() if config is None else config
        if config.shedding_buffer == AeroConfig.shedding_buffer:
            # a stroke is ~150 steps at 34 Hz and 0.1 ms: 512 events hold it 3.5 times over (the same wake as
            # any larger buffer), and each simulation's state is 0.7 MB instead of 2.4 MB
            config = dataclasses.replace(config, shedding_buffer=self.SHEDDING_BUFFER)
        if self.engine == "native":
            from ..coupling import native

            self.model = native.compile_model(spec, config=config)
        else:
            self.model = spec.compile()
        self.drawn = None
        if randomize is not None:
            if variant != "robot":
                raise ValueError(f"randomize draws robots: the {variant} variant has no build-to-build spread")
            self.drawn = randomize_robot(self.model, randomize)
            mujoco.mj_setConst(self.model, mujoco.MjData(self.model))  # the subtree masses of the new masses
        self.data = mujoco.MjData(self.model)
        m = self.model
        # before the aerodynamics add their stabiliser's armature (see JointServos)
        self.servos = servos_for(m) if variant in SERVO_VARIANTS else None
        self.command_type = WingbeatCommand if self.servos is not None else VoltageCommand
        self.aerodynamics = aerodynamics
        self.native = None
        self._wind = wind
        if self.engine == "native":  # (flapsim's aerodynamics: _choose_engine)
            self.native = native.NativeAerodynamics(m, config=config)
            self.aero = self.native.reference  # the wings' declarations and options (not stepped)
        elif aerodynamics == "flapsim":
            self.aero = Aerodynamics(m, config=config, wind=wind, backend=backend)
        else:
            self.aero = None
            if aerodynamics == "none":
                m.opt.density = m.opt.viscosity = 0.0
            else:
                if callable(wind):
                    raise ValueError("aerodynamics='mujoco-fluid' takes a steady wind (3 numbers, m/s), not a function")
                if wind is not None:
                    m.opt.wind = np.asarray(wind, dtype=float)  # MuJoCo's wind is uniform and steady
                for side in SIDES:
                    m.geom_fluid[m.geom(f"wing_{side}").id, 0] = 1.0  # fluidshape="ellipsoid", default coefficients
        self.torso = m.body(TORSO).id
        self._free_joint = int(m.body_jntadr[self.torso])
        self.mass = float(m.body_subtreemass[self.torso])
        self.weight = self.mass * float(np.linalg.norm(m.opt.gravity))
        self._sensor = {n: (int(m.sensor(n).adr[0]), int(m.sensor(n).dim[0]))
                        for n in ("gyro", "accelerometer", "position", "orientation")}
        self.pattern: ModulatedWingbeat | VoltageDrive | None = None
        # the driven joints' limits (a passive pitch hinge rests on its stops by design: not counted)
        kinds = ("stroke", "pitch") if variant == "actuated" else ("stroke",)
        self._motors = np.array([m.actuator(f"motor_{side}").id for side in SIDES]) if self.servos is None else None
        limited = [m.joint(f"{kind}_{side}") for side in SIDES for kind in kinds]
        self._limit_adr = [int(j.qposadr[0]) for j in limited]  # (a list: read per stretch from qpos.tolist())
        self._limit_rng = np.array([m.jnt_range[j.id] for j in limited])
        # (as Python floats too: joint_limit_margin runs at nearly every stretch of a flight, and numpy's
        # reductions of two-element arrays cost more than the stretch's other bookkeeping)
        self._limit_lo, self._limit_hi = self._limit_rng[:, 0].tolist(), self._limit_rng[:, 1].tolist()
        self._sensor_slices = tuple(slice(a, a + n) for a, n in (self._sensor[name] for name in
                                                                   ("position", "orientation", "gyro", "accelerometer")))

    @staticmethod
    def _choose_engine(engine, variant, aerodynamics, backend, wind) -> str:
        from ..scenario import WindProfile

        why = None
        if variant in SERVO_VARIANTS:
            why = f"the {variant} variant's servo pattern runs in Python"
        elif aerodynamics != "flapsim":
            why = f"aerodynamics={aerodynamics!r}"
        elif backend == "reference":
            why = "the reference backend is numpy"
        elif callable(wind) and not isinstance(wind, WindProfile):
            why = "a wind function of time (give a WindProfile or a steady wind)"
        if why is None and engine != "python":  # (asked for Python: the plugin is not even registered)
            from ..coupling import native

            if not native.available():
                why = "the native step is unavailable here"
        if engine == "native" and why is not None:
            raise ValueError(f"engine='native' cannot fly this vehicle: {why}")
        if engine == "auto":
            return "python" if why is not None else "native"
        return engine

    def _native_wind(self) -> None:
        from ..scenario import WindProfile

        w = self._wind
        if isinstance(w, WindProfile):
            self.native.wind(self.data, w.steady, w.gust, w.start, w.duration)
        elif w is not None:
            self.native.wind(self.data, np.asarray(w, dtype=float))

    def set_wind(self, wind) -> None:
        """Replace the wind (as the constructor's ``wind``, of the same kind); it takes effect at the next
        :meth:`reset` or orbit start on the native engine, at the next step on the Python one."""
        self._wind = wind
        if self.native is None and self.aero is not None:
            self.aero.set_wind(wind)

    # -- state -------------------------------------------------------------------
    def reset(self, command: WingbeatCommand | VoltageCommand, *, position=(0.0, 0.0, 0.3), rpy=(0.0, 0.0, 0.0),
              velocity=(0.0, 0.0, 0.0)) -> None:
        """Start at ``position`` (m) with roll, pitch, yaw ``rpy`` (rad) and ``velocity`` (m/s), wings on the pattern."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key(KEYFRAME).id)
        d.qpos[:3] = position
        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.asarray(rpy, dtype=float), "XYZ")
        d.qpos[3:7] = q
        d.qvel[:3] = velocity
        if not isinstance(command, self.command_type):
            raise TypeError(f"the {self.variant} vehicle takes a {self.command_type.__name__}, got "
                            f"{type(command).__name__}")
        if self.servos is not None:
            self.pattern = ModulatedWingbeat(command, t0=0.0)
            place_wings(m, d, self.servos, self.pattern(0.0))
        else:  # the robot starts at rest, wings at mid-stroke and hanging: the motors start it flapping
            self.pattern = VoltageDrive(command, t0=0.0)
            if self.native is not None:  # the plugin applies the waveform; the pattern keeps the phase
                na, data = self.native, d
                na.command(data, command, t0=0.0)
                self._native_wind()
                self.pattern.on_command = lambda cmd: na.command(data, cmd)
        if self.aero is not None and self.native is None:  # (the native state is the MjData's, reset above)
            self.aero.reset()
        mujoco.mj_forward(m, d)

    def fork(self) -> "Hummingbird":
        """Another simulation of this vehicle: the same model and native step, its own MjData and drive.

        Forks fly in threads at once (``mj_step`` releases the GIL; see :mod:`flapsim.hover.batch`).  Only on
        the native engine: the Python step's wake belongs to its one Aerodynamics."""
        if self.native is None:
            raise ValueError("fork() needs the native engine (engine='native'): the Python step carries one "
                             "simulation's wake")
        new = copy.copy(self)
        new.data = mujoco.MjData(self.model)
        new.pattern = None
        return new

    def release(self, velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.0)) -> None:
        """Free the held body momentum-consistently; see :func:`release`."""
        release(self.model, self.data, velocity, angular_velocity)

    def hold(self, beats: float, frequency: float, velocity=None) -> None:
        """Flap ``beats`` wingbeats (at ``frequency`` Hz) with the body held; see :func:`flap_held` (on the
        native engine MuJoCo holds it, inside one ``mj_step(nstep)``: the same steps)."""
        steps = int(round(beats / frequency / self.model.opt.timestep))
        if self.native is None:
            flap_held(self.step, self.data, steps, velocity)
            return
        d = self.data
        v = np.zeros(6) if velocity is None else np.asarray(velocity, dtype=float)
        self.native.hold(d, self._free_joint, qvel=v)
        try:
            self.fly(steps)
        finally:
            self.native.free(d)

    def drive(self):
        """Set the controls at the current time: every servo's from the pattern (returns the targets), or the
        motors' voltages (returns them, V); on the native engine only the pattern's clock (returns None)."""
        if self.native is not None:  # the plugin writes the voltages inside mj_step; the pattern keeps the phase
            self.pattern.clock(self.data.time)
            return None
        targets = self.pattern(self.data.time)
        if self.servos is None:
            self.data.ctrl[self._motors] = targets
        else:
            drive(self.servos, self.data, targets)
        return targets

    def apply(self) -> None:
        """Write the aerodynamic loads for the coming ``mj_step`` (the native engine does so inside it)."""
        if self.native is None and self.aero is not None:
            self.aero.apply(self.data)

    def after_step(self) -> None:
        """Raise the native step's errors of the last steps (see NativeAerodynamics.check); no-op otherwise."""
        if self.native is not None:
            self.native.check(self.data)

    def fly(self, steps: int) -> None:
        """``steps`` steps with the command as it is: one ``mj_step(nstep=steps)`` on the native engine."""
        if self.native is not None:
            self.native.step(self.data, steps)
            self.pattern.clock(self.data.time)
        else:
            for _ in range(int(steps)):
                self.step()

    def step(self) -> None:
        self.drive()
        if self.native is not None:
            self.native.step(self.data)
        elif self.aero is not None:
            self.aero.step(self.data)
        else:
            mujoco.mj_step(self.model, self.data)

    def measure(self) -> Measurement:
        sd = self.data.sensordata
        p, o, g, a = self._sensor_slices
        return Measurement(float(self.data.time), sd[p].copy(), sd[o].copy(), sd[g].copy(), sd[a].copy())

    def readout(self) -> tuple:
        """What :meth:`measure` reads, as plain floats: (t (s), position (3, m), quaternion (4), gyro (3, rad/s)),
        the sequences as lists; for :meth:`flapsim.hover.control.Sensors.take`, which a runner calls thousands
        of times a flight."""
        sd = self.data.sensordata.tolist()
        p, o, g, _ = self._sensor_slices
        return float(self.data.time), sd[p], sd[o], sd[g]

    # -- derived -------------------------------------------------------------------
    def com(self) -> np.ndarray:
        return self.data.subtree_com[self.torso].copy()

    def tilt_deg(self) -> float:
        """Angle between the body's z axis and the vertical, deg."""
        z = self.data.xmat[self.torso].reshape(3, 3)[:, 2]
        return float(np.degrees(np.arccos(np.clip(z[2], -1.0, 1.0))))

    def joint_limit_margin(self) -> float:
        """Smallest distance of a driven wing joint (stroke; pitch when actuated) from its range limits, rad
        (negative: beyond; NaN when a joint angle is NaN, as numpy's min would give)."""
        qpos = self.data.qpos.tolist()
        q = [qpos[a] for a in self._limit_adr]
        if math.isnan(sum(q)):  # a NaN angle (a diverged state): Python's min would skip it depending on the order
            return math.nan
        return min(min(x - lo for x, lo in zip(q, self._limit_lo, strict=True)),
                   min(hi - x for x, hi in zip(q, self._limit_hi, strict=True)))
