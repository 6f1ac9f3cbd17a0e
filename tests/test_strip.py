"""Closed forms of Sections 3-5 against quadrature of their chordwise integrals.

The bound vorticities below are written from the paper's eqs. (4), (5), (8),
(9) with gamma = 2 gamma^+ and d Phi/d zeta = gamma (errata to eq. 1); the
circulations Gamma(zeta) are obtained from them by numerical integration from
the LE (eq. 53), not from the paper's closed forms (55)-(58).  The force on each
element is Kutta-Joukowski's rho (u_P + i u_NE) gamma d zeta (eq. 16 read as in
the errata: normal part rho u_P gamma, part towards the LE rho u_NE gamma).
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from flapsim.aero import strip as S

RNG = np.random.default_rng(20261212)
CASES = [
    dict(u_P=float(RNG.uniform(-2, 2)), u_N=float(RNG.uniform(-2, 2)), beta_dot=float(RNG.uniform(-8, 8)),
         u_N_dot=float(RNG.uniform(-5, 5)), beta_ddot=float(RNG.uniform(-30, 30)),
         b=float(RNG.uniform(0.01, 0.3)), a=float(RNG.uniform(-0.9, 0.9)), rho=float(RNG.uniform(0.5, 900)))
    for _ in range(6)
]


def gammas(c):
    """The four bound-vorticity parts gamma(zeta) = 2 gamma^+ (eqs. 4, 5, 8, 9), without the 1/Q factor."""
    b, a, uN, bd = c["b"], c["a"], c["u_N"], c["beta_dot"]
    return {
        "TD": lambda z: 2 * b * uN * (-z),
        "RD": lambda z: 2 * b * b * bd * (0.5 - z * z + a * z),
        "TK": lambda z: 2 * b * uN * np.ones_like(z),
        "RK": lambda z: 2 * b * b * bd * (0.5 - a) * np.ones_like(z),
    }


def chord_integral(f):
    """int_{-1}^{1} f(zeta)/sqrt(1 - zeta^2) d zeta by QUADPACK's algebraic weight."""
    return quad(f, -1, 1, weight="alg", wvar=(-0.5, -0.5), epsabs=1e-13, epsrel=1e-12)[0]


def u_NE(c, z):
    return c["u_N"] + c["b"] * c["beta_dot"] * (z - c["a"])  # eq. (124)


@pytest.mark.parametrize("c", CASES)
def test_quasi_steady_against_chordwise_quadrature(c):
    g = gammas(c)
    rho, b, a, uP = c["rho"], c["b"], c["a"], c["u_P"]
    F_N = rho * uP * sum(chord_integral(f) for f in g.values())
    F_P_exact = rho * sum(chord_integral(lambda z, f=f: u_NE(c, z) * f(z)) for f in g.values())
    F_P_K = rho * sum(chord_integral(lambda z, f=g[k]: u_NE(c, z) * f(z)) for k in ("TK", "RK"))
    M = rho * uP * b * sum(chord_integral(lambda z, f=f: f(z) * (a - z)) for f in g.values())  # eq. (39)
    kw = {k: c[k] for k in ("u_P", "u_N", "beta_dot", "b", "a", "rho")}
    FN, FP, MM = S.quasi_steady(**kw, suction=S.Suction.EXACT)
    scale = rho * b * (abs(uP) + abs(c["u_N"]) + b * abs(c["beta_dot"])) ** 2
    assert FN == pytest.approx(F_N, abs=1e-10 * scale)
    assert FP == pytest.approx(F_P_exact, abs=1e-10 * scale)  # errata: 2 pi rho b u_Nm^2
    assert MM == pytest.approx(M, abs=1e-10 * scale * b)  # corrected eq. (44)
    _, FP_paper, _ = S.quasi_steady(**kw, suction=S.Suction.PAPER)
    assert FP_paper == pytest.approx(F_P_K, abs=1e-10 * scale)  # eq. (24): K parts only
    # The Dirichlet parts' suction is Sedov's F_PAD (errata to 17-18, eq. 76).
    F_P_D = rho * sum(chord_integral(lambda z, f=g[k]: u_NE(c, z) * f(z)) for k in ("TD", "RD"))
    _, FPAD, _ = S.added_mass_dirichlet(u_N=c["u_N"], u_N_dot=0.0, beta_dot=c["beta_dot"], beta_ddot=0.0,
                                        b=b, a=a, rho=rho, suction=S.Suction.PAPER)
    assert FPAD == pytest.approx(F_P_D, abs=1e-10 * scale)


@pytest.mark.parametrize("c", CASES)
def test_leading_edge_singularity_gives_the_suction(c):
    """Q gamma -> 4 b u_Nm at the LE; the suction of a sqrt singularity is pi rho C^2 / 4 (errata)."""
    g = gammas(c)
    zeta = -1 + 1e-9
    Q = math.sqrt(1 - zeta * zeta)
    gamma_sheet = sum(f(np.float64(zeta)) for f in g.values()) / Q / c["b"]  # sheet strength, m/s
    d = c["b"] * (1 + zeta)  # distance from the LE, m
    C = gamma_sheet * math.sqrt(d)
    suction = math.pi * c["rho"] * C * C / 4
    FP = S.leading_edge_suction(u_N=c["u_N"], beta_dot=c["beta_dot"], b=c["b"], a=c["a"], rho=c["rho"])
    assert FP == pytest.approx(suction, rel=1e-6, abs=1e-12)


def circulation(f, zeta):
    """Gamma(zeta) = int_{-1}^{zeta} gamma d zeta' (eq. 53), numerically, with zeta' = -cos(t)."""
    return quad(lambda t: f(np.float64(-math.cos(t))), 0.0, math.acos(-zeta), epsabs=1e-13)[0]


@pytest.mark.parametrize("c", CASES[:3])
def test_added_mass_against_quadrature_of_the_circulation(c):
    """F_NA = rho b d/dt int Gamma d zeta, M = rho b d/dt int Gamma b (a - zeta) (eqs. 52, 84, Gamma form)."""
    rho, b, a = c["rho"], c["b"], c["a"]
    # d/dt of Gamma: Gamma is linear in u_N and beta_dot, with b and a fixed.
    acc = dict(c, u_N=c["u_N_dot"], beta_dot=c["beta_ddot"])
    g = gammas(acc)

    def part(keys, arm):
        return rho * b * quad(lambda z: sum(circulation(g[k], z) for k in keys) * arm(z), -1, 1,
                              epsabs=1e-12, limit=200)[0]

    FND = part(("TD", "RD"), lambda z: 1.0)
    MD = part(("TD", "RD"), lambda z: b * (a - z))
    FNK = part(("TK", "RK"), lambda z: 1.0)
    MK = part(("TK", "RK"), lambda z: b * (a - z))
    kw = dict(u_N=c["u_N"], u_N_dot=c["u_N_dot"], beta_dot=c["beta_dot"], beta_ddot=c["beta_ddot"], b=b, a=a, rho=rho)
    fn, _, m = S.added_mass_dirichlet(**kw)
    scale = rho * b * b * (abs(c["u_N_dot"]) + b * abs(c["beta_ddot"]))
    assert fn == pytest.approx(FND, abs=1e-8 * scale)
    assert m == pytest.approx(MD, abs=1e-8 * scale * b)
    fn, fp, m = S.added_mass_kutta(**kw)
    assert fn == pytest.approx(FNK, abs=1e-8 * scale)
    assert m == pytest.approx(MK, abs=1e-8 * scale * b)  # eq. (92) with the errata's (2a - 1/2)


def test_small_angle_lift_slope_and_no_drag():
    """Steady flat plate: lift 2 pi sin(alpha) (2 pi alpha for small alpha) per unit span, zero drag (d'Alembert)."""
    rho, U, b = 1.0, 1.0, 0.5  # chord 1 m, so C_L = L / (rho U^2 / 2)
    for alpha in (1e-4, 0.01, 0.1, 0.5, 1.0):
        for a in (-0.5, 0.0, 0.3):
            FN, FP, _ = S.quasi_steady(u_P=U * math.cos(alpha), u_N=U * math.sin(alpha), beta_dot=0.0,
                                       b=b, a=a, rho=rho)
            lift = FN * math.cos(alpha) + FP * math.sin(alpha)
            drag = FN * math.sin(alpha) - FP * math.cos(alpha)
            assert lift / (0.5 * rho * U * U) == pytest.approx(2 * math.pi * math.sin(alpha), rel=1e-12)
            assert abs(drag) < 1e-12
    alpha = 1e-4
    FN, _, _ = S.quasi_steady(u_P=math.cos(alpha), u_N=math.sin(alpha), beta_dot=0.0, b=b, a=0.0, rho=rho)
    assert FN / 0.5 == pytest.approx(2 * math.pi * alpha, rel=1e-8)


def test_quarter_chord_centre_of_pressure():
    for a in (-0.7, -0.2, 0.4):
        FN, _, M = S.quasi_steady(u_P=3.0, u_N=0.7, beta_dot=0.0, b=0.1, a=a, rho=1.2)
        zeta = a - M / (FN * 0.1)
        assert zeta == pytest.approx(-0.5, abs=1e-12)


def test_added_mass_of_a_plate_accelerating_normal_to_itself():
    """A plate accelerating at A normal to itself feels -pi rho b^2 A per unit span (potential flow)."""
    rho, b, A = 1000.0, 0.05, 3.0
    FN, FP, M = S.added_mass_dirichlet(u_N=0.0, u_N_dot=-A, beta_dot=0.0, beta_ddot=0.0, b=b, a=0.0, rho=rho)
    assert FN == pytest.approx(-math.pi * rho * b * b * A, rel=1e-14)
    assert FP == 0.0 and M == 0.0  # at mid-chord hinge: no moment


@pytest.mark.parametrize("a", [-0.6, -0.25, 0.0, 0.35])
def test_theodorsen_with_C_equal_one(a):
    """Quasi-steady + Dirichlet added mass = Theodorsen's lift and moment with C(k) = 1.

    Theodorsen (1935), NACA Report 496; Leishman, Principles of Helicopter
    Aerodynamics, Ch. 10: h positive down, alpha nose up, moment about the
    elastic axis at a semichords, here at alpha = 0 with alpha_dot, alpha_ddot.
    """
    rho, b, U = 1.225, 0.15, 12.0
    for hd, hdd, ad, add in RNG.uniform(-3, 3, size=(5, 4)):
        u_N = hd  # fluid moves up relative to a wing moving down
        u_N_dot = hdd + U * ad  # eq. (62): du_V/dt cos0 + beta_dot u_P
        FNQ, _, MQ = S.quasi_steady(u_P=U, u_N=u_N, beta_dot=ad, b=b, a=a, rho=rho)
        FNA, _, MA = S.added_mass_dirichlet(u_N=u_N, u_N_dot=u_N_dot, beta_dot=ad, beta_ddot=add, b=b, a=a, rho=rho)
        w = hd + b * (0.5 - a) * ad
        L_th = math.pi * rho * b * b * (hdd + U * ad - b * a * add) + 2 * math.pi * rho * U * b * w
        M_th = (math.pi * rho * b * b * (b * a * hdd - U * b * (0.5 - a) * ad - b * b * (0.125 + a * a) * add)
                + 2 * math.pi * rho * U * b * b * (a + 0.5) * w)
        assert FNQ + FNA == pytest.approx(L_th, rel=1e-12, abs=1e-12)
        assert MQ + MA == pytest.approx(M_th, rel=1e-12, abs=1e-12)


def test_polhamus_rotates_the_suction_with_sweep():
    kw = dict(u_N=0.8, beta_dot=0.0, b=0.05, a=-0.3, rho=880.0)
    suction = S.leading_edge_suction(**kw)
    for phi in (0.0, 0.5, -2.0):
        FN, FP, M = S.polhamus(phi=phi, **kw)
        assert FP == pytest.approx(-suction)
        assert FN == pytest.approx(suction * math.sqrt(1 + phi * phi))
        assert M == pytest.approx(FN * 0.05 * (-0.3 + 0.5))  # acts at the quarter chord by default
    FN, _, _ = S.polhamus(phi=0.0, **dict(kw, u_N=-0.8))
    assert FN == pytest.approx(-suction)  # T_P follows the flow round the LE
    # Turn direction options differ when the pitch rate moves the LE flow.
    kw2 = dict(u_N=0.1, beta_dot=-2.0, b=0.05, a=-0.3, rho=1.0, phi=0.0)  # u_Nm = 0.07 > 0, u_Nl = 0.17
    kw3 = dict(kw2, beta_dot=3.0)  # u_Nm = 0.145, u_Nl = 0.1 - 0.105 < 0
    assert S.polhamus(**kw3)[0] > 0
    assert S.polhamus(**kw3, turn=S.TurnDirection.LEADING_EDGE)[0] < 0
    assert S.polhamus(**kw2, turn=S.TurnDirection.HINGE)[0] > 0


def _all_components(c, sign=1.0):
    """Every component function, with the normal-side quantities multiplied by ``sign``."""
    m = dict(c, u_N=sign * c["u_N"], beta_dot=sign * c["beta_dot"], u_N_dot=sign * c["u_N_dot"],
             beta_ddot=sign * c["beta_ddot"])
    qs = {k: m[k] for k in ("u_P", "u_N", "beta_dot", "b", "a", "rho")}
    am = {k: m[k] for k in ("u_N", "u_N_dot", "beta_dot", "beta_ddot", "b", "a", "rho")}
    pol = {k: m[k] for k in ("u_N", "beta_dot", "b", "a", "rho")}
    out = {}
    for suction in S.Suction:
        out[f"qs-{suction.value}"] = S.quasi_steady(**qs, suction=suction)
        out[f"amd-{suction.value}"] = S.added_mass_dirichlet(**am, suction=suction)
        out[f"pol-{suction.value}"] = S.polhamus(**pol, phi=0.3, suction=suction)
    out["amk"] = S.added_mass_kutta(**am)
    return out


@pytest.mark.parametrize("c", CASES)
def test_mirrored_kinematics_give_mirrored_loads(c):
    """Reflecting the flow through the chord line flips F_N and M and keeps F_P."""
    base, mirror = _all_components(c), _all_components(c, sign=-1.0)
    for name in base:
        FN, FP, M = base[name]
        FNm, FPm, Mm = mirror[name]
        assert FNm == pytest.approx(-FN, rel=1e-13, abs=1e-13), name
        assert FPm == pytest.approx(FP, rel=1e-13, abs=1e-13), name
        assert Mm == pytest.approx(-M, rel=1e-13, abs=1e-13), name


def test_zero_density_gives_zero_loads():
    for name, loads in _all_components(dict(CASES[0], rho=0.0)).items():
        assert all(v == 0.0 for v in loads), name
