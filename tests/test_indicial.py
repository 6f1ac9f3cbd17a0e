"""Wagner and Küssner recursive states against direct convolution, closed forms and Theodorsen."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import hankel2

from flapsim import AeroConfig, Components, Planform, StripKinematics, Wing, WingAero
from flapsim.aero.indicial import KUSSNER, WAGNER, IndicialState


def duhamel_direct(coeffs, s_nodes, u_nodes):
    """y(s_N) for a piecewise-linear input, by quadrature of every interval (O(N^2), independent)."""
    psi = coeffs.perturbation
    s_end = s_nodes[-1]
    y = u_nodes[0] * float(psi(s_end - s_nodes[0]))  # the initial step
    for k in range(1, len(s_nodes)):
        s0, s1 = s_nodes[k - 1], s_nodes[k]
        du = u_nodes[k] - u_nodes[k - 1]
        if s1 == s0:
            y += du * float(psi(s_end - s1))
        else:
            y += du / (s1 - s0) * quad(lambda sig: float(psi(s_end - sig)), s0, s1, epsabs=1e-15, epsrel=1e-13)[0]
    return y


@pytest.mark.parametrize("name", ["paper", "rt_jones"])
def test_recursion_equals_direct_duhamel_convolution(name):
    rng = np.random.default_rng(7)
    coeffs = WAGNER[name]
    ds = rng.uniform(0.0, 0.6, 60)
    ds[[5, 17]] = 0.0  # step changes
    u = np.cumsum(rng.normal(size=61))
    s = np.concatenate([[0.0], np.cumsum(ds)])
    st = IndicialState(coeffs, 1)
    y = st.advance(np.array([u[0]]), np.array([0.0]))
    for k in range(1, 61):
        y = st.advance(np.array([u[k]]), np.array([ds[k - 1]]))
        if k % 15 == 0 or k == 60:
            ref = duhamel_direct(coeffs, s[: k + 1], u[: k + 1])
            assert y[0] == pytest.approx(ref, abs=1e-12 * (1 + abs(ref)))


@pytest.mark.parametrize("table, name", [(WAGNER, "paper"), (WAGNER, "rt_jones"), (KUSSNER, "paper"),
                                         (KUSSNER, "rt_jones")])
def test_step_response_closed_form(table, name):
    coeffs = table[name]
    st = IndicialState(coeffs, 3)
    u0 = np.array([1.0, -2.0, 0.5])
    st.advance(u0, np.zeros(3))
    rng = np.random.default_rng(1)
    s = 0.0
    for _ in range(200):
        d = float(rng.uniform(0, 0.2))
        s += d
        y = st.advance(u0, np.full(3, d))
    np.testing.assert_allclose(y, u0 * coeffs.perturbation(s), rtol=1e-12)


def test_wagner_starts_at_half_and_kussner_at_zero():
    """psi'_W(0) = 1/2 (half the lift at once), psi'_K(0) = 0 (the gust is not yet on the wing)."""
    assert WAGNER["paper"].value(0.0) == pytest.approx(0.5)
    assert WAGNER["rt_jones"].value(0.0) == pytest.approx(0.5)
    assert KUSSNER["paper"].value(0.0) == pytest.approx(0.0)
    assert KUSSNER["rt_jones"].value(0.0) == pytest.approx(0.08, abs=1e-12)
    for c in list(WAGNER.values()) + list(KUSSNER.values()):
        assert c.value(1e4) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("name", ["paper", "rt_jones"])
def test_sharp_edged_gust_response(name):
    """A gust of constant strength entered at s = 0: the lift builds as psi'_K(s) (Küssner).

    The model's Küssner component is dF + (perturbation Duhamel of dF), errata A7;
    here dF steps from 0 to 1 and is held.
    """
    coeffs = KUSSNER[name]
    st = IndicialState(coeffs, 1)
    st.advance(np.zeros(1), np.zeros(1))
    dF = np.ones(1)
    y = dF + st.advance(dF, np.zeros(1))
    assert y[0] == pytest.approx(coeffs.value(0.0))
    s = 0.0
    for _ in range(400):
        s += 0.05
        y = dF + st.advance(dF, np.full(1, 0.05))
    assert y[0] == pytest.approx(float(coeffs.value(s)), rel=1e-12)


def test_restart_keeps_only_later_changes():
    st = IndicialState(WAGNER["paper"], 1)
    st.advance(np.array([2.0]), np.zeros(1))
    st.advance(np.array([2.0]), np.array([3.0]))
    st.restart()
    assert st.output()[0] == 0.0
    y = st.advance(np.array([2.0]), np.array([1.0]))  # no change: no correction after the reset
    assert y[0] == 0.0
    y = st.advance(np.array([3.0]), np.array([0.0]))  # a step of 1 after the reset
    assert y[0] == pytest.approx(-0.5)


def theodorsen(k):
    H1, H0 = hankel2(1, k), hankel2(0, k)
    return H1 / (H1 + 1j * H0)


@pytest.mark.parametrize("k", [0.05, 0.1, 0.2, 0.5, 1.0])
def test_sinusoidal_plunge_matches_theodorsen(k):
    """Circulatory lift of one strip in harmonic plunge against Theodorsen's C(k).

    Steady stream U, plunge velocity h_dot = H cos(omega t), reduced frequency
    k = omega b / U.  The model's circulatory lift, quasi-steady + Wagner, over
    its quasi-steady part gives the complex ratio, fitted over the last cycles.
    Tolerances: against the exponential set's own frequency response
    1 - sum A k/(k - i b) 0.3 % (time discretisation: 400 steps a cycle,
    piecewise-linear input); against the exact C(k) 3.5 % in amplitude and 2
    degrees in phase -- the paper's set departs from C(k) by up to 2.8 % and
    1.4 degrees on 0.05 <= k <= 1 (measured with scipy.special.hankel2).
    """
    b, U, H = 0.05, 1.0, 1e-3
    wing = Wing.from_planform(Planform.rectangle(R=1.0, chord=2 * b, r_root=0.99, a=-0.5), 1)
    cfg = AeroConfig(components=Components.only("quasi_steady", "wagner"))
    aero = WingAero(wing, rho=1.0, config=cfg)
    st = aero.initial_state()
    omega = k * U / b
    T = 2 * math.pi / omega
    n_cycles = max(6, int(math.ceil(250 * b / (U * T))))  # long enough for e^{-0.041 s} to decay
    steps = 400
    dt = T / steps
    qs, circ, ts = [], [], []
    for i in range(n_cycles * steps + 1):
        t = i * dt
        hd = H * math.cos(omega * t)
        kin = StripKinematics(u_P=np.array([U]), u_N=np.array([hd]), beta_dot=np.zeros(1), u_N_dot=np.zeros(1),
                              beta_ddot=np.zeros(1), beta=np.zeros(1), theta=-U * t / wing.r[0])
        loads = aero.step(st, kin, dt)
        if i >= (n_cycles - 2) * steps:
            ts.append(t)
            qs.append(loads.components["quasi_steady"].F_N[0])
            circ.append(qs[-1] + loads.components["wagner"].F_N[0])
    ts = np.array(ts)
    basis = np.column_stack([np.cos(omega * ts), np.sin(omega * ts), np.ones_like(ts)])

    def phasor(y):
        c, s, _ = np.linalg.lstsq(basis, np.array(y), rcond=None)[0]
        return c - 1j * s

    ratio = phasor(circ) / phasor(qs)
    own = complex(WAGNER["paper"].frequency_response(k))
    assert abs(ratio - own) < 3e-3 * abs(own)
    exact = theodorsen(k)
    assert abs(ratio) == pytest.approx(abs(exact), rel=0.035)
    assert abs(math.degrees(np.angle(ratio) - np.angle(exact))) < 2.0


def _step_response(H, s):
    """Step response of a causal system from its frequency response H(k) (input e^{iks}):
    psi(s) = (2/pi) int_0^inf Re H(k) sin(ks) / k dk, by QUADPACK (QAWF on the oscillatory tail)."""
    f = lambda k: float(np.real(H(k))) / k  # noqa: E731
    head = quad(lambda k: f(k) * math.sin(k * s), 1e-12, 1.0, limit=400)[0]
    tail = quad(f, 1.0, np.inf, weight="sin", wvar=s, limlst=200)[0]
    return 2.0 / math.pi * (head + tail)


def _sears_leading_edge(k):
    """Sears function referred to the leading edge: the gust reaches mid-chord one semichord later."""
    from scipy.special import j0, j1

    return ((j0(k) - 1j * j1(k)) * theodorsen(k) + 1j * j1(k)) * np.exp(-1j * k)


S_CHECK = [0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0]


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_kussner_default_is_the_closer_set_to_the_exact_function():
    """The exact Küssner function (step response of the LE-referred Sears function) against both sets.

    The exact value at s = 0.25 is 0.221 (errata, Section 6); the Sears-Sparks set of eq. (113) gives
    0.127 there.  R. T. Jones's set, the default, stays within 0.016 over 0.1 <= s <= 20."""
    exact = np.array([_step_response(_sears_leading_edge, s) for s in S_CHECK])
    assert exact[1] == pytest.approx(0.221, abs=0.002)
    err_paper = np.abs(KUSSNER["paper"].value(S_CHECK) - exact).max()
    err_jones = np.abs(KUSSNER["rt_jones"].value(S_CHECK) - exact).max()
    assert err_paper > 0.08 and err_jones < 0.016, (err_paper, err_jones)
    from flapsim import AeroConfig

    assert AeroConfig().kussner == "rt_jones"
    # the same transform of Theodorsen's function gives the Wagner function: both sets within 0.011
    wagner = np.array([_step_response(theodorsen, s) for s in S_CHECK])
    for name in ("paper", "rt_jones"):
        assert np.abs(WAGNER[name].value(S_CHECK) - wagner).max() < 0.011, name
