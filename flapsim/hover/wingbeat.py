"""Wingbeat parameters that a flight controller commands, and a generator that applies them smoothly.

A :class:`WingbeatCommand` holds the control inputs of a two-winged flapper
(the Purdue hummingbird robot's set: purdue-biorobotics/flappy, Tu et al. 2019):

* ``amplitude`` -- collective stroke amplitude (thrust), rad;
* ``differential`` -- left minus right amplitude (roll), rad;
* ``bias`` -- mean stroke angle of both wings, the paper's +theta (rearwards)
  positive (pitch), rad;
* ``split_cycle`` -- the forward stroke of the left wing lasts ``1/2 + split``
  of the cycle, the right wing's ``1/2 - split`` (yaw), cycle fraction;
* ``frequency`` -- Hz;
* ``pitch_amplitude`` -- wing rotation either side of vertical, rad
  (90 deg minus the mid-stroke angle of attack).

:class:`ModulatedWingbeat` turns commands into joint angles, rates and
accelerations for each wing: a harmonic stroke and a harmonic pitch with the
flip centred on reversal.  A new command takes effect at the next half-beat
(stroke reversal) and blends in over half a beat with a quintic ramp, so that
angles, rates and accelerations stay continuous.  The phase is the integral
of the frequency.  Split cycle warps each wing's phase smoothly:
``tau' = tau - s (1 - cos 2 pi tau)/2``, which puts the mid-cycle reversal at
``1/2 + d`` with ``d = s (1 + cos 2 pi d)/2``, that is ``s - pi^2 s^3`` to third order.
"""

from __future__ import annotations

import dataclasses
import math
import types

__all__ = ["WingbeatCommand", "LIMITS", "ModulatedWingbeat", "update_schedule"]


def update_schedule(rate_hz: float, frequency: float, phase: float) -> tuple[int, float]:
    """When a controller of ``rate_hz`` (Hz) runs on a wingbeat of ``frequency`` (Hz), from wingbeat ``phase``:
    ``(per_beat, first)``, its whole number of updates a wingbeat and the phase (wingbeats) of its first one
    after ``phase``.  The updates sit at fixed wingbeat phases, (k + 1/2) / per_beat: at two a wingbeat
    midway between the stroke reversals at which the servo pattern's commands latch (:class:`ModulatedWingbeat`;
    the robot's voltage command takes effect when written, and its controllers update four times a wingbeat); on a step count instead (147 steps against 294.1 a beat) the
    update drifted through the latch by half a beat every 37 s, and the loop's stability with it.  Each next
    update is ``1 / per_beat`` of a wingbeat later."""
    per_beat = max(1, int(round(rate_hz / frequency)))
    return per_beat, (math.floor(phase * per_beat - 0.5) + 1.5) / per_beat

TWO_PI = 2.0 * math.pi

#: Allowed range of every command, in its unit (stroke limit 1.63 rad and split cycle 0.1: the robot's, purdue-biorobotics/flappy).
LIMITS = {
    "amplitude": (0.2, 1.55),
    "differential": (-0.5, 0.5),
    "bias": (-0.5, 0.5),
    "split_cycle": (-0.1, 0.1),
    "frequency": (10.0, 60.0),
    "pitch_amplitude": (0.2, 0.785),
}

_NO_SETTINGS = types.MappingProxyType({})


class CommandMixin:
    """What every command type shares: adding deltas through its own saturation, and its inputs in order.

    A command type is a frozen dataclass with class attributes ``LIMITS`` (input -> (low, high)), ``UNITS``,
    ``FD_STEPS``, ``TRIM_STEPS``, ``TRIM_MAX_STEP`` and a ``saturated(**values)`` constructor; optionally
    ``SETTINGS`` (name -> (low, high)): fields that are not control inputs (the trim sets them and the
    controllers carry them through :meth:`changed`), checked like the inputs."""

    def _check_limits(self, what: str) -> None:
        """Raise ValueError naming the first input outside its range (``what``: "wingbeat", "voltage command")."""
        for limits in (type(self).LIMITS, getattr(type(self), "SETTINGS", _NO_SETTINGS)):
            for name, (lo, hi) in limits.items():
                v = getattr(self, name)
                if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                    raise ValueError(f"{what} {name} must lie in [{lo}, {hi}], got {v!r}")

    def values(self) -> dict:
        """The inputs by name (what ``dataclasses.asdict`` gives, without its deep copy: a controller's output
        stage builds one a controller update)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def changed(self, **deltas):
        """This command with ``deltas`` added to its inputs, saturated (a controller's output stage)."""
        vals = self.values()
        for name, d in deltas.items():
            vals[name] = vals[name] + float(d)
        return type(self).saturated(**vals)

    def input_range(self, name: str) -> tuple[float, float]:
        """The range of input ``name`` with this command's settings (``LIMITS``, unless a setting narrows it)."""
        return type(self).LIMITS[name]

    def settings(self) -> dict:
        """The trim settings by name (``SETTINGS``: not control inputs; none for the wingbeat command)."""
        return {n: getattr(self, n) for n in getattr(type(self), "SETTINGS", _NO_SETTINGS)}

    def as_tuple(self) -> tuple:
        return tuple(getattr(self, n) for n in type(self).LIMITS)


@dataclasses.dataclass(frozen=True)
class WingbeatCommand(CommandMixin):
    """The control inputs; see the module docstring.  Every value is checked against :data:`LIMITS`."""

    amplitude: float = 1.2
    differential: float = 0.0
    bias: float = 0.0
    split_cycle: float = 0.0
    frequency: float = 34.0
    pitch_amplitude: float = 0.7

    # what the trim, the linear models and the controllers ask of a command type (as of VoltageCommand)
    LIMITS = LIMITS
    UNITS = ("rad", "rad", "rad", "cycle", "Hz", "rad")
    #: Central finite-difference steps of the linear model, in the units above.
    FD_STEPS = (0.02, 0.04, 0.02, 0.02, 0.5, 0.02)
    #: One-sided steps of the trim's control derivatives; the largest trim Newton step (rad).
    TRIM_STEPS = {"amplitude": 0.02, "differential": 0.04, "bias": 0.02, "split_cycle": 0.02}
    TRIM_MAX_STEP = 0.2

    def __post_init__(self) -> None:
        self._check_limits("wingbeat")
        if self.amplitude + abs(self.differential) / 2 + abs(self.bias) > 1.63:
            raise ValueError("wingbeat amplitude + |differential|/2 + |bias| exceeds the stroke limit 1.63 rad")

    @staticmethod
    def saturated(**values) -> "WingbeatCommand":
        """A command from ``values`` (missing ones at their defaults), each saturated at its limits,
        with the amplitude reduced if the stroke would pass its 1.63 rad joint limit."""
        unknown = set(values) - set(LIMITS)
        if unknown:
            raise ValueError(f"unknown wingbeat input(s) {sorted(unknown)}; known: {list(LIMITS)}")
        vals = {**_WINGBEAT_DEFAULTS, **values}
        vals = {n: min(max(float(vals[n]), lo), hi) for n, (lo, hi) in LIMITS.items()}
        excess = vals["amplitude"] + abs(vals["differential"]) / 2 + abs(vals["bias"]) - 1.63
        if excess > 0:
            vals["amplitude"] -= excess + 1e-9
        return WingbeatCommand(**vals)



def _ramp(p: float):
    if p <= 0.0:
        return 0.0, 0.0, 0.0
    if p >= 1.0:
        return 1.0, 0.0, 0.0
    return p**3 * (10 - 15 * p + 6 * p * p), 30 * p * p * (1 - p) ** 2, 60 * p * (1 - p) * (1 - 2 * p)


class ModulatedWingbeat:
    """Joint targets for both wings from a stream of :class:`WingbeatCommand`.

    Call :meth:`command` whenever the controller has a new command, and
    :meth:`__call__` with the simulation time at every step (times must not
    go back, except through :meth:`reset`).
    """

    def __init__(self, command: WingbeatCommand, *, t0: float = 0.0):
        self.reset(command, t0=t0)

    def reset(self, command: WingbeatCommand, *, t0: float = 0.0) -> None:
        self._from = command.as_tuple()
        self._to = command.as_tuple()
        self._latest = command.as_tuple()
        self._blend_start = -1.0  # phase (cycles) where the current blend began
        self._phase = 0.0
        self._t = t0
        self._next_half = 0.5

    def command(self, cmd: WingbeatCommand) -> None:
        """The command to apply from the next stroke reversal on."""
        self._latest = cmd.as_tuple()

    def _params(self, phase: float):
        """Blended parameters and their derivatives with respect to phase (per cycle)."""
        h, hd, hdd = _ramp((phase - self._blend_start) / 0.5) if self._blend_start >= 0 else (1.0, 0.0, 0.0)
        a, b = self._from, self._to
        p = tuple(x + (y - x) * h for x, y in zip(a, b))
        dp = tuple((y - x) * hd * 2.0 for x, y in zip(a, b))
        ddp = tuple((y - x) * hdd * 4.0 for x, y in zip(a, b))
        return p, dp, ddp

    def __call__(self, t: float) -> dict:
        """``{"left"|"right": {"theta"|"psi"|"beta": (angle, rate, acc)}}`` at time ``t`` (paper angles)."""
        p, _, _ = self._params(self._phase)
        f_now = p[4]
        self._phase += (t - self._t) * f_now
        self._t = t
        if self._phase >= self._next_half:  # a stroke reversal: latch the latest command
            cur, _, _ = self._params(self._phase)
            self._from, self._to = cur, self._latest
            self._blend_start = self._next_half
            self._next_half += 0.5
        phase = self._phase
        (A, dA, bias, split, f, pa), (dA_p, ddA_p, dbias_p, dsplit_p, df_p, dpa_p), (A_pp, dd_p, bias_pp, s_pp, f_pp, pa_pp) = \
            self._params(phase)
        out = {}
        for side, sgn in (("left", 1.0), ("right", -1.0)):
            amp = A + sgn * dA / 2
            amp_p = dA_p + sgn * ddA_p / 2  # d/dphase
            amp_pp = A_pp + sgn * dd_p / 2
            s, s_p, s_2 = sgn * split, sgn * dsplit_p, sgn * s_pp
            # warped phase and its derivatives with respect to phase
            c2, s2 = math.cos(TWO_PI * phase), math.sin(TWO_PI * phase)
            w = phase - s * (1 - c2) / 2
            w_p = 1 - s * math.pi * s2 - s_p * (1 - c2) / 2
            w_pp = -s * TWO_PI * math.pi * c2 - TWO_PI * s_p * s2 - s_2 * (1 - c2) / 2
            # stroke: mean + amplitude cos(2 pi w)  (rear reversal at w = 0)
            cw, sw = math.cos(TWO_PI * w), math.sin(TWO_PI * w)
            g, g_p, g_pp = cw, -TWO_PI * sw * w_p, -(TWO_PI * w_p) ** 2 * cw - TWO_PI * sw * w_pp
            th = bias + amp * g
            th_p = dbias_p + amp_p * g + amp * g_p
            th_pp = bias_pp + amp_pp * g + 2 * amp_p * g_p + amp * g_pp
            # pitch: vertical at reversal, pi/2 - pa at mid forward stroke
            be = math.pi / 2 - pa * sw
            be_p = -dpa_p * sw - pa * TWO_PI * cw * w_p
            be_pp = (-pa_pp * sw - 2 * dpa_p * TWO_PI * cw * w_p
                     + pa * (TWO_PI * w_p) ** 2 * sw - pa * TWO_PI * cw * w_pp)
            # d/dt = f d/dphase (the frequency's own rate of change is neglected: it blends over half a beat)
            out[side] = {
                "theta": (th, th_p * f, th_pp * f * f),
                "psi": (0.0, 0.0, 0.0),
                "beta": (be, be_p * f, be_pp * f * f),
            }
        return out

    @property
    def phase(self) -> float:
        """Wingbeats since the start (cycles)."""
        return self._phase


#: The default command's inputs by name (the inputs ``saturated`` is not given).
_WINGBEAT_DEFAULTS = types.MappingProxyType(WingbeatCommand().values())  # read-only: shared by every call
