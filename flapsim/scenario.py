"""Hover scenario files (TOML), validated against a schema: unknown keys and bad values are rejected.

A scenario file (``scenarios/*.toml``); every key is optional, units in the names::

    name = "push"
    description = "a 0.3 m/s lateral kick mid-flight"
    variant = "robot"             # the robot as built (default); or the idealised "actuated", "passive"
    seconds = 3.0                 # simulated time, s
    seed = 0                      # sensor noise
    open_loop = false             # true: the start command without feedback (the robot: its orbit's; else the trim's)
    open_loop_after_s = 0.0       # with open_loop: fly under the controller this long, then freeze its command
    rrd_every = 10                # with --rrd: log every N-th step
    hold_beats = 6                # idealised variants: wingbeats flapped with the body held before t = 0 (the
                                  # wake fills); the robot starts on its orbit (flapsim.hover.orbit) instead
    randomize_vehicle = false     # the robot only: draw this vehicle from the build-to-build spread, by seed
    level_trim = true             # the robot only: level its hover pitch with the waveform's common split
                                  # (flapsim.hover.orbit.level); false: common split 0, Flappy's waveform as is
    controller_kind = "auto"      # "cascaded"; "lqr": LQR on the linear model from full simulations; "auto"
                                  # (default): lqr on the robot behind its own sensors (both hold 9 of 10
                                  # randomised robots as written over 6 s; the LQR holds them closer, gusts
                                  # within 3.4-4.6 cm against 5.7-8.9), cascaded otherwise

    [start]
    position_m = [0.0, 0.0, 0.3]
    rpy_deg = [0.0, 0.0, 0.0]     # roll, pitch, yaw
    velocity_m_s = [0.0, 0.0, 0.0]

    [setpoint]
    position_m = [0.0, 0.0, 0.3]
    yaw_deg = 0.0

    [controller]                  # HoverGains: loop natural frequencies (Hz) and damping ratios
    rate_hz = 136.0               # Hz (the robot's default, four updates a wingbeat; 68.0 on the idealised variants)
    attitude_hz = 5.0
    integral_band_m = 0.10        # m: each axis's position error is integrated only while under this (the
                                  # robot's default; 0.04 on the idealised variants)

    [lqr]                         # LQRWeights (Bryson's rule): acceptable deviations, SI units
    rate_hz = 136.0               # Hz (the robot's default; 68.0 on the idealised variants)
    position_m = 0.03
    velocity_m_s = 0.1
    angle_rad = 0.1
    rate_rad_s = 1.0              # body rates, rad/s (the robot's default; 2.0 on the idealised variants)
    yaw_rad = 0.2
    integral_m_s = 0.01           # integral of the position error (LQI), m s
    integral_yaw_rad_s = 0.1      # integral of the yaw error, rad s
    input_fraction = 0.05         # of each wingbeat input's range
    error_limit_m = 0.05          # position error clipped to this per axis
    yaw_error_limit_rad = 1.0     # yaw error clipped to this (a vehicle that cannot hold yaw turns, holding place)
    integral_limit_m_s = 0.06     # the error's integral held within this (anti-windup), m s
    integral_yaw_limit_rad_s = 1.0  # the yaw error's integral held within this, rad s
    reference_hz = 0.6            # setpoint changes through a reference model (0: none)
    delay_steps = 1               # control periods of lag modelled in the design

    [sensors]
    kind = "auto"                 # "robot": Flappy's (mocap 200 Hz, 30 ms late; IMU 1 kHz, gyro bias, with a
                                  # delay-compensating attitude estimator); "ideal"; "auto" (default): the
                                  # robot's on the robot, ideal on the idealised variants;
                                  # the four below add to "ideal" only
    position_noise_m = 0.0
    attitude_noise_rad = 0.0
    gyro_noise_rad_s = 0.0
    delay_s = 0.0

    [wind]
    steady_m_s = [0.0, 0.0, 0.0]
    gust_m_s = [0.0, 0.0, 0.0]    # added during [gust_start_s, gust_start_s + gust_duration_s], smooth edges
    gust_start_s = 0.0            # scenario time, s (from the start: after the held beats, or the orbit start)
    gust_duration_s = 0.0

    [aero]
    kutta_fraction = 1.0
    components = ["quasi_steady", "polhamus", "wagner", "kussner", "added_mass_dirichlet", "added_mass_kutta"]

    [metrics]
    settle_after_s = 1.0          # the figures are over t >= this
    settle_band_m = 0.05          # settle_s: the last time the error was outside this band

    [[events]]                    # in time order
    t = 1.0
    kind = "push"                 # velocity_m_s added to the body
    velocity_m_s = [0.3, 0.0, 0.0]
    [[events]]
    t = 0.5
    kind = "setpoint"             # a new setpoint position_m
    position_m = [0.1, 0.0, 0.3]

Files are data: they are parsed with ``tomllib`` and never executed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np

from .aero import COMPONENT_NAMES, AeroConfig, Components
from .hover.control import HoverGains
from .hover.linear import LQRWeights
from .paths import SCENARIOS_DIR

__all__ = ["Scenario", "ScenarioError", "load", "SCENARIOS"]


class ScenarioError(ValueError):
    """A scenario file is not valid."""


def _vec3(where, v, lo=-math.inf, hi=math.inf):
    if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        for x in v)):
        raise ScenarioError(f"{where} must be a list of three numbers, got {v!r}")
    if not all(math.isfinite(x) and lo <= x <= hi for x in v):
        raise ScenarioError(f"{where} values must lie in [{lo}, {hi}], got {v!r}")
    return [float(x) for x in v]


def _num(where, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not (lo <= v <= hi):
        raise ScenarioError(f"{where} must be a number in [{lo}, {hi}], got {v!r}")
    return float(v)


def _int(where, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, int) or not (lo <= v <= hi):
        raise ScenarioError(f"{where} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def _keys(where, table, allowed):
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


_GAIN_RANGES = {f.name: (0.0, 1000.0) for f in dataclasses.fields(HoverGains)}
_GAIN_RANGES.update(rate_hz=(1.0, 1000.0), max_tilt_deg=(1.0, 60.0), max_vertical_accel=(0.1, 50.0), integral_band_m=(0.0, 10.0), reference_hz=(0.0, 100.0), position_damping=(0.0, 5.0),
                    altitude_damping=(0.0, 5.0), attitude_damping=(0.0, 5.0), yaw_damping=(0.0, 5.0))


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated hover scenario (see the module docstring for every field and unit)."""

    name: str = "hover"
    description: str = ""
    variant: str = "robot"
    seconds: float = 6.0
    seed: int = 0
    open_loop: bool = False
    open_loop_after_s: float = 0.0
    rrd_every: int = 10
    hold_beats: int = 6
    start_position: tuple = (0.0, 0.0, 0.3)
    start_rpy_deg: tuple = (0.0, 0.0, 0.0)
    start_velocity: tuple = (0.0, 0.0, 0.0)
    setpoint_position: tuple = (0.0, 0.0, 0.3)
    setpoint_yaw_deg: float = 0.0
    gains: dict = dataclasses.field(default_factory=dict)
    controller_kind: str = "auto"
    lqr: dict = dataclasses.field(default_factory=dict)
    sensors: str = "auto"
    randomize_vehicle: bool = False
    level_trim: bool = True
    position_noise_m: float = 0.0
    attitude_noise_rad: float = 0.0
    gyro_noise_rad_s: float = 0.0
    delay_s: float = 0.0
    wind_steady: tuple = (0.0, 0.0, 0.0)
    wind_gust: tuple = (0.0, 0.0, 0.0)
    gust_start_s: float = 0.0
    gust_duration_s: float = 0.0
    kutta_fraction: float = 1.0
    components: tuple = COMPONENT_NAMES
    settle_after_s: float = 1.0
    settle_band_m: float = 0.05
    events: tuple = ()

    @property
    def controller(self) -> str:
        """The controller that flies: ``controller_kind``, with "auto" resolved (lqr on the robot behind its own
        sensors, cascaded otherwise).  On the robot, each randomised robot on its levelled orbit, both
        controllers pass the acceptance as written on 9 of 10 over 6 s and over 30 s; the LQR holds them closer
        (hover RMS 0.40-0.51 cm against 0.49-1.09 cm, gusts within 3.4-4.6 cm against 5.7-8.9 cm), the cascaded
        controller rocking them a little less (1.8-2.7 deg against 1.9-2.8) (README, "Hover")."""
        if self.controller_kind != "auto":
            return self.controller_kind
        return "lqr" if self.variant == "robot" and self.sensor_kind == "robot" else "cascaded"

    @property
    def sensor_kind(self) -> str:
        """``sensors`` with "auto" resolved: the robot's sensors on the robot, ideal ones on the idealised
        variants."""
        if self.sensors != "auto":
            return self.sensors
        return "robot" if self.variant == "robot" else "ideal"

    def aero_config(self) -> AeroConfig:
        return AeroConfig(components=Components.only(*self.components), kutta_fraction=self.kutta_fraction)

    def wind_function(self):
        """The scenario's wind: None (still air), a steady (3,) array, m/s, or a :class:`WindProfile`."""
        steady = np.array(self.wind_steady)
        gust = np.array(self.wind_gust)
        if not np.any(gust) or self.gust_duration_s <= 0:
            return steady if np.any(steady) else None
        return WindProfile(tuple(steady), tuple(gust), self.gust_start_s, self.gust_duration_s)

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


_TOP = {"name", "description", "variant", "seconds", "seed", "open_loop", "open_loop_after_s", "rrd_every", "hold_beats",
        "randomize_vehicle", "level_trim", "start", "setpoint",
        "controller", "controller_kind", "lqr", "sensors", "wind", "aero", "metrics", "events"}
CONTROLLER_KINDS = ("auto", "cascaded", "lqr")
_LQR_RANGES = {f.name: (1e-6, 1000.0) for f in dataclasses.fields(LQRWeights) if f.name != "delay_steps"}
_LQR_RANGES.update(rate_hz=(1.0, 1000.0), input_fraction=(1e-4, 10.0), reference_hz=(0.0, 100.0))


@dataclasses.dataclass(frozen=True)
class WindProfile:
    """A steady wind plus one gust with smooth edges, as a function of simulation time.

    ``steady`` and ``gust`` are world-frame velocities, m/s; the gust acts over [``start``, ``start`` +
    ``duration``] s, ramping in and out over ``min(0.1 s, duration / 4)`` on a half cosine.  A scenario's
    profile (:meth:`Scenario.wind_function`) has its ``start`` in scenario time; the runner shifts it to
    simulation time (by the held beats, or the orbit start's time).  The native
    step evaluates the same formula (flapsim.coupling.native), so both engines fly the same gust.
    """

    steady: tuple = (0.0, 0.0, 0.0)
    gust: tuple = (0.0, 0.0, 0.0)
    start: float = 0.0
    duration: float = 0.0

    def __call__(self, t: float) -> np.ndarray:
        from .kinematics import gust_ramp

        up = gust_ramp(float(t), float(self.start), float(self.duration))
        steady = np.asarray(self.steady, dtype=float)
        return steady if up == 0.0 else steady + np.asarray(self.gust, dtype=float) * up


def from_dict(data: dict, *, source: str = "scenario") -> Scenario:
    """Validate a parsed scenario table (see the module docstring)."""
    _keys(source, data, _TOP)
    kw: dict = {}
    if "name" in data:
        if not isinstance(data["name"], str) or not data["name"]:
            raise ScenarioError(f"{source}: name must be a non-empty string")
        kw["name"] = data["name"]
    if "description" in data:
        kw["description"] = str(data["description"])
    if "variant" in data:
        if data["variant"] not in ("robot", "actuated", "passive"):
            raise ScenarioError(f"{source}: variant must be 'robot', 'actuated' or 'passive', got {data['variant']!r}")
        kw["variant"] = data["variant"]
    if "seconds" in data:
        kw["seconds"] = _num(f"{source}: seconds", data["seconds"], 0.01, 600.0)
    if "seed" in data:
        kw["seed"] = _int(f"{source}: seed", data["seed"], 0, 2**32 - 1)
    if "randomize_vehicle" in data:
        if not isinstance(data["randomize_vehicle"], bool):
            raise ScenarioError(f"{source}: randomize_vehicle must be true or false, got {data['randomize_vehicle']!r}")
        if data["randomize_vehicle"] and kw.get("variant", "robot") != "robot":
            raise ScenarioError(f"{source}: randomize_vehicle draws robots; variant {kw['variant']!r} has no spread")
        kw["randomize_vehicle"] = data["randomize_vehicle"]
    if "level_trim" in data:
        if not isinstance(data["level_trim"], bool):
            raise ScenarioError(f"{source}: level_trim must be true or false, got {data['level_trim']!r}")
        if kw.get("variant", "robot") != "robot":
            raise ScenarioError(f"{source}: level_trim levels the robot's orbit; variant {kw['variant']!r} has no "
                                "common split (it starts from the held body)")
        kw["level_trim"] = data["level_trim"]
    if "open_loop" in data:
        if not isinstance(data["open_loop"], bool):
            raise ScenarioError(f"{source}: open_loop must be true or false")
        kw["open_loop"] = data["open_loop"]
    if "open_loop_after_s" in data:
        kw["open_loop_after_s"] = _num(f"{source}: open_loop_after_s", data["open_loop_after_s"], 0.0, 600.0)
    if "rrd_every" in data:
        kw["rrd_every"] = _int(f"{source}: rrd_every", data["rrd_every"], 1, 100000)
    if "hold_beats" in data:
        kw["hold_beats"] = _int(f"{source}: hold_beats", data["hold_beats"], 0, 100)
    st = data.get("start", {})
    _keys(f"{source}: [start]", st, {"position_m", "rpy_deg", "velocity_m_s"})
    if "position_m" in st:
        kw["start_position"] = tuple(_vec3(f"{source}: start.position_m", st["position_m"], -100, 100))
    if "rpy_deg" in st:
        kw["start_rpy_deg"] = tuple(_vec3(f"{source}: start.rpy_deg", st["rpy_deg"], -90, 90))
    if "velocity_m_s" in st:
        kw["start_velocity"] = tuple(_vec3(f"{source}: start.velocity_m_s", st["velocity_m_s"], -10, 10))
    sp = data.get("setpoint", {})
    _keys(f"{source}: [setpoint]", sp, {"position_m", "yaw_deg"})
    if "position_m" in sp:
        kw["setpoint_position"] = tuple(_vec3(f"{source}: setpoint.position_m", sp["position_m"], -100, 100))
    if "yaw_deg" in sp:
        kw["setpoint_yaw_deg"] = _num(f"{source}: setpoint.yaw_deg", sp["yaw_deg"], -180, 180)
    gains = data.get("controller", {})
    _keys(f"{source}: [controller]", gains, set(_GAIN_RANGES))
    kw["gains"] = {k: _num(f"{source}: controller.{k}", v, *_GAIN_RANGES[k]) for k, v in gains.items()}
    if "controller_kind" in data:
        if data["controller_kind"] not in CONTROLLER_KINDS:
            raise ScenarioError(f"{source}: controller_kind must be one of {list(CONTROLLER_KINDS)}, "
                                f"got {data['controller_kind']!r}")
        kw["controller_kind"] = data["controller_kind"]
    lq = data.get("lqr", {})
    _keys(f"{source}: [lqr]", lq, set(_LQR_RANGES) | {"delay_steps"})
    kw["lqr"] = {k: (_int(f"{source}: lqr.{k}", v, 0, 20) if k == "delay_steps" else _num(f"{source}: lqr.{k}", v,
                                                                                            *_LQR_RANGES[k]))
                 for k, v in lq.items()}
    se = data.get("sensors", {})
    _keys(f"{source}: [sensors]", se, {"kind", "position_noise_m", "attitude_noise_rad", "gyro_noise_rad_s", "delay_s"})
    if "kind" in se:
        if se["kind"] not in ("auto", "robot", "ideal"):
            raise ScenarioError(f"{source}: sensors.kind must be 'auto', 'robot' or 'ideal', got {se['kind']!r}")
        kw["sensors"] = se["kind"]
    for k, hi in (("position_noise_m", 1.0), ("attitude_noise_rad", 1.0), ("gyro_noise_rad_s", 100.0), ("delay_s", 1.0)):
        if k in se:
            kw[k] = _num(f"{source}: sensors.{k}", se[k], 0.0, hi)
    wi = data.get("wind", {})
    _keys(f"{source}: [wind]", wi, {"steady_m_s", "gust_m_s", "gust_start_s", "gust_duration_s"})
    if "steady_m_s" in wi:
        kw["wind_steady"] = tuple(_vec3(f"{source}: wind.steady_m_s", wi["steady_m_s"], -20, 20))
    if "gust_m_s" in wi:
        kw["wind_gust"] = tuple(_vec3(f"{source}: wind.gust_m_s", wi["gust_m_s"], -20, 20))
    for k in ("gust_start_s", "gust_duration_s"):
        if k in wi:
            kw[k] = _num(f"{source}: wind.{k}", wi[k], 0.0, 600.0)
    ae = data.get("aero", {})
    _keys(f"{source}: [aero]", ae, {"kutta_fraction", "components"})
    if "kutta_fraction" in ae:
        kw["kutta_fraction"] = _num(f"{source}: aero.kutta_fraction", ae["kutta_fraction"], 0.0, 1.0)
    if "components" in ae:
        comps = ae["components"]
        if not isinstance(comps, list) or not all(isinstance(c, str) for c in comps):
            raise ScenarioError(f"{source}: aero.components must be a list of names")
        bad = sorted(set(comps) - set(COMPONENT_NAMES))
        if bad:
            raise ScenarioError(f"{source}: aero.components: unknown {bad}; known: {list(COMPONENT_NAMES)}")
        if "quasi_steady" not in comps and "polhamus" not in comps:
            raise ScenarioError(f"{source}: aero.components {comps}: no component that produces lift (quasi_steady or "
                                f"polhamus); the vehicle cannot be trimmed for hover")
        kw["components"] = tuple(comps)
    me = data.get("metrics", {})
    _keys(f"{source}: [metrics]", me, {"settle_after_s", "settle_band_m"})
    if "settle_after_s" in me:
        kw["settle_after_s"] = _num(f"{source}: metrics.settle_after_s", me["settle_after_s"], 0.0, 600.0)
    if "settle_band_m" in me:
        kw["settle_band_m"] = _num(f"{source}: metrics.settle_band_m", me["settle_band_m"], 1e-4, 10.0)
    events = data.get("events", [])
    if not isinstance(events, list):
        raise ScenarioError(f"{source}: events must be an array of tables ([[events]])")
    out = []
    for i, ev in enumerate(events):
        where = f"{source}: events[{i}]"
        if not isinstance(ev, dict):
            raise ScenarioError(f"{where} must be a table")
        kind = ev.get("kind")
        if kind == "push":
            _keys(where, ev, {"t", "kind", "velocity_m_s"})
            out.append({"t": _num(f"{where}.t", ev.get("t"), 0.0, 600.0), "kind": "push",
                        "velocity": np.array(_vec3(f"{where}.velocity_m_s", ev.get("velocity_m_s"), -10, 10))})
        elif kind == "setpoint":
            _keys(where, ev, {"t", "kind", "position_m"})
            out.append({"t": _num(f"{where}.t", ev.get("t"), 0.0, 600.0), "kind": "setpoint",
                        "position": _vec3(f"{where}.position_m", ev.get("position_m"), -100, 100)})
        else:
            raise ScenarioError(f"{where}.kind must be 'push' or 'setpoint', got {kind!r}")
    kw["events"] = tuple(out)
    try:
        HoverGains(**kw["gains"])
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{source}: [controller]: {exc}") from None
    return Scenario(**kw)


def load(name_or_path: str | Path) -> Scenario:
    """A scenario by name (``hover``, ``step``, ...: ``scenarios/<name>.toml``) or by path."""
    p = Path(name_or_path)
    # a bare name (no suffix, no folder) is a built-in scenario, even if a file or folder of that name
    # happens to lie in the working directory; give a path (./hover.toml) for a file of your own
    if not p.suffix and len(p.parts) == 1:
        p = SCENARIOS_DIR / f"{name_or_path}.toml"
    if not p.is_file():
        known = ", ".join(sorted(x.stem for x in SCENARIOS_DIR.glob("*.toml")))
        what = "is a folder, not a scenario file" if p.is_dir() else "does not exist"
        raise ScenarioError(f"no scenario file {p}: it {what} (built-in scenarios: {known})")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot be read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: not a UTF-8 text file (byte {exc.start}); scenario files are TOML") from None
    if "\x00" in text:
        raise ScenarioError(f"{p}: a binary file (it holds NUL bytes); scenario files are TOML")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    return from_dict(data, source=str(p))


SCENARIOS = ("hover", "step", "tilt", "push", "gust", "open_loop", "hover_passive")
