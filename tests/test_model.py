"""The whole wing model over time: sums, symmetries, conservation, reversal and memory."""

import math
import tracemalloc

import numpy as np
import pytest

from flapsim import (
    Descent,
    Shedding,
    COMPONENT_NAMES,
    AeroConfig,
    Components,
    Planform,
    StripKinematics,
    Suction,
    Wing,
    WingAero,
)
from flapsim.aero.indicial import KUSSNER, WAGNER

WING = Wing.from_planform(Planform.drosophila(R=0.25), 12, r_inactive=0.06)
F = 0.168  # Hz, Robofly (the paper, Section 8)
OMEGA = 2 * math.pi * F
PHI = math.radians(70)


def harmonic(t, sign=1.0, pitch=math.radians(40)):
    """Smooth hover-like kinematics: harmonic stroke, pitch leading it by a quarter cycle."""
    th = -PHI * math.sin(OMEGA * t)
    thd = -PHI * OMEGA * math.cos(OMEGA * t)
    thdd = PHI * OMEGA**2 * math.sin(OMEGA * t)
    be = math.pi / 2 - pitch * math.cos(OMEGA * t)
    bed = pitch * OMEGA * math.sin(OMEGA * t)
    bedd = pitch * OMEGA**2 * math.cos(OMEGA * t)
    if sign < 0:  # mirror image through the vertical plane at mid-stroke
        th, thd, thdd, be, bed, bedd = -th, -thd, -thdd, math.pi - be, -bed, -bedd
    return dict(theta=th, theta_dot=thd, theta_ddot=thdd, beta=be, beta_dot=bed, beta_ddot=bedd)


def run(aero, n_steps, dt, sign=1.0, state=None):
    state = aero.initial_state() if state is None else state
    out = []
    for i in range(n_steps):
        kin = StripKinematics.from_angles(aero.wing, **harmonic(i * dt, sign))
        out.append(aero.step(state, kin, dt))
    return state, out


def test_components_add_up_to_the_total():
    aero = WingAero(WING, rho=880.0)
    _, loads = run(aero, 700, 1 / F / 300)
    for L in loads[::50]:
        tot = L.total()
        for field in ("F_N", "F_P", "M"):
            np.testing.assert_allclose(getattr(tot, field), sum(getattr(L.components[n], field) for n in COMPONENT_NAMES),
                                       rtol=1e-13, atol=1e-15)
        assert L.vertical() == pytest.approx(sum(L.vertical(n) for n in COMPONENT_NAMES), rel=1e-12, abs=1e-15)
        assert L.horizontal() == pytest.approx(sum(L.horizontal(n) for n in COMPONENT_NAMES), rel=1e-12, abs=1e-15)
        # the chordwise point reproduces the moment
        q = L.components["quasi_steady"]
        np.testing.assert_allclose(q.F_N * WING.b * (WING.a - q.zeta), q.M, rtol=1e-9, atol=1e-15)


def test_switches_choose_what_acts():
    cfg = AeroConfig(components=Components.only("quasi_steady", "polhamus"))
    _, loads = run(WingAero(WING, rho=880.0, config=cfg), 200, 0.02)
    L = loads[-1]
    assert L.enabled == ("quasi_steady", "polhamus")
    assert L.vertical() == pytest.approx(L.vertical("quasi_steady") + L.vertical("polhamus"))
    with pytest.raises(ValueError, match="unknown component"):
        Components.only("quasi_steady", "viscous")


def test_zero_density_gives_zero_force():
    _, loads = run(WingAero(WING, rho=0.0), 1000, 1 / F / 300)
    for L in loads[::37]:
        for n in COMPONENT_NAMES:
            c = L.components[n]
            assert not np.any(c.F_N) and not np.any(c.F_P) and not np.any(c.M), n


def test_mirrored_kinematics_give_mirrored_forces_including_the_wake():
    """Mirror through the vertical plane: lift equal, horizontal force and hinge moment opposite."""
    aero = WingAero(WING, rho=880.0)
    dt = 1 / F / 300
    st_a, la = run(aero, 1300, dt, +1.0)
    st_b, lb = run(aero, 1300, dt, -1.0)
    assert st_a.strokes == st_b.strokes >= 7
    for A, B in zip(la[::13], lb[::13]):
        for n in COMPONENT_NAMES:
            scale = 1e-10 * (1 + abs(A.vertical(n)) + abs(A.horizontal(n)))
            assert B.vertical(n) == pytest.approx(A.vertical(n), abs=scale), n
            assert B.horizontal(n) == pytest.approx(-A.horizontal(n), abs=scale), n
            assert B.hinge_moment(n) == pytest.approx(-A.hinge_moment(n), abs=scale), n


def test_wing_at_rest_in_a_stream_equals_wing_moving_through_still_air():
    """Before any reversal every input is relative: same loads whether the wing or the fluid moves.

    (After a reversal they must differ: a wing at rest never reverses, and the
    model ties its wake to stroke reversals, paper Section 6.6.  A wing at rest
    that pitches would count the to-and-fro of its trailing edge as strokes,
    so the pitch is held here.)
    """
    aero = WingAero(WING, rho=1.2)
    s_move, s_rest = aero.initial_state(), aero.initial_state()
    dt, U = 0.01, 2.0
    for i in range(300):
        t = i * dt
        speed = U * (1 + 0.3 * math.sin(3 * t))
        acc = U * 0.9 * math.cos(3 * t)
        beta = 0.8  # a pitching wing at rest would move its TE back and forth: "reversals" (errata A6)
        kw = dict(u_P=np.full(WING.n_strips, speed * math.cos(beta)), u_N=np.full(WING.n_strips, speed * math.sin(beta)),
                  beta_dot=np.zeros(WING.n_strips), u_N_dot=np.full(WING.n_strips, acc * math.sin(beta)),
                  beta_ddot=np.zeros(WING.n_strips), beta=np.full(WING.n_strips, beta))
        x_moved = -(U * t + U * 0.1 * (1 - math.cos(3 * t)))  # the wing's own path, forwards
        Lm = aero.step(s_move, StripKinematics(**kw, theta=x_moved / WING.R), dt)
        Lr = aero.step(s_rest, StripKinematics(**kw, theta=0.0), dt)
        for n in COMPONENT_NAMES:
            np.testing.assert_array_equal(Lm.components[n].F_N, Lr.components[n].F_N)
            np.testing.assert_array_equal(Lm.components[n].M, Lr.components[n].M)
    assert s_move.strokes == s_rest.strokes == 0


def test_first_stroke_starts_impulsively_and_has_no_secondary_wake():
    aero = WingAero(WING, rho=880.0)
    st = aero.initial_state()
    L0 = aero.step(st, StripKinematics.from_angles(WING, **harmonic(0.3)), 0.02)
    qs = L0.components["quasi_steady"].F_N + L0.components["polhamus"].F_N
    np.testing.assert_allclose(L0.components["wagner"].F_N, -0.5 * qs, rtol=1e-12)  # psi_W(0) = -1/2
    dt = 1 / F / 300
    _, loads = run(aero, 400, dt)
    first = [L for L in loads if L.stroke == 0]
    assert len(first) > 50  # the run starts at mid-stroke: a quarter cycle
    assert all(not np.any(L.components["kussner"].F_N) for L in first)
    later = [L for L in loads if L.stroke >= 1]
    assert any(np.any(L.components["kussner"].F_N) for L in later)


def test_reversal_resets_the_wake_state():
    """At reversal: s restarts, and the Wagner state carries only the change across it (Section 6.6)."""
    aero = WingAero(WING, rho=880.0)
    dt = 1 / F / 300
    st = aero.initial_state()
    for i in range(400):
        kin = StripKinematics.from_angles(WING, **harmonic(i * dt))
        before = st.copy()
        L = aero.step(st, kin, dt)
        if L.reversal:
            assert L.stroke == 1
            # where in the step: the reference TE's displacement over the last step and this one cross zero
            dx = st.x_ref_prev - before.x_ref_prev
            frac = before.dx_prev / (before.dx_prev - dx)
            assert 0.0 <= frac <= 1.0 and before.dx_prev * dx < 0
            assert st.t_reversal == pytest.approx(before.time + frac * dt, rel=1e-12)
            # s holds only the distance since the reversal
            ds = 0.5 * (np.hypot(kin.u_P, kin.u_N) + before.speed_prev) * dt / WING.b
            np.testing.assert_allclose(L.s, (1.0 - frac) * ds, rtol=1e-12)
            # Wagner: restarted at the reversal, then fed only the change of input after it (the input is
            # linear in the step: (1 - frac) of the step's change, over (1 - frac) of its distance)
            du_all = st.wagner.u_prev - before.wagner.u_prev
            du = (1.0 - frac) * du_all
            A, b = np.array(WAGNER["paper"].A), np.array(WAGNER["paper"].b)
            z = np.multiply.outer((1.0 - frac) * ds, b)
            expect = -(du[:, None] * A * (-np.expm1(-z) / z)).sum(axis=1)
            # ... plus, weighted by frac, what the restart forgot: the states at the reversal, decayed to the
            # step's end (so that the step's load tends to the unrestarted one as the reversal nears its end)
            x_rev = _at_reversal(before.wagner, st.wagner, frac, ds)
            expect += -frac * (x_rev * np.exp(-z)).sum(axis=1)
            np.testing.assert_allclose(L.components["wagner"].F_N, expect * WING.dr, rtol=1e-10, atol=1e-14)
            assert st.wake.count == 1
            break
    else:
        pytest.fail("no reversal detected in 400 steps")


def _at_reversal(before, after, frac, ds):
    """The states of an indicial function advanced from ``before`` to the reversal at ``frac`` of the step:
    ``frac ds`` semichords (per strip), the input a linear fraction of the step's change (``after.u_prev``)."""
    A, b = before._A, before._b
    z0 = np.multiply.outer(frac * ds, b)
    du = frac * (after.u_prev - before.u_prev)
    return before.x * np.exp(-z0) + du[:, None] * A * np.divide(-np.expm1(-z0), z0, out=np.ones_like(z0),
                                                                 where=z0 > 1e-300)


def _mean_lift_shifted(aero, eps, dt, cycles=5):
    """Mean lift (N) of the last two cycles of ``cycles``, the motion started ``eps`` steps late in its phase."""
    st = aero.initial_state()
    n = int(round(1 / F / dt))
    lift = []
    for i in range(cycles * n):
        kin = StripKinematics.from_angles(aero.wing, **harmonic((i + eps) * dt))
        lift.append(aero.step(st, kin, dt).vertical())
    return float(np.mean(lift[-2 * n:]))


def test_the_reversal_moves_continuously_with_the_motion(monkeypatch):
    """The same periodic motion sampled at instants shifted by a fraction of a step: the mean lift moves
    smoothly with the shift, for the reversal is located within the step, so the restart, its load and the
    stroke's duration move continuously with the motion.  Placed at the step that detects it instead (the
    fraction forced to 0: the earlier rule), the mean jumps where a reversal crosses a step's end.  (The
    primary wake only: which filament the reversal step's shed vorticity joins is still decided per step.)"""
    aero = WingAero(WING, rho=880.0, backend="reference",  # (the rule is patched in the numpy path)
                    config=AeroConfig(components=Components(kussner=False)))
    dt = 1 / F / 60
    shifts = np.linspace(0.0, 1.0, 21)

    def worst_jump():
        lifts = np.array([_mean_lift_shifted(aero, e, dt) for e in shifts])
        return float(np.abs(np.diff(lifts)).max() / np.mean(lifts))  # largest change between neighbours

    smooth = worst_jump()
    monkeypatch.setattr(WingAero, "_reversal", staticmethod(lambda dx_prev, dx: 0.0))
    stepped = worst_jump()
    assert smooth < 1e-3, smooth  # measured 1.5e-4: the smooth change of the sampling over 1/20 step
    assert stepped > 5e-3, stepped  # measured 1.0e-2: the earlier rule's jump


def test_secondary_wake_drops_by_the_downwash_each_reversal():
    aero = WingAero(WING, rho=880.0, config=AeroConfig(descent=Descent.FIXED, downwash=0.01))
    dt = 1 / F / 200
    st, loads = run(aero, 601, dt)
    assert st.strokes == 6 and st.wake.count == 6
    z = np.sort(st.wake.z[: st.wake.count, 0, -1])  # filament heights at the tip strip
    T_half = 0.5 / F
    steps = np.diff(z)[1:]  # the first stroke started at mid-stroke: its drop is shorter
    np.testing.assert_allclose(steps, 0.01 * T_half, rtol=0.02)  # one drop u_i T/2 between strokes
    assert z[-1] < -0.009 * T_half  # even the newest is one drop below


def test_momentum_downwash_from_the_mean_lift():
    aero = WingAero(WING, rho=880.0, config=AeroConfig(descent=Descent.MOMENTUM))
    dt = 1 / F / 300
    st, loads = run(aero, 1000, dt)
    # reproduce eq. (118) from the last two strokes' mean lift and swept angle
    rev = [i for i, L in enumerate(loads) if L.reversal]
    i0, i1 = rev[-3], rev[-1]
    lift = np.mean([loads[i].vertical() for i in range(i0, i1)])
    ths = [harmonic(i * dt)["theta"] for i in range(i0, i1 + 1)]
    area = 0.5 * (max(ths) - min(ths)) * WING.R**2
    expect = math.sqrt(lift / (2 * 880.0 * area))
    assert loads[i1].downwash == pytest.approx(expect, rel=0.02)


def test_added_mass_integrates_to_zero_over_a_closed_cycle():
    """Paper Section 4.9: F_VA and F_HA are time derivatives of a periodic impulse.

    With the paper's bookkeeping the Dirichlet part carries Sedov's F_PAD; with
    the exact bookkeeping that part is inside the quasi-steady suction, so the
    check uses Suction.PAPER for the Dirichlet part.
    """
    aero = WingAero(WING, rho=880.0, config=AeroConfig(suction=Suction.PAPER))
    n = 4000
    T = 1 / F
    dt = T / n
    st = aero.initial_state()
    V = {k: [] for k in ("added_mass_dirichlet", "added_mass_kutta")}
    H = {k: [] for k in V}
    for i in range(n + 1):
        L = aero.step(st, StripKinematics.from_angles(WING, **harmonic(i * dt)), dt)
        for k in V:
            V[k].append(L.vertical(k))
            H[k].append(L.horizontal(k))
    for k in V:
        v, h = np.array(V[k]), np.array(H[k])
        peak = max(np.abs(v).max(), np.abs(h).max())
        assert abs(np.trapezoid(v, dx=dt)) < 1e-6 * peak * T, k
        assert abs(np.trapezoid(h, dx=dt)) < 1e-6 * peak * T, k


def test_kussner_component_follows_the_gust_through_the_kussner_function(monkeypatch):
    """Replace the filament velocity by a sharp-edged gust entered at a known step."""
    aero = WingAero(WING, rho=1.2, config=AeroConfig(components=Components.only("quasi_steady", "kussner")),
                    backend="reference")  # the monkeypatched velocity lives in the numpy path
    st = aero.initial_state()
    U, w, dt = 3.0, 0.2, 0.002
    on = {"flag": False}

    def gust(x, z, delta):
        g = np.full(WING.n_strips, w if on["flag"] else 0.0)
        return np.zeros(WING.n_strips), g / math.cos(0.0 + 0.4)  # vertical gust, normal part w at beta = 0.4

    monkeypatch.setattr(st.wake, "velocity_at", gust)
    st.wake.count = 1  # as if a filament were there, so that the model asks for its velocity
    beta = 0.4
    A, b = np.array(KUSSNER[aero.config.kussner].A), np.array(KUSSNER[aero.config.kussner].b)
    ds = U * dt / WING.b  # semichords per step
    for i in range(400):
        on["flag"] = i >= 50
        kin = StripKinematics(u_P=np.full(WING.n_strips, U * math.cos(beta)), u_N=np.full(WING.n_strips, U * math.sin(beta)),
                              beta_dot=np.zeros(WING.n_strips), u_N_dot=np.zeros(WING.n_strips),
                              beta_ddot=np.zeros(WING.n_strips), beta=np.full(WING.n_strips, beta), theta=-U * i * dt / WING.R)
        L = aero.step(st, kin, dt)
        if i >= 50:
            # The model takes its inputs as linear in s over a step: the gust ramps in over
            # step 49 -> 50.  Duhamel of that ramp with psi'_K, in closed form:
            s = (i - 49) * ds[:, None]
            ramp = 1.0 - ((np.exp(-b * (s - ds[:, None])) - np.exp(-b * s)) / (b * ds[:, None]) * A).sum(axis=1)
            dF = 2 * math.pi * 1.2 * WING.b * U * math.cos(beta) * w * WING.dr  # eq. (23) with u_N + w
            np.testing.assert_allclose(L.components["kussner"].F_N, dF * ramp, rtol=1e-9, atol=1e-15)
            if i == 399:
                np.testing.assert_allclose(ramp, KUSSNER[aero.config.kussner].value(s[:, 0] - 0.5 * ds), rtol=1e-3)
        else:
            assert not np.any(L.components["kussner"].F_N)


def test_state_can_be_copied_compared_and_reset():
    aero = WingAero(WING, rho=880.0)
    dt = 1 / F / 300
    st, _ = run(aero, 500, dt)
    snap = st.copy()
    assert snap == st
    kin = StripKinematics.from_angles(WING, **harmonic(500 * dt))
    La = aero.step(st, kin, dt)
    assert snap != st
    Lb = aero.step(snap, kin, dt)
    assert snap == st
    np.testing.assert_array_equal(La.total().F_N, Lb.total().F_N)
    st.reset()
    assert st == aero.initial_state()


def test_memory_does_not_grow_over_ten_thousand_strokes():
    """10,000 strokes at 2 steps each; Python allocations traced over the last 2,000."""
    wing = Wing.from_planform(Planform.rectangle(R=0.1, chord=0.03, r_root=0.02), 2)
    aero = WingAero(wing, rho=1.2, config=AeroConfig(remembered_strokes=4, filament_bins=4))
    st = aero.initial_state()
    nbytes = st.nbytes
    kins = [StripKinematics.from_angles(wing, theta=th, theta_dot=0.0, theta_ddot=0.0, beta=1.0,
                                        beta_dot=0.0, beta_ddot=0.0) for th in (1.0, 0.0, -1.0, 0.0)]
    n_steps = 20_002
    for i in range(16_000):
        aero.step(st, kins[i % 4], 0.01)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for i in range(16_000, n_steps):
        aero.step(st, kins[i % 4], 0.01)
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert st.strokes == 10_000
    assert st.wake.count == 4
    assert st.nbytes == nbytes
    assert after - before < 20_000  # bytes: nothing accumulates with the strokes


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(kutta_fraction=-1.0), "kutta_fraction"),
        (dict(polhamus_point=-2.0), "polhamus_point"),
        (dict(remembered_strokes=0), "remembered_strokes"),
        (dict(vortex_core=0.0), "vortex_core"),
        (dict(descent=Descent.FIXED, downwash=float("nan")), "downwash"),
        (dict(descent=Descent.FIXED), "downwash"),
        (dict(downwash=0.01), "only with descent=Descent.FIXED"),
        (dict(descent="momentum"), "descent"),
        (dict(shedding="bound"), "shedding"),
        (dict(wagner="unknown"), "wagner"),
        (dict(suction="exact"), "suction"),
    ],
)
def test_bad_configuration_is_rejected(kwargs, words):
    with pytest.raises(ValueError, match=words):
        AeroConfig(**kwargs)


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="density"):
        WingAero(WING, rho=-1.0)
    aero = WingAero(WING, rho=1.0)
    st = aero.initial_state()
    kin = StripKinematics.from_angles(WING, **harmonic(0.1))
    with pytest.raises(ValueError, match="dt"):
        aero.step(st, kin, -0.1)
    bad = StripKinematics(**{**kin.__dict__, "u_N": np.full(WING.n_strips, np.nan)})
    with pytest.raises(ValueError, match="u_N contains a non-finite"):
        aero.step(st, bad, 0.01)
    bad = StripKinematics(**{**kin.__dict__, "u_P": np.zeros(3)})
    with pytest.raises(ValueError, match=r"u_P must be a scalar or have shape \(12,\)"):
        aero.step(st, bad, 0.01)
    assert st.steps == 0  # nothing advanced


@pytest.mark.parametrize("shedding", list(Shedding))
def test_kelvin_and_the_sign_of_the_returning_wake(shedding):
    """Shed circulation balances the bound circulation (Kelvin), and the returning wakes of a
    hovering wing reduce its lift on average, as the paper finds (Section 9.1, Fig. 14).

    QUASI_STEADY sheds the changes of the wakeless Gamma_Q = 2 pi b u_Nr (eqs. 19-20): the wake holds
    -Gamma_Q now.  BOUND sheds the circulation the wing carries, Gamma_Q plus its Wagner lag and the
    Küssner-filtered secondary-wake term; the lag discarded when the indicial states restart at each
    reversal is not shed, so the wake holds the carried circulation now plus every discarded lag."""
    aero = WingAero(WING, rho=880.0, config=AeroConfig(shedding=shedding))
    dt = 1 / F / 300
    st = aero.initial_state()
    kussner_lift = []
    before_gamma = st.gamma_prev.copy()
    discarded = np.zeros(WING.n_strips)
    for i in range(1400):
        kin = StripKinematics.from_angles(WING, **harmonic(i * dt))
        prev = st.copy()
        L = aero.step(st, kin, dt)
        if L.reversal:  # the lag at the reversal's instant, within the step
            frac = prev.dx_prev / (prev.dx_prev - (st.x_ref_prev - prev.x_ref_prev))
            ds = 0.5 * (np.hypot(kin.u_P, kin.u_N) + prev.speed_prev) * dt / WING.b
            discarded -= sum(_at_reversal(a, b, frac, ds).sum(axis=1)
                             for a, b in ((prev.wagner_circ, st.wagner_circ), (prev.kussner_circ, st.kussner_circ)))
        if L.stroke == 1 and L.reversal:
            # the first filament holds all circulation shed in stroke 1: -(bound, counter-clockwise)
            np.testing.assert_allclose(st.wake.gamma[0].sum(axis=0), before_gamma, rtol=1e-9)
        before_gamma = st.gamma_prev.copy()
        lag = st.wagner_circ.output() + st.kussner_circ.output()
        gamma_q = 2 * math.pi * WING.b * (kin.u_N + WING.b * kin.beta_dot * (0.5 - WING.a))
        carried = gamma_q + (lag + 2 * math.pi * WING.b * L.w_N if shedding is Shedding.BOUND else 0.0)
        np.testing.assert_allclose(st.gamma_prev, carried, rtol=1e-9, atol=1e-12)
        if L.stroke >= 3:
            kussner_lift.append(L.vertical("kussner"))
    assert np.mean(kussner_lift) < 0.0
    assert st.wake.count < aero.config.remembered_strokes  # nothing forgotten yet
    shed = st.wake.gamma[: st.wake.count].sum(axis=(0, 1)) + st.wake._bg[: st.wake._len].sum(axis=0)
    if shedding is Shedding.QUASI_STEADY:
        np.testing.assert_allclose(shed, st.gamma_prev, rtol=1e-9, atol=1e-12)
    else:
        assert np.abs(discarded).max() > 1e-3 * np.abs(st.gamma_prev).max()  # the restarts discarded a lag
        np.testing.assert_allclose(shed, st.gamma_prev + discarded, rtol=1e-9, atol=1e-12)
