"""A dm_control (composer) hover task for the hummingbird robot, with the dm_env API.

Three lines::

    import flapsim.hover.env as fenv
    env = fenv.hover_env(seed=0)
    ts = env.reset(); ts = env.step(env.task.trim_action)

* **Observations** (what a flight controller has): ``gyro`` (rad/s, IMU
  frame), ``accelerometer`` (m/s^2, IMU frame), ``position`` (m, world, e.g.
  motion capture), ``orientation`` (quaternion w x y z), ``setpoint`` (m) and
  ``previous_action`` (the last action: the robot's voltage command, or a variant's wingbeat command).
* **Actions**: on the robot (the default vehicle) its voltage command ``(amplitude V, differential V,
  bias V, split_cycle cycles)``, bounded by :data:`flapsim.hover.drive.VOLTAGE_LIMITS` (Flappy's action
  bounds; each motor's voltage is also clipped to the 18 V supply), applied from the next step as the
  robot's controller does.  On an idealised variant the wingbeat command ``(amplitude rad, differential
  rad, bias rad, split_cycle cycles, frequency Hz, pitch_amplitude rad)``, bounded by
  :data:`flapsim.hover.wingbeat.LIMITS`; a command that would pass the stroke limit has its amplitude
  reduced, takes effect at the next stroke reversal and blends in over half a wingbeat.
* **Reward** in (-effort_weight * 6, 1]: ``exp(-|p - p_set|^2 / position_scale^2)
  * exp(-tilt^2 / tilt_scale^2) - effort_weight * sum(((a - a_trim) / range)^2)``.
* **Termination** (discount 0): the body below ``floor_margin`` m, tilted past
  90 deg, or outside a box of half-size ``box_m`` around the setpoint.
* **Start**: at the setpoint, offset uniformly by up to ``start_position_m``,
  ``start_angle_deg`` (roll, pitch, yaw about the trim attitude) and
  ``start_velocity``, wings on the pattern at the trim command, flapped for
  ``hold_beats`` wingbeats with the body held so that the wake is periodic, then
  released (the idealised variants); the robot starts on its free hover motion
  instead (``start_on_orbit``, default: :mod:`flapsim.hover.orbit`, moved to
  t = 0, with the same offsets; its trim action is the orbit's command);
  optional steady wind, uniform in direction in the horizontal plane, of speed
  up to ``max_wind`` m/s (drawn per episode).
* **Randomised robots** (``randomize_robots = N``): each episode flies one of N
  robots drawn from the build-to-build spread
  (:func:`flapsim.hover.vehicle.randomize_robot`, seeds 0 to N-1, chosen by the
  episode's random state), started at its own trim, whose command is the
  effort term's reference (each
  solved once, then kept in the trim cache); ``task.robot`` says which.

The aerodynamics enter through :class:`flapsim.coupling.DmControlHook` in
``before_substep``, so composer's recompilation on reset is safe; the servos
are re-bound on each new model first (they must see it before the
aerodynamics add their stabiliser's armature).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from .._display import default_gl

default_gl()  # before dm_control reads MUJOCO_GL: headless, its renderer is EGL's (flapsim.hover.gym_env renders)

from dm_control import composer, mjcf  # noqa: E402
from dm_control.composer.observation import observable
from dm_env import specs

from ..aero import AeroConfig
from ..coupling import DmControlHook
from ..paths import model_path
from .drive import VoltageDrive
from .vehicle import (KEYFRAME, SERVO_VARIANTS, TORSO, VARIANTS, Hummingbird, drive, flap_held, place_wings,
                      randomize_robot, release, servos_for)
from .wingbeat import LIMITS, ModulatedWingbeat

__all__ = ["HoverTask", "TaskOptions", "hover_env", "ACTION_NAMES"]

ACTION_NAMES = tuple(LIMITS)  # the idealised variants' action names; a task's own: HoverTask.action_names


@dataclasses.dataclass(frozen=True)
class TaskOptions:
    """Options of :class:`HoverTask` (SI units).

    Attributes
    ----------
    setpoint : tuple of 3 floats
        Where to hover, m (world).
    control_timestep : float
        Seconds between actions (default 14.7 ms: 147 physics steps, about half a wingbeat).
    start_position_m, start_angle_deg, start_velocity : float
        Largest random offset of the start from the setpoint (m), of roll/pitch/yaw from the trim
        attitude (deg) and of each velocity component (m/s).  0 for a fixed start.
    max_wind : float
        Largest steady horizontal wind speed drawn per episode, m/s (0: still air).
    position_scale, tilt_scale_deg, effort_weight : float
        Reward shape: position error (m) and tilt (deg) scales, effort weight (dimensionless).
    box_m : float
        Half-size of the box around the setpoint the vehicle must stay in, m.
    floor_margin : float
        Lowest allowed centre-of-mass height, m.
    hold_beats : int
        Wingbeats flapped with the body held before the episode starts (6: the secondary wake fills, as in the
        trim).
    randomize_robots : int
        0 (default): the nominal robot.  N > 0: each episode flies one of N robots drawn from the build-to-build
        spread (seeds 0 to N-1; the robot variant only), each from its own trim.  A robot's first episode in a
        process solves its trim and its orbit (with ``level_trim``, up to 7 settling flights of 10 s simulated);
        both are cached on disk after that.
    start_on_orbit : bool
        The robot (default True): each episode starts on the robot's free hover motion
        (:mod:`flapsim.hover.orbit`, moved to t = 0, then offset as above), not from the held-body release;
        ``hold_beats`` then does not apply.  The idealised variants always start from the held-body release.
    level_trim : bool
        The robot (default True): start on the orbit levelled by the waveform's common split
        (:func:`flapsim.hover.orbit.level`; the action keeps the trim's common split); False: the orbit with
        the common split 0, Flappy's waveform as it is.
    """

    setpoint: tuple = (0.0, 0.0, 0.3)
    control_timestep: float = 0.0147
    start_position_m: float = 0.03
    start_angle_deg: float = 5.0
    start_velocity: float = 0.05
    max_wind: float = 0.0
    position_scale: float = 0.05
    tilt_scale_deg: float = 20.0
    effort_weight: float = 0.01
    box_m: float = 0.5
    floor_margin: float = 0.03
    hold_beats: int = 6
    randomize_robots: int = 0
    start_on_orbit: bool = True
    level_trim: bool = True

    def __post_init__(self) -> None:
        if len(self.setpoint) != 3 or not all(math.isfinite(float(v)) for v in self.setpoint):
            raise ValueError(f"TaskOptions.setpoint must be three finite numbers (m), got {self.setpoint!r}")
        for f in dataclasses.fields(self):
            if f.name == "setpoint":
                continue
            if f.name in ("start_on_orbit", "level_trim"):
                if not isinstance(getattr(self, f.name), bool):
                    raise ValueError(f"TaskOptions.{f.name} must be True or False, got {getattr(self, f.name)!r}")
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"TaskOptions.{f.name} must be a finite number >= 0, got {v!r}")
        for name in ("control_timestep", "position_scale", "tilt_scale_deg", "box_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"TaskOptions.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("hold_beats", "randomize_robots"):
            if not isinstance(getattr(self, name), int):
                raise ValueError(f"TaskOptions.{name} must be an integer, got {getattr(self, name)!r}")


class _Scene(composer.Entity):
    """The whole hummingbird scene file as composer's root entity (names stay unprefixed)."""

    def _build(self, path: str):
        self._mjcf_root = mjcf.from_path(path)

    @property
    def mjcf_model(self):
        return self._mjcf_root


#: The model arrays :func:`flapsim.hover.vehicle.randomize_robot` changes.
_RANDOMISED = ("jnt_stiffness", "qpos_spring", "jnt_range", "actuator_gainprm", "actuator_biasprm", "body_mass",
               "body_inertia")


def _rpy_quat(rpy) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_euler2Quat(q, np.asarray(rpy, dtype=float), "XYZ")
    return q


class HoverTask(composer.Task):
    """Hold a setpoint with the hummingbird robot (see the module docstring).

    Parameters
    ----------
    trim : flapsim.hover.trim.Trim
        The hover trim (its command is the default action, its attitude the start's).
    variant : {"robot", "actuated", "passive"}
        The robot (default: the action is its voltage command, amplitude, differential, bias in V and split
        cycle, within Flappy's limits) or an idealised servo-driven variant (the action is the wingbeat command).
    options : TaskOptions
    config : AeroConfig, optional
    trim_of : callable, optional
        ``trim_of(seed)``: the trim of the robot drawn from ``seed``, for ``options.randomize_robots`` (default:
        :func:`flapsim.hover.sim.trim_for`, solved once per robot and cached).
    """

    def __init__(self, trim, *, variant: str = "robot", options: TaskOptions | None = None,
                 config: AeroConfig | None = None, trim_of=None):
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}")
        self.options = options or TaskOptions()
        if self.options.randomize_robots and variant != "robot":
            raise ValueError(f"TaskOptions.randomize_robots draws robots: the {variant} variant has no "
                             "build-to-build spread")
        self.nominal_trim = self.trim = trim
        self.robot = None  # the seed of the episode's randomised robot; None: the nominal one
        if trim_of is None:
            def trim_of(seed, _cfg=config or AeroConfig()):
                from .sim import trim_for

                return trim_for("robot", _cfg, randomize=seed)
        self._trim_of = trim_of
        def orbit_of(seed, _cfg=config or AeroConfig()):
            from .sim import orbit_for

            return orbit_for("robot", _cfg, randomize=seed, level=self.options.level_trim)
        self._orbit_of = orbit_of
        self.orbit = None  # the episode's start on the orbit (moved to t = 0), or None (held-body release)
        self._nominal = None  # (model address, the nominal values randomize_robot changes)
        self.variant = variant
        self._root = _Scene(str(model_path(VARIANTS[variant])))
        hook_cfg = config or AeroConfig()
        if hook_cfg.shedding_buffer == AeroConfig.shedding_buffer:  # the vehicle's own (its orbit's state layout)
            hook_cfg = dataclasses.replace(hook_cfg, shedding_buffer=Hummingbird.SHEDDING_BUFFER)
        self._hook = DmControlHook(config=hook_cfg, wind=lambda t: self._wind)
        self._wind = np.zeros(3)
        self._model_address = None
        self.command_type = type(trim.command)
        self.action_names = tuple(self.command_type.LIMITS)
        self._lo = np.array([self.command_type.LIMITS[n][0] for n in self.action_names])
        self._hi = np.array([self.command_type.LIMITS[n][1] for n in self.action_names])
        self.trim_action = np.array(trim.command.as_tuple())
        self._previous = self.trim_action.copy()
        self._setpoint = np.asarray(self.options.setpoint, dtype=float)
        self._servo_driven = variant in SERVO_VARIANTS
        self.pattern = ModulatedWingbeat(trim.command) if self._servo_driven else VoltageDrive(trim.command)
        opts = self.options
        h = float(self._root.mjcf_model.option.timestep or 0.002)
        n = max(1, int(round(opts.control_timestep / h)))
        self.set_timesteps(control_timestep=n * h, physics_timestep=h)
        self._task_observables = {
            "gyro": observable.Generic(lambda physics: physics.named.data.sensordata["gyro"].copy()),
            "accelerometer": observable.Generic(lambda physics: physics.named.data.sensordata["accelerometer"].copy()),
            "position": observable.Generic(lambda physics: physics.named.data.sensordata["position"].copy()),
            "orientation": observable.Generic(lambda physics: physics.named.data.sensordata["orientation"].copy()),
            "setpoint": observable.Generic(lambda physics: self._setpoint.copy()),
            "previous_action": observable.Generic(lambda physics: self._previous.copy()),
        }
        for obs in self._task_observables.values():
            obs.enabled = True

    # -- composer.Task ------------------------------------------------------------------
    @property
    def root_entity(self):
        return self._root

    @property
    def task_observables(self):
        return self._task_observables

    def action_spec(self, physics):
        return specs.BoundedArray(shape=(len(self.action_names),), dtype=np.float64, minimum=self._lo,
                                  maximum=self._hi, name="\t".join(self.action_names))

    def _bind(self, physics) -> None:
        """Servos for a new model (before the aerodynamics add their armature), then the aerodynamics."""
        m = physics.model.ptr
        if self._model_address == m._address:
            return
        if self._servo_driven:
            self._servos = servos_for(m)
        else:
            self._motors = np.array([m.actuator(f"motor_{side}").id for side in ("left", "right")])
        self._torso = m.body(TORSO).id
        self._model_address = m._address

    def _drive(self, physics) -> None:
        d = physics.data.ptr
        if self._servo_driven:
            drive(self._servos, d, self.pattern(float(d.time)))
        else:
            d.ctrl[self._motors] = self.pattern(float(d.time))

    def initialize_episode(self, physics, random_state):
        self._bind(physics)
        o = self.options
        m, d = physics.model.ptr, physics.data.ptr
        self.robot = None
        self.trim = self.nominal_trim
        if o.randomize_robots:
            # composer compiles a fresh model every episode by default; if it does not, the nominal values are put
            # back first, so that no draw compounds on the last
            if self._nominal is None or self._nominal[0] != m._address:
                self._nominal = (m._address, {n: getattr(m, n).copy() for n in _RANDOMISED})
            else:
                for n, arr in self._nominal[1].items():
                    getattr(m, n)[...] = arr
            self.robot = int(random_state.randint(o.randomize_robots))
            randomize_robot(m, self.robot)
            mujoco.mj_setConst(m, d)  # the subtree masses of the new masses
            self.trim = self._trim_of(self.robot)
        tr = self.trim
        self.trim_action = np.array(tr.command.as_tuple())
        mujoco.mj_resetDataKeyframe(m, d, m.key(KEYFRAME).id)
        u = lambda scale, k=3: random_state.uniform(-scale, scale, k) if scale > 0 else np.zeros(k)  # noqa: E731
        pos = self._setpoint + u(o.start_position_m)
        ang = np.radians(u(o.start_angle_deg))
        rpy = ang + np.array([0.0, tr.body_pitch, 0.0])
        vel = u(o.start_velocity)
        if o.max_wind > 0:
            speed, heading = random_state.uniform(0.0, o.max_wind), random_state.uniform(0.0, 2 * math.pi)
            self._wind = np.array([speed * math.cos(heading), speed * math.sin(heading), 0.0])
        else:
            self._wind = np.zeros(3)
        self.orbit = None
        orb = self._orbit_of(self.robot) if (o.start_on_orbit and not self._servo_driven) else None
        if orb is not None:  # the robot's free hover motion, moved to the episode's t = 0
            from . import orbit as orbit_mod

            orbit_mod.set_state(m, d, orb)
            self._hook.initialize_episode(physics, random_state)  # (binds the aerodynamics to this model)
            orb = orbit_mod.shifted(orb, -orb.time, self._hook.aero._arena.layout)
            orbit_mod.set_state(m, d, orb)
            self._hook.aero.restore(orb.plugin[orb.wings], t_prev=orb.t_prev)
            orbit_mod.place(d, position=pos, rpy=tuple(ang), velocity=vel)
            self.orbit, self.trim = orb, orbit_mod.on_orbit(tr, orb)
            self.trim_action = np.array(orb.command.as_tuple())
            self.pattern.reset(orb.command, t0=orb.t0)
            mujoco.mj_forward(m, d)
            self._previous = self.trim_action.copy()
            return
        d.qpos[:3], d.qpos[3:7] = pos, _rpy_quat(rpy)
        # the hold runs at negative time, so that the episode (and composer's time limit) starts at t = 0
        n_hold = int(round(o.hold_beats / tr.command.frequency / m.opt.timestep))
        d.time = -n_hold * m.opt.timestep
        self.pattern.reset(tr.command, t0=d.time)
        if self._servo_driven:
            place_wings(m, d, self._servos, self.pattern(d.time))
        self._hook.initialize_episode(physics, random_state)

        def step():
            self._drive(physics)
            self._hook.before_substep(physics, random_state)
            mujoco.mj_step(m, d)

        flap_held(step, d, n_hold)
        d.time = 0.0  # (removes the round-off of the summed steps, far below the coupling's time tolerance)
        release(m, d, velocity=vel)
        self._previous = self.trim_action.copy()

    def before_step(self, physics, action, random_state):
        a = np.asarray(action, dtype=float)
        if a.shape != self._lo.shape or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be {len(self.action_names)} finite numbers ({', '.join(self.action_names)}), "
                             f"got {action!r}")
        # (the trim's settings, such as the robot's common split, stay as the trim set them: not actions)
        cmd = self.command_type.saturated(**self.trim.command.settings(), **dict(zip(self.action_names, a)))
        self._previous = np.array(cmd.as_tuple())
        self.pattern.command(cmd)

    def before_substep(self, physics, action, random_state):
        self._bind(physics)
        self._drive(physics)
        self._hook.before_substep(physics, random_state)

    # -- reward, termination -------------------------------------------------------------
    def _com(self, physics) -> np.ndarray:
        return physics.data.subtree_com[self._torso].copy()

    def _tilt(self, physics) -> float:
        z = physics.data.xmat[self._torso].reshape(3, 3)[:, 2]
        return math.degrees(math.acos(max(-1.0, min(1.0, float(z[2])))))

    def get_reward(self, physics):
        o = self.options
        e = self._com(physics) - self._setpoint
        tilt = self._tilt(physics)
        effort = float(np.sum(((self._previous - self.trim_action) / (self._hi - self._lo)) ** 2))
        return (math.exp(-float(e @ e) / o.position_scale ** 2) * math.exp(-(tilt / o.tilt_scale_deg) ** 2)
                - o.effort_weight * effort)

    def should_terminate_episode(self, physics):
        o = self.options
        c = self._com(physics)
        return bool(c[2] < o.floor_margin or self._tilt(physics) > 90.0
                    or np.any(np.abs(c - self._setpoint) > o.box_m))

    def get_discount(self, physics):
        return 0.0 if self.should_terminate_episode(physics) else 1.0


def hover_env(seed=0, *, variant: str = "robot", options: TaskOptions | None = None,
              config: AeroConfig | None = None, time_limit: float = 5.0, progress=None) -> composer.Environment:
    """A ready dm_env environment of :class:`HoverTask` with random seed ``seed``.

    The hover trim is solved on first use (full simulations, 1.4 s on this machine's 2 cores) and kept in the trim
    cache (flapsim.hover.trim_cache); the robot's first reset finds its orbit (the linear model and a 10 s settling
    flight: the flight alone took 8.1 s), kept there too.
    ``time_limit`` is the episode length, s.
    """
    from .sim import trim_for

    cfg = config or AeroConfig()
    trim = trim_for(variant, cfg, progress=progress)
    task = HoverTask(trim, variant=variant, options=options, config=cfg)
    return composer.Environment(task, time_limit=time_limit, random_state=seed, strip_singleton_obs_buffer_dim=True,
                                raise_exception_on_physics_error=True)
