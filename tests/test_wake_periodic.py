"""The returning wake settles: periodic kinematics give periodic forces, whatever the rotation timing.

The model alone (no MuJoCo) on the Robofly wingbeat (paper Section 8) with each of the seven rotation
timings of Sane & Dickinson 2001 (Fig. 6), at 300 steps per wingbeat and 12 strips: enough for the
periodic state (the figures of `flapsim robofly` use 992 steps and 20 strips).  The criterion of a
periodic state: the mean lift and drag over cycles 13-16 within 1 % of those over cycles 9-12.
"""

import math

import numpy as np
import pytest

from flapsim import AeroConfig, Components, Descent, Planform, Shedding, StripKinematics, Wing, WingAero
from flapsim import robofly as rf
from flapsim.kinematics import ROTATION_TIMINGS, PitchShape, StrokeShape, WingbeatPattern

WING = Wing.from_planform(Planform.drosophila(R=0.25), 12, r_inactive=0.06)
SPB = 300  # steps per wingbeat


def pattern(timing, amplitude=rf.STROKE_AMPLITUDE, alpha=rf.ALPHA):
    dur, start = ROTATION_TIMINGS[timing]
    return WingbeatPattern(rf.FREQUENCY_HZ, StrokeShape(amplitude, sharpness=rf.STROKE_SHARPNESS),
                           PitchShape(alpha=alpha, flip_duration=dur, flip_start=start))


def fly(config, pat, cycles):
    """Per-step lift and drag (Dickinson's: opposing the motion), and the final state."""
    aero = WingAero(WING, rho=880.0, config=config)
    st = aero.initial_state()
    dt = 1.0 / rf.FREQUENCY_HZ / SPB
    n = cycles * SPB
    lift, drag = np.empty(n), np.empty(n)
    for i in range(n):
        q = pat(i * dt)
        th, be = q["theta"], q["beta"]
        kin = StripKinematics.from_angles(WING, theta=th[0], theta_dot=th[1], theta_ddot=th[2],
                                          beta=be[0], beta_dot=be[1], beta_ddot=be[2])
        L = aero.step(st, kin, dt)
        lift[i] = L.vertical()
        # F_H is towards -theta: it opposes +theta motion.  The sign is read half a step on, so that it is
        # defined at the reversals themselves, which fall on steps here (a numerically zero rate there
        # would give either sign and make the per-cycle drag jitter by one step's spike)
        drag[i] = L.horizontal() * math.copysign(1.0, pat((i + 0.5) * dt)["theta"][1])
    return lift, drag, st


def cycle_means(y):
    return y.reshape(-1, SPB).mean(axis=1)


def assert_periodic(y, what):
    """Cycles 13-16 within 1 % of cycles 9-12 (of 5 % of the RMS where the mean itself is near zero,
    e.g. the drag of the quasi-steady stage)."""
    c = cycle_means(y)
    early, late = c[8:12].mean(), c[12:16].mean()
    scale = max(abs(early), 0.05 * float(np.sqrt(np.mean(y[8 * SPB:16 * SPB] ** 2))))
    assert abs(late - early) <= 0.01 * scale, f"{what}: cycles 9-12 {early:.5f}, 13-16 {late:.5f}"


_QS_PEAK = {}


def quasi_steady_peak(timing):
    if timing not in _QS_PEAK:
        lift, drag, _ = fly(AeroConfig(components=Components.only("quasi_steady")), pattern(timing), 2)
        _QS_PEAK[timing] = max(np.abs(lift).max(), np.abs(drag).max())
    return _QS_PEAK[timing]


@pytest.mark.slow
@pytest.mark.parametrize("timing", sorted(ROTATION_TIMINGS))
@pytest.mark.parametrize("stage", list(rf.STAGES))
def test_every_stage_and_timing_reaches_a_periodic_state_and_stays_bounded(timing, stage):
    comps, kf, _ = rf.STAGES[stage]
    full = set(comps) == set(rf.COMPONENT_NAMES)
    cycles = 40 if full else 16  # the full models over 40 cycles; the wake-free stages cannot drift
    lift, drag, st = fly(AeroConfig(components=Components.only(*comps), kutta_fraction=kf), pattern(timing), cycles)
    assert_periodic(lift, f"{timing}, {stage}, lift")
    assert_periodic(drag, f"{timing}, {stage}, drag")
    peak = max(np.abs(lift).max(), np.abs(drag).max())
    # bounded: the wake adds nothing like a runaway (the added mass alone peaks at ~2.5x at the reversals)
    assert peak <= 3.0 * quasi_steady_peak(timing), (peak, quasi_steady_peak(timing))
    if full:  # still the same cycle at the end of 40
        c = cycle_means(lift)
        assert abs(c[-1] - c[15]) <= 0.01 * max(abs(c[15]), 0.02), (c[15], c[-1])


@pytest.mark.parametrize("timing", sorted(ROTATION_TIMINGS))
def test_the_papers_literal_one_way_wake_is_periodic_too(timing):
    lift, drag, st = fly(AeroConfig.paper_literal(), pattern(timing), 16)
    assert_periodic(lift, f"{timing}, paper_literal, lift")
    assert_periodic(drag, f"{timing}, paper_literal, drag")
    # constant u_i: once the kinematics repeat, every reversal gives the same eq. (118) speed
    a = AeroConfig.paper_literal()
    assert a.shedding is Shedding.QUASI_STEADY and a.descent is Descent.WAKELESS_MOMENTUM


@pytest.mark.parametrize("amplitude_deg", [30.0, 90.0])  # 60 and 180 deg peak to peak
def test_stroke_amplitudes_of_the_sweep_reach_a_periodic_state(amplitude_deg):
    lift, drag, _ = fly(AeroConfig(), pattern("advanced", math.radians(amplitude_deg), math.radians(50.0)), 16)
    assert_periodic(lift, f"amplitude {amplitude_deg}, lift")


def test_the_former_loop_drifts_and_the_bound_shedding_removes_it():
    """The first round's wake (wakeless circulation shed, u_i from the model's own lift) loses lift from
    cycle to cycle; the Kelvin-consistent shedding does not (issue diagnosis, reproduced)."""
    old = AeroConfig(shedding=Shedding.QUASI_STEADY, descent=Descent.MOMENTUM)
    lift_old, _, st_old = fly(old, pattern("advanced"), 16)
    c = cycle_means(lift_old)
    assert c[15] < 0.9 * c[7] and c[7] < 0.9 * c[3]  # still falling by > 10 % every 4 cycles
    lift_new, _, st_new = fly(AeroConfig(descent=Descent.MOMENTUM), pattern("advanced"), 16)
    assert_periodic(lift_new, "bound shedding with eq. (118)")
    # and with eq. (118) the downwash is then exactly momentum theory for the model's own mean lift
    mean = cycle_means(lift_new)[-1]
    area = 0.5 * 2.0 * rf.STROKE_AMPLITUDE * WING.R**2
    assert st_new.downwash == pytest.approx(math.sqrt(mean / (2 * 880.0 * area)), rel=0.01)


def test_self_induced_descent_agrees_with_momentum_theory():
    """The filaments are not told how fast to fall; they fall at the speed their own circulation induces.
    Blade-element momentum theory (eq. 118 per annulus: dL = 2 rho u_i^2 Phi r dr) gives, from the lift of
    each strip, a local downwash; the filaments' mean descent speed should be of that size.  Momentum
    theory is a far-field, uniform-disc estimate of a near wake, so the tolerance is 30 %."""
    lift, _, st = fly(AeroConfig(), pattern("advanced"), 12)
    mean_lift = cycle_means(lift)[-1]
    phi = 2.0 * rf.STROKE_AMPLITUDE
    u_momentum = math.sqrt(mean_lift / (2 * 880.0 * 0.5 * phi * WING.R**2))
    assert st.downwash == pytest.approx(u_momentum, rel=0.3)
    # the filament spacing over a stroke gives the same speed (it is how far they moved)
    wk = st.wake
    order = [(wk.head - 1 - j) % wk.count for j in range(wk.count)]
    z = wk.z[order, 0, :]
    spacing_speed = -np.diff(z, axis=0).mean() * 2.0 * rf.FREQUENCY_HZ
    assert spacing_speed == pytest.approx(u_momentum, rel=0.3)
