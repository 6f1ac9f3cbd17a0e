"""The compiled path (numba) against the numpy reference: same loads, same states, same trajectories."""

import math

import numpy as np
import pytest

from flapsim import AeroConfig, Components, Descent, Planform, StripKinematics, Wing, WingAero
from flapsim.aero import strip as S
from flapsim.aero.model import WagnerDirection
from flapsim.aero.wake import SecondaryWake
from flapsim.coupling import NonFiniteForceError

WING = Wing.from_planform(Planform.drosophila(R=0.25), 12, r_inactive=0.06)


def _kinematics(i, dt, f=0.168, with_deviation=False):
    w = 2 * math.pi * f
    t = i * dt
    psi = dict(psi=0.15 * math.sin(2 * w * t), psi_dot=0.3 * w * math.cos(2 * w * t),
               psi_ddot=-0.6 * w * w * math.sin(2 * w * t)) if with_deviation else {}
    return StripKinematics.from_angles(
        WING, theta=-1.2 * math.sin(w * t), theta_dot=-1.2 * w * math.cos(w * t), theta_ddot=1.2 * w * w * math.sin(w * t),
        beta=math.pi / 2 - 0.8 * math.cos(w * t + 0.3), beta_dot=0.8 * w * math.sin(w * t + 0.3),
        beta_ddot=0.8 * w * w * math.cos(w * t + 0.3), **psi)


def _run_both(config, steps=2400, dt=0.015, capacity=None, with_deviation=False):
    ref = WingAero(WING, rho=880.0, config=config, backend="reference")
    fast = WingAero(WING, rho=880.0, config=config, backend="compiled")
    sr, sf = ref.initial_state(), fast.initial_state()
    if capacity is not None:  # a small shedding buffer, so that it is merged in place during a stroke
        for st in (sr, sf):
            st.wake = SecondaryWake(WING.n_strips, config.remembered_strokes, config.filament_bins, capacity=capacity)
    worst = 0.0
    for i in range(steps):
        kin = _kinematics(i, dt, with_deviation=with_deviation)
        lr, lf = ref.step(sr, kin, dt), fast.step(sf, kin, dt)
        assert lr.reversal == lf.reversal and lr.stroke == lf.stroke, i
        scale = np.abs(lr.array).max(axis=(1, 2), keepdims=True) + 1e-300
        worst = max(worst, float((np.abs(lr.array - lf.array) / scale).max()),
                    float(np.abs(lr._total - lf._total).max() / np.abs(lr._total).max()))
        assert lr.downwash == pytest.approx(lf.downwash, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(lf.w_N, lr.w_N, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(lr.w_N).max()))
    return sr, sf, worst


CONFIGS = {
    "default": AeroConfig(),
    "paper_bookkeeping": AeroConfig(suction=S.Suction.PAPER, turn_direction=S.TurnDirection.LEADING_EDGE,
                                    kutta_fraction=0.5),
    "vertical_wagner": AeroConfig(wagner_direction=WagnerDirection.VERTICAL, turn_direction=S.TurnDirection.HINGE,
                                  wagner="rt_jones", kussner="rt_jones"),
    "fixed_downwash": AeroConfig(descent=Descent.FIXED, downwash=0.02, remembered_strokes=3, filament_bins=7, polhamus_point=-1.0,
                                 wake_point=0.25),
    "no_polhamus": AeroConfig(components=Components.only("quasi_steady", "wagner", "kussner"),
                              swept_area_excludes_root=True, vortex_core=0.3, descent=Descent.MOMENTUM),
    "paper_literal": AeroConfig.paper_literal(remembered_strokes=4),
    "bound_shedding_no_wagner": AeroConfig(components=Components.only("quasi_steady", "polhamus", "kussner"),
                                           descent=Descent.WAKELESS_MOMENTUM),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_compiled_step_equals_the_reference(name):
    sr, sf, worst = _run_both(CONFIGS[name], with_deviation=(name == "vertical_wagner"))
    assert sr.strokes == sf.strokes >= 8  # the run crosses many reversals and fills the wake
    assert worst < 1e-11, worst  # round-off: the two sum in different orders
    for a, b in ((sr.s, sf.s), (sr.wagner.x, sf.wagner.x), (sr.kussner.x, sf.kussner.x), (sr.wake.gamma, sf.wake.gamma),
                 (sr.wake.x, sf.wake.x), (sr.wake.z, sf.wake.z), (sr.sc, sf.sc), (sr.hist, sf.hist),
                 (sr.wagner_circ.x, sf.wagner_circ.x), (sr.kussner_circ.x, sf.kussner_circ.x),
                 (sr.gamma_prev, sf.gamma_prev)):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12 * max(1.0, float(np.abs(a).max())))
    np.testing.assert_array_equal(sr.wake.meta, sf.wake.meta)
    for st in (sr, sf):  # the strip-major mirror the compiled sum reads is the filaments, transposed
        np.testing.assert_array_equal(st.wake.gamma_t, st.wake.gamma.transpose(0, 2, 1))
        np.testing.assert_array_equal(st.wake.x_t, st.wake.x.transpose(0, 2, 1))


def test_compiled_step_merges_a_full_shedding_buffer_like_the_reference():
    sr, sf, worst = _run_both(AeroConfig(), steps=900, capacity=48)  # 200 steps per stroke > 48
    assert worst < 1e-11
    np.testing.assert_allclose(sf.wake.gamma, sr.wake.gamma, rtol=1e-10, atol=1e-14)


def test_backends_share_the_state_and_can_be_swapped_mid_run():
    ref = WingAero(WING, rho=880.0, backend="reference")
    fast = WingAero(WING, rho=880.0, backend="compiled")
    mixed, plain = ref.initial_state(), ref.initial_state()
    for i in range(1000):
        kin = _kinematics(i, 0.015)
        lm = (fast if (i // 37) % 2 else ref).step(mixed, kin, 0.015)
        lp = ref.step(plain, kin, 0.015)
    assert plain.strokes >= 4
    np.testing.assert_allclose(lm._total, lp._total, rtol=1e-10, atol=1e-12 * np.abs(lp._total).max())
    assert mixed.copy().strokes == plain.strokes
    # the state's arrays keep their identity (the compiled step writes into the ones it was given)
    np.testing.assert_allclose(mixed.s, plain.s, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lm.s, lp.s, rtol=1e-10, atol=1e-12)


def test_unknown_backend_is_rejected_by_name():
    with pytest.raises(ValueError, match="backend must be one of"):
        WingAero(WING, rho=1.2, backend="cuda")


def _hummingbird(backend):
    from flapsim.hover.vehicle import Hummingbird
    from flapsim.hover.wingbeat import WingbeatCommand

    v = Hummingbird("actuated", backend=backend, wind=lambda t: np.array([0.3 * math.sin(40 * t), 0.0, -0.2]))
    v.reset(WingbeatCommand(), rpy=(0.05, -0.1, 0.2), velocity=(0.1, 0.0, 0.05))
    return v


def test_compiled_coupling_flies_the_same_trajectory_as_the_reference():
    ref, fast = _hummingbird("reference"), _hummingbird("compiled")
    assert fast.aero.backend == "compiled" and ref.aero.backend == "reference"
    for i in range(1500):  # 5 wingbeats, the body free, a time-varying wind
        ref.step()
        fast.step()
        if i % 100 == 99:
            np.testing.assert_allclose(fast.data.xfrc_applied, ref.data.xfrc_applied, rtol=1e-9,
                                       atol=1e-10 * np.abs(ref.data.xfrc_applied).max())
    np.testing.assert_allclose(fast.data.qpos, ref.data.qpos, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.data.qvel, ref.data.qvel, rtol=0, atol=1e-7)
    for wr, wf in zip(ref.aero.wings, fast.aero.wings):
        assert wr.state.strokes == wf.state.strokes >= 8
        np.testing.assert_allclose(wf.out.loads.array, wr.out.loads.array, rtol=1e-9,
                                   atol=1e-10 * np.abs(wr.out.loads.array).max())
        np.testing.assert_allclose(wf.out.strip_points, wr.out.strip_points, atol=1e-12)
        for name in ("normal", "chord", "span", "up", "stroke_dir"):
            np.testing.assert_allclose(getattr(wf.out, name), getattr(wr.out, name), atol=1e-12)
        assert wf.out.theta == pytest.approx(wr.out.theta, abs=1e-12)


def test_compiled_coupling_names_the_wing_when_the_kinematics_turn_non_finite():
    v = _hummingbird("compiled")
    for _ in range(10):
        v.step()
    v.data.qvel[0] = np.nan
    with pytest.raises(NonFiniteForceError, match=r"wing '(left|right)' at t = "):
        v.aero.apply(v.data)
    assert np.all(np.isfinite(v.data.xfrc_applied))
