"""The robot's drive input: a voltage waveform per motor, as the Purdue hummingbird robot's controller sends it.

The waveform is that of Flappy's ``generate_control_signal`` (purdue-biorobotics/flappy,
``flappy/envs/fwmav/fwmav_sim_env.py``): each motor gets a cosine at the wingbeat frequency f, whose
half-cycles are stretched by the split cycle, on a bias voltage,

    u(t) = V cos(pi f t' / sigma) + V_0                          for t' < sigma T,
    u(t) = V cos((2 pi f t' - 2 pi) / (2 (1 - sigma))) + V_0     for sigma T <= t' < T,

with t' = t mod T, T = 1/f, sigma = 1/2 -/+ split for the left/right motor, V = amplitude +/- differential
for the left/right motor, and u clipped to the supply voltage (18 V).  The stroke amplitude and the wing
pitch are not commanded: they come out of the motor, spring and wing dynamics.
"""

from __future__ import annotations

import dataclasses
import types

from ..kinematics import motor_voltage
from .wingbeat import CommandMixin

__all__ = ["VoltageCommand", "VOLTAGE_LIMITS", "SUPPLY_V", "FREQUENCY_HZ", "CONTROL_RATE_HZ", "waveform",
           "VoltageDrive"]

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


@dataclasses.dataclass(frozen=True)
class VoltageCommand(CommandMixin):
    """The robot's four control inputs (see :data:`VOLTAGE_LIMITS` for ranges and units)."""

    amplitude: float = 10.0
    differential: float = 0.0
    bias: float = 0.0
    split_cycle: float = 0.0

    def __post_init__(self) -> None:
        self._check_limits("voltage command")

    @staticmethod
    def saturated(**values) -> "VoltageCommand":
        """A command from ``values`` (missing ones at their defaults), each saturated at its limits."""
        unknown = set(values) - set(VOLTAGE_LIMITS)
        if unknown:
            raise ValueError(f"unknown voltage input(s) {sorted(unknown)}; known: {list(VOLTAGE_LIMITS)}")
        vals = {**_VOLTAGE_DEFAULTS, **values}
        return VoltageCommand(**{n: min(max(float(vals[n]), lo), hi) for n, (lo, hi) in VOLTAGE_LIMITS.items()})

    LIMITS = VOLTAGE_LIMITS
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



#: The default command's inputs by name (the inputs ``saturated`` is not given).
_VOLTAGE_DEFAULTS = types.MappingProxyType(VoltageCommand().values())  # read-only: shared by every call


def waveform(cmd: VoltageCommand, t: float, frequency: float = FREQUENCY_HZ) -> tuple[float, float]:
    """(left, right) motor voltages, V, at time ``t`` (s) for ``cmd``, each within the supply limit."""
    tp = t % (1.0 / frequency)
    return (motor_voltage(cmd.amplitude + cmd.differential, 0.5 - cmd.split_cycle, cmd.bias, frequency, tp, SUPPLY_V),
            motor_voltage(cmd.amplitude - cmd.differential, 0.5 + cmd.split_cycle, cmd.bias, frequency, tp, SUPPLY_V))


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
