"""Planform geometry, strips and shape parameters against independent integrals."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from flapsim.wing import GeometryError, Planform, Wing


def test_drosophila_outline_matches_published_figures():
    """Area 2.66 mm^2, mean chord 0.8854 mm, r2 = 0.580, r3 = 0.618 (the public Drosophila wing-shape data set this outline transcribes).

    The published figures are given to 3-4 digits, hence the 0.2 % tolerance.
    r2, r3 are radii of gyration of area about the wing base, over the wing length 3.004 mm.
    """
    R_fly = (0.3289 + 3.004) * 1e-3
    pf = Planform.drosophila(R=R_fly)
    assert pf.r_root == pytest.approx(0.3289e-3, rel=1e-12)
    area = pf.area()
    assert area == pytest.approx(2.66e-6, rel=2e-3)
    L = pf.R - pf.r_root
    assert area / L == pytest.approx(0.8854e-3, rel=2e-3)
    f = lambda n: quad(lambda r: float(pf.chord(r)) * (r - pf.r_root) ** n, pf.r_root, pf.R, limit=200)[0]
    assert math.sqrt(f(2) / area) / L == pytest.approx(0.580, rel=2e-3)
    assert (f(3) / area) ** (1 / 3) / L == pytest.approx(0.618, rel=2e-3)


def test_scaling_keeps_the_shape():
    small = Wing.from_planform(Planform.drosophila(R=3.3329e-3), 16)
    big = Wing.from_planform(Planform.drosophila(R=0.25), 16)
    np.testing.assert_allclose(big.b / big.R, small.b / small.R, rtol=1e-12)
    np.testing.assert_allclose(big.a, small.a, rtol=1e-12, atol=1e-14)
    sp_s, sp_b = small.shape_parameters(), big.shape_parameters()
    assert sp_b.b1r2 == pytest.approx(sp_s.b1r2, rel=1e-10)


@pytest.mark.parametrize("r0", [0.0, 0.2])
def test_rectangle_shape_parameters_closed_form(r0):
    """Constant chord: b/B = 1 on [r0, 1], so b_m r_n = (1 - r0^(n+1))/(n+1)."""
    w = Wing.from_planform(Planform.rectangle(R=1.0, chord=0.2, r_root=r0, a=-0.3), 5)
    sp = w.shape_parameters()
    for name in ("b1r2", "b2r1", "b3r0", "b1r3", "b2r2", "b3r1", "b4r0"):
        n = int(name[3])
        assert getattr(sp, name) == pytest.approx((1 - r0 ** (n + 1)) / (n + 1), rel=1e-12)
    assert sp.b1r2P == pytest.approx(sp.b1r2, rel=1e-12)  # no sweep
    np.testing.assert_allclose(w.a, -0.3)
    assert sp.B == pytest.approx(0.1)


def test_ellipse_shape_parameters_against_scipy_quad():
    R, cmax, r0, a = 0.07, 0.027, 0.01, -0.25
    pf = Planform.ellipse(R=R, max_chord=cmax, r_root=r0, a=a)
    sp = Wing.from_planform(pf, 10).shape_parameters()
    half, mid = (R - r0) / 2, (R + r0) / 2
    bB = lambda r: math.sqrt(max(0.0, 1 - ((r - mid) / half) ** 2))
    dle = lambda r: (1 + a) * 0.5 * cmax * ((r - mid) / half) / math.sqrt(1 - ((r - mid) / half) ** 2) / half
    for m, n in [(1, 2), (2, 1), (3, 0), (1, 3), (2, 2), (3, 1), (4, 0)]:
        ref = quad(lambda r: bB(r) ** m * (r / R) ** n, r0, R, limit=200)[0] / R
        assert getattr(sp, f"b{m}r{n}") == pytest.approx(ref, rel=1e-7)
    for m, n in [(1, 2), (2, 1), (3, 0)]:
        ref = quad(lambda r: bB(r) ** m * (r / R) ** n * math.sqrt(1 + dle(r) ** 2), r0, R, limit=400)[0] / R
        assert getattr(sp, f"b{m}r{n}P") == pytest.approx(ref, rel=1e-5)
    assert sp.B == pytest.approx(cmax / 2, rel=1e-6)


def test_sweep_factor_is_the_leading_edge_slope():
    for pf in (Planform.ellipse(R=1.0, max_chord=0.3, r_root=0.1, a=-0.4), Planform.drosophila(R=0.25)):
        r = np.linspace(pf.r_root + 0.05 * pf.R, pf.R * 0.95, 25)
        h = 1e-6 * pf.R
        fd = (pf.x_le(r + h) - pf.x_le(r - h)) / (2 * h)
        np.testing.assert_allclose(pf.dx_le(r), fd, rtol=1e-5, atol=1e-7)


def test_tabulated_edges_converge_to_the_analytic_shape():
    exact = Wing.from_planform(Planform.ellipse(R=1.0, max_chord=0.3, a=-0.2), 8).shape_parameters()
    errs = []
    for m in (50, 200, 800):
        th = np.linspace(0, math.pi, m)
        r = 0.5 * (1 - np.cos(th))
        pf = Planform.ellipse(R=1.0, max_chord=0.3, a=-0.2)
        tab = Planform.from_edges(r, pf.x_le(r), pf.x_te(r))
        errs.append(abs(Wing.from_planform(tab, 8).shape_parameters().b1r2 - exact.b1r2))
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 1e-5


def test_strips_cover_the_active_span():
    pf = Planform.drosophila(R=0.25)
    w = Wing.from_planform(pf, 40, r_inactive=0.06)
    assert w.r_active == 0.06
    assert w.dr.sum() == pytest.approx(0.25 - 0.06)
    assert w.area == pytest.approx(pf.area(r_min=0.06), rel=2e-3)
    wc = Wing.from_planform(pf, 40, r_inactive=0.06, spacing="cosine")
    assert wc.dr.sum() == pytest.approx(0.25 - 0.06)
    assert wc.dr[0] < wc.dr[20]
    assert np.all((w.a >= -1) & (w.a <= 1))


@pytest.mark.parametrize(
    "build, words",
    [
        (lambda: Planform.rectangle(R=1.0, chord=0.0), "chord"),
        (lambda: Planform.rectangle(R=1.0, chord=-1.0), "chord"),
        (lambda: Planform.rectangle(R=1.0, chord=0.1, a=1.5), "hinge position a"),
        (lambda: Planform.rectangle(R=0.1, chord=0.1, r_root=0.2), "larger than the root offset"),
        (lambda: Planform.ellipse(R=0.1, max_chord=0.02, r_root=0.1), "larger than the root offset"),
        (lambda: Wing.from_planform(Planform.rectangle(R=1.0, chord=0.1), 0), "n_strips"),
        (lambda: Wing.from_planform(Planform.rectangle(R=1.0, chord=0.1), 2.5), "n_strips"),
        (lambda: Wing.from_planform(Planform.rectangle(R=1.0, chord=0.1), 4, r_inactive=2.0), "inactive root"),
        (lambda: Planform.from_edges([0, 0.5, 1.0], [0, 0.1, 0], [0, 0.05, 0]), "non-positive chord"),
        (lambda: Planform.from_edges([0, 0.5, 0.4], [0, -0.1, 0], [0, 0.05, 0]), "increase strictly"),
        (lambda: Planform.from_edges([0, 1.0], [0, float("nan")], [0, 1]), "non-finite"),
        (lambda: Wing.from_planform(Planform.from_edges([0, 0.5, 1.0], [0.01, 0.02, 0.03], [0.05, 0.1, 0.06]), 4),
         "hinge outside the chord"),
    ],
)
def test_bad_geometry_is_rejected_with_a_clear_message(build, words):
    with pytest.raises(GeometryError, match=words):
        build()
