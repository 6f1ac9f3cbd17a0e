"""Fly a wing of your own through flapsim's aerodynamics, without MuJoCo.

A Drosophila-shaped wing, scaled to 25 cm (Dickinson's Robofly size), flaps in mineral oil with a harmonic
stroke and pitch; every step, flapsim's indicial-Polhamus model gives the loads of each component, and the
Wagner and Küssner states carry from step to step.  Prints the mean lift of each cycle, and of the
quasi-steady component alone, as the wake builds up and settles.

    python examples/fly_your_own_wing.py [--cycles N] [--steps-per-cycle N]
"""

import argparse
import math

import numpy as np

from flapsim import Planform, StripKinematics, Wing, WingAero

FREQUENCY_HZ = 0.168  # wingbeat frequency, Hz (Robofly)
STROKE_RAD = math.radians(70.0)  # stroke amplitude, either side of mid-stroke
PITCH_RAD = math.radians(40.0)  # pitch amplitude about the vertical
OIL_DENSITY = 880.0  # kg/m^3


def kinematics(t: float) -> dict:
    """Stroke theta and pitch beta (rad) with their rates at time t (s): pitch leads the stroke by a quarter."""
    w = 2.0 * math.pi * FREQUENCY_HZ
    return dict(theta=-STROKE_RAD * math.sin(w * t), theta_dot=-STROKE_RAD * w * math.cos(w * t),
                theta_ddot=STROKE_RAD * w * w * math.sin(w * t),
                beta=math.pi / 2 - PITCH_RAD * math.cos(w * t), beta_dot=PITCH_RAD * w * math.sin(w * t),
                beta_ddot=PITCH_RAD * w * w * math.cos(w * t))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=8, help="wingbeats to fly")
    p.add_argument("--steps-per-cycle", type=int, default=300, help="time steps per wingbeat")
    args = p.parse_args(argv)
    wing = Wing.from_planform(Planform.drosophila(R=0.25), 16, r_inactive=0.06)  # 16 strips, 6 cm root cut-out
    aero = WingAero(wing, rho=OIL_DENSITY)
    state = aero.initial_state()
    n = args.steps_per_cycle
    dt = 1.0 / FREQUENCY_HZ / n
    print(f"cycle   mean lift N   quasi-steady only N   (wing R = {wing.R:.2f} m, {wing.n_strips} strips)")
    for cycle in range(args.cycles):
        lift, qs = [], []
        for i in range(n):
            loads = aero.step(state, StripKinematics.from_angles(wing, **kinematics((cycle * n + i) * dt)), dt)
            lift.append(loads.vertical())
            qs.append(loads.vertical("quasi_steady"))
        print(f"{cycle + 1:5d}   {np.mean(lift):11.3f}   {np.mean(qs):19.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
