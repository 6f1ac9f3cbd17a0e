"""The robot's drive input: a voltage waveform per motor, as the Purdue hummingbird robot's controller sends it.

The waveform is that of Flappy's ``generate_control_signal`` (purdue-biorobotics/flappy,
``flappy/envs/fwmav/fwmav_sim_env.py``): each motor gets a cosine at the wingbeat frequency f, whose
half-cycles are stretched by the split cycle, on a bias voltage,

    u(t) = V cos(pi f t' / sigma) + V_0                          for t' < sigma T,
    u(t) = V cos((2 pi f t' - 2 pi) / (2 (1 - sigma))) + V_0     for sigma T <= t' < T,

with t' = t mod T, T = 1/f, sigma = 1/2 -/+ split for the left/right motor, V = amplitude +/- differential
for the left/right motor, and u clipped to the supply voltage (18 V).  The stroke amplitude and the wing
pitch are not commanded: they come out of the motor, spring and wing dynamics.

One setting goes beyond Flappy's waveform: a split cycle common to both motors, ``common_split`` c, so that
sigma = 1/2 + c -/+ split, each motor's sigma kept within Flappy's 0.35-0.65 (:data:`SIGMA_RANGE`, what its
+-0.15 split range gives).  It moves the stroke-averaged force fore and aft (on the nominal robot, body held
at its trim, c = +0.05 moves it by +0.062 of the weight along world +x; README, "Hover"), which turns
the body's hover pitch: the robot's trim sets it, once per robot, so that a robot whose pitch stops tilt its
hover flies level (:func:`flapsim.hover.orbit.level`).  It is a trim setting, not a control input: the
controllers and the dm_env action leave it where the trim put it.
"""

from __future__ import annotations

import dataclasses
import types

from ..kinematics import SIGMA_HI, SIGMA_LO, motor_sigma, motor_voltage
from .wingbeat import CommandMixin

__all__ = ["VoltageCommand", "VOLTAGE_LIMITS", "SETTING_LIMITS", "SIGMA_RANGE", "SUPPLY_V", "FREQUENCY_HZ",
           "CONTROL_RATE_HZ", "waveform", "split_range", "VoltageDrive"]

#: The motors' supply limit, V (Flappy clips each motor's voltage to +-18 V).
SUPPLY_V = 18.0
#: The drive frequency, Hz: the robot's resonance (config entry 0, ``frequency``).
FREQUENCY_HZ = 34.0
#: The robot's controllers' update rate, Hz: four times a wingbeat (its voltage command takes effect when it is
#: written; at twice a wingbeat the cascaded controller's attitude loop lost its margin on randomised robots, and
#: the LQR passed fewer of them: README, "Hover").
CONTROL_RATE_HZ = 4 * FREQUENCY_HZ
#: Range of each input, in its unit: Flappy's action bounds (flappy/envs/fwmav/fwmav_sim_env.py).
VOLTAGE_LIMITS = {
    "amplitude": (0.0, 18.0),  # V
    "differential": (-3.0, 3.0),  # V, left minus right half-difference (roll)
    "bias": (-3.5, 3.5),  # V, mean voltage (pitch)
    "split_cycle": (-0.15, 0.15),  # cycle fraction (yaw)
}
#: Range of each trim setting (held through a flight; not a control input), in its unit.
SETTING_LIMITS = {
    "common_split": (-0.15, 0.15),  # cycle fraction, both motors' first half-cycle lengthened (fore-aft force)
}
#: Each motor's first half-cycle, as a fraction of the cycle, stays within this (Flappy's split range +-0.15).
SIGMA_RANGE = (SIGMA_LO, SIGMA_HI)


@dataclasses.dataclass(frozen=True)
class VoltageCommand(CommandMixin):
    """The robot's four control inputs (see :data:`VOLTAGE_LIMITS` for ranges and units) and its trim setting
    ``common_split`` (cycle fraction, :data:`SETTING_LIMITS`; see the module docstring)."""

    amplitude: float = 10.0
    differential: float = 0.0
    bias: float = 0.0
    split_cycle: float = 0.0
    common_split: float = 0.0

    def __post_init__(self) -> None:
        self._check_limits("voltage command")

    @staticmethod
    def saturated(**values) -> "VoltageCommand":
        """A command from ``values`` (missing ones at their defaults), each saturated at its limits."""
        unknown = set(values) - set(_ALL_LIMITS)
        if unknown:
            raise ValueError(f"unknown voltage input(s) or setting(s) {sorted(unknown)}; known: {list(_ALL_LIMITS)}")
        vals = {**_VOLTAGE_DEFAULTS, **values}
        vals = {n: min(max(float(vals[n]), lo), hi) for n, (lo, hi) in _ALL_LIMITS.items()}
        lo, hi = split_range(vals["common_split"])
        vals["split_cycle"] = min(max(vals["split_cycle"], lo), hi)
        return VoltageCommand(**vals)

    def input_range(self, name: str) -> tuple[float, float]:
        """The range the waveform gives input ``name`` with this command's settings: :data:`VOLTAGE_LIMITS`, the
        split cycle's narrowed by the common split (:func:`split_range`)."""
        return split_range(self.common_split) if name == "split_cycle" else VOLTAGE_LIMITS[name]

    LIMITS = VOLTAGE_LIMITS
    SETTINGS = SETTING_LIMITS
    UNITS = ("V", "V", "V", "cycle")
    #: Central finite-difference steps of the linear model, in the units above.
    FD_STEPS = (0.2, 0.2, 0.2, 0.01)
    #: Input steps of the trim's finite differences (the voltage analogue of the wingbeat command's).
    TRIM_STEPS = {"amplitude": 0.2, "differential": 0.2, "bias": 0.2, "split_cycle": 0.01}
    #: Largest trim Newton step in amplitude and bias, V.
    TRIM_MAX_STEP = 2.0

    @property
    def frequency(self) -> float:
        """The drive frequency, Hz (fixed: the robot's resonance)."""
        return FREQUENCY_HZ



_ALL_LIMITS = types.MappingProxyType({**VOLTAGE_LIMITS, **SETTING_LIMITS})
#: The default command's inputs by name (the inputs ``saturated`` is not given).
_VOLTAGE_DEFAULTS = types.MappingProxyType(VoltageCommand().values())  # read-only: shared by every call


def split_range(common_split: float) -> tuple[float, float]:
    """The split cycle's range (cycle fraction) over which both motors' first half-cycles, 1/2 + common_split -/+
    split, stay within :data:`SIGMA_RANGE`: +-(0.15 - |common_split|).  Beyond it one motor's half-cycle is held
    at its end, and the split's yaw authority halves; the output stage (:meth:`VoltageCommand.saturated`, so
    ``changed``) and the cascaded allocation saturate it here."""
    half = VOLTAGE_LIMITS["split_cycle"][1] - abs(float(common_split))  # (SIGMA_RANGE is 1/2 +- 0.15)
    return -max(half, 0.0), max(half, 0.0)


def waveform(cmd: VoltageCommand, t: float, frequency: float = FREQUENCY_HZ) -> tuple[float, float]:
    """(left, right) motor voltages, V, at time ``t`` (s) for ``cmd``, each within the supply limit."""
    tp = t % (1.0 / frequency)
    c, s = cmd.common_split, cmd.split_cycle
    return (motor_voltage(cmd.amplitude + cmd.differential, motor_sigma(c - s), cmd.bias, frequency, tp, SUPPLY_V),
            motor_voltage(cmd.amplitude - cmd.differential, motor_sigma(c + s), cmd.bias, frequency, tp, SUPPLY_V))


class VoltageDrive:
    """The motors' voltages from a stream of :class:`VoltageCommand`, as Flappy applies them.

    :meth:`command` sets the command used from the next call on (the robot's controller updates the
    waveform's parameters directly); :meth:`__call__` gives (left, right) volts at time ``t``; ``phase``
    counts wingbeats since :meth:`reset` (its time origin is the waveform's peak, a stroke reversal).
    """

    def __init__(self, command: VoltageCommand, *, t0: float = 0.0, frequency: float = FREQUENCY_HZ):
        self.frequency = float(frequency)
        self.reset(command, t0=t0)

    #: Called with each new command (the native engine mirrors it into the simulation's state).
    on_command = None

    def reset(self, command: VoltageCommand, *, t0: float = 0.0) -> None:
        self._cmd = command
        self._t0 = float(t0)
        self._t = float(t0)

    def command(self, cmd: VoltageCommand) -> None:
        self._cmd = cmd
        if self.on_command is not None:
            self.on_command(cmd)

    @property
    def t0(self) -> float:
        """The waveform's time origin, s."""
        return self._t0

    def clock(self, t: float) -> None:
        """Move the phase to time ``t`` without computing voltages (the native step applies them)."""
        self._t = float(t)

    def __call__(self, t: float) -> tuple[float, float]:
        self._t = float(t)
        return waveform(self._cmd, t - self._t0, self.frequency)

    @property
    def phase(self) -> float:
        """Wingbeats since the start (cycles)."""
        return (self._t - self._t0) * self.frequency
