"""Wing planform geometry, spanwise strips and wing shape parameters.

A wing is a flat planform hinged on a straight pitch axis.  Coordinates, all in
metres, are taken in the wing frame:

* ``r``  -- radial distance from the stroke (flapping) axis along the pitch axis;
* ``x``  -- chordwise distance from the pitch axis, positive towards the
  trailing edge (TE).

The planform is given by its leading-edge (LE) and trailing-edge curves
``x_le(r) < x_te(r)`` for ``r_root <= r <= R``.  Each strip has the local
semichord ``b = (x_te - x_le)/2`` and the hinge position in semichords
``a = -(x_le + x_te)/(x_te - x_le)`` (paper Appendix A: the LE is at zeta = -1,
the TE at +1, the hinge at zeta = a).

The wing shape parameters of paper Section 3.8 are
``b_m r_n = int_0^1 (b/B)^m r^n dr`` with ``r`` normalised by the tip radius R
and ``B`` the maximum semichord; the swept (Polhamus) variants of eqs.
(107)-(108) carry the extra factor sqrt(1 + phi^2), phi = dx_LE/dr.  The
printed limits of (107)-(108) are -1..1; they must be 0..1 (errata, Section 5),
which is what is used here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

__all__ = ["GeometryError", "Planform", "Wing", "ShapeParameters"]

EdgeFunction = Callable[[np.ndarray], np.ndarray]


class GeometryError(ValueError):
    """A planform or wing discretisation is not physically valid."""


def _check_finite_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise GeometryError(f"{name} must be a positive finite number, got {value!r}")
    return value


# The public Drosophila melanogaster outline (a third-party transcription of a public Drosophila melanogaster wing-shape data set): leading and
# trailing edges as 6th-order polynomials in the radial coordinate X (mm) from
# the stroke axis, valid for 0.3289 <= X <= 3.3329 mm.  The polynomials give the
# edge ordinate in mm, positive towards the leading edge, measured from the line
# joining the wing root and tip (the hinge line of the paper's Fig. 7).  These
# reproduce the published area 2.66 mm^2, mean chord 0.8854 mm and radii of
# gyration r2 = 0.580, r3 = 0.618 (checked in tests/test_wing.py).
_DROSOPHILA_ROOT_MM = 0.3289
_DROSOPHILA_TIP_MM = 0.3289 + 3.004
_DROSOPHILA_LE_MM = (-0.08249, 0.9167, -4.04, 8.872, -10.06, 5.674, -0.413 - 0.636)
_DROSOPHILA_TE_MM = (-0.0333, 0.504, -2.795, 7.258, -8.769, 3.739, 0.1282 - 0.636)


@dataclasses.dataclass(frozen=True, eq=False)
class Planform:
    """The outline of a flat wing in the wing frame.

    Parameters
    ----------
    r_root : float
        Radius of the innermost point of the planform (root offset), m.
    R : float
        Tip radius, m.  Must be larger than ``r_root``.
    x_le, x_te : callable
        Chordwise positions of the leading and trailing edge, m, as vectorised
        functions of the radius r (m).  Positive towards the TE, zero on the
        pitch axis.
    dx_le : callable
        Derivative d x_le / d r (dimensionless): the sweep factor phi of paper
        Section 5.3, positive when the leading edge is swept back.
    name : str
        A label for messages and logs.
    breakpoints : tuple of float
        Radii where the edges have a kink (tabulated outlines), m; quadrature
        splits there.
    """

    r_root: float
    R: float
    x_le: EdgeFunction
    x_te: EdgeFunction
    dx_le: EdgeFunction
    name: str = "custom"
    breakpoints: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.r_root) and self.r_root >= 0.0):
            raise GeometryError(f"planform '{self.name}': root offset r_root must be >= 0, got {self.r_root!r}")
        if not (math.isfinite(self.R) and self.R > self.r_root):
            raise GeometryError(
                f"planform '{self.name}': tip radius R ({self.R!r} m) must be larger than "
                f"the root offset r_root ({self.r_root!r} m)"
            )

    # -- constructors -------------------------------------------------------
    @classmethod
    def from_edges(cls, r, x_le, x_te, *, name: str = "tabulated") -> "Planform":
        """A planform from tabulated edges, linearly interpolated.

        ``r`` (m) must increase strictly; ``x_le`` and ``x_te`` (m) are the edge
        positions at those radii, positive towards the TE.  The chord
        ``x_te - x_le`` must be positive at every interior station; it may be
        zero at the first and last station (a pointed root or tip).
        """
        r = np.asarray(r, dtype=float)
        x_le = np.asarray(x_le, dtype=float)
        x_te = np.asarray(x_te, dtype=float)
        if r.ndim != 1 or r.size < 2:
            raise GeometryError(f"planform '{name}': r needs at least two stations, got shape {r.shape}")
        if x_le.shape != r.shape or x_te.shape != r.shape:
            raise GeometryError(
                f"planform '{name}': x_le {x_le.shape} and x_te {x_te.shape} must have the shape of r {r.shape}"
            )
        for label, arr in (("r", r), ("x_le", x_le), ("x_te", x_te)):
            if not np.all(np.isfinite(arr)):
                raise GeometryError(f"planform '{name}': {label} contains a non-finite value")
        if np.any(np.diff(r) <= 0.0):
            raise GeometryError(f"planform '{name}': r must increase strictly along the span")
        chord = x_te - x_le
        if np.any(chord < 0.0) or np.any(chord[1:-1] <= 0.0):
            i = int(np.argmin(chord)) if np.any(chord < 0.0) else 1 + int(np.argmin(chord[1:-1]))
            raise GeometryError(
                f"planform '{name}': non-positive chord {chord[i]:.6g} m at r = {r[i]:.6g} m "
                "(x_te must exceed x_le)"
            )
        slopes = np.diff(x_le) / np.diff(r)

        def le(q, r=r, x=x_le):
            return np.interp(q, r, x)

        def te(q, r=r, x=x_te):
            return np.interp(q, r, x)

        def dle(q, r=r, s=slopes):
            idx = np.clip(np.searchsorted(r, q, side="right") - 1, 0, s.size - 1)
            return s[idx]

        return cls(float(r[0]), float(r[-1]), le, te, dle, name=name, breakpoints=tuple(float(v) for v in r[1:-1]))

    @classmethod
    def rectangle(cls, *, R: float, chord: float, r_root: float = 0.0, a: float = -0.5) -> "Planform":
        """A rectangular planform of constant ``chord`` (m) with the hinge at ``a`` semichords."""
        c = _check_finite_positive("rectangle chord", chord)
        _check_hinge("rectangle", a)
        b = c / 2.0
        le, te = -b * (1.0 + a), b * (1.0 - a)
        return cls(
            float(r_root), float(R),
            lambda q: np.full(np.shape(q), le), lambda q: np.full(np.shape(q), te),
            lambda q: np.zeros(np.shape(q)), name="rectangle",
        )

    @classmethod
    def ellipse(cls, *, R: float, max_chord: float, r_root: float = 0.0, a: float = -0.5) -> "Planform":
        """An elliptic planform, pointed at root and tip, widest at mid-span.

        The chord is ``max_chord * sqrt(1 - e^2)`` with
        ``e = (2 r - r_root - R)/(R - r_root)``; the hinge is at ``a``
        semichords on every strip, so the pitch axis is a straight line.
        """
        cmax = _check_finite_positive("ellipse max_chord", max_chord)
        _check_hinge("ellipse", a)
        r0, R = float(r_root), float(R)
        half = (R - r0) / 2.0
        mid = (R + r0) / 2.0

        def b_of(q):
            e = np.clip((np.asarray(q, dtype=float) - mid) / half, -1.0, 1.0)
            return 0.5 * cmax * np.sqrt(1.0 - e * e)

        def dle(q):
            e = np.clip((np.asarray(q, dtype=float) - mid) / half, -1.0 + 1e-15, 1.0 - 1e-15)
            db = -0.5 * cmax * e / np.sqrt(1.0 - e * e) / half
            return -(1.0 + a) * db

        return cls(r0, R, lambda q: -(1.0 + a) * b_of(q), lambda q: (1.0 - a) * b_of(q), dle, name="ellipse")

    @classmethod
    def drosophila(cls, *, R: float, r_root: float | None = None) -> "Planform":
        """The public *Drosophila melanogaster* outline scaled to tip radius ``R`` (m).

        The outline (the same public data set: R = 3.004 mm wing length, root offset
        0.3289 mm, edges as 6th-order polynomials) is scaled uniformly so that
        the tip lies at ``R`` from the stroke axis; by default the root offset
        keeps the fly's ratio (0.3289/3.3329 of R).  The pitch axis is the
        straight line from root to tip, as in the paper's Fig. 7.  This is an
        approximation for Robofly, whose wing is a scaled fly wing of its own.
        """
        R = _check_finite_positive("drosophila R", R)
        scale = R / _DROSOPHILA_TIP_MM  # m per mm of the fly outline
        root_mm = _DROSOPHILA_ROOT_MM if r_root is None else float(r_root) / scale
        if not (_DROSOPHILA_ROOT_MM <= root_mm < _DROSOPHILA_TIP_MM):
            raise GeometryError(
                f"drosophila r_root must lie in [{_DROSOPHILA_ROOT_MM * scale:.6g}, {R:.6g}) m "
                f"for the outline scaled to R = {R:.6g} m, got {r_root!r}"
            )
        p_le = np.asarray(_DROSOPHILA_LE_MM)
        p_te = np.asarray(_DROSOPHILA_TE_MM)
        dp_le = np.polyder(p_le)
        # Root-to-tip chord line, so that the hinge passes through both end points.
        ends = np.array([_DROSOPHILA_ROOT_MM, _DROSOPHILA_TIP_MM])
        mids = 0.5 * (np.polyval(p_le, ends) + np.polyval(p_te, ends))
        slope = (mids[1] - mids[0]) / (ends[1] - ends[0])

        def line(X):
            return mids[0] + slope * (X - ends[0])

        # The fitted polynomials cross by a few micrometres at the very ends;
        # the chord is clipped at zero there so that the outline stays valid.
        def le(q):
            X = np.asarray(q, dtype=float) / scale
            up, lo = np.polyval(p_le, X), np.polyval(p_te, X)
            m = 0.5 * (up + lo)
            half = 0.5 * np.maximum(up - lo, 0.0)
            return -(m + half - line(X)) * scale

        def te(q):
            X = np.asarray(q, dtype=float) / scale
            up, lo = np.polyval(p_le, X), np.polyval(p_te, X)
            m = 0.5 * (up + lo)
            half = 0.5 * np.maximum(up - lo, 0.0)
            return -(m - half - line(X)) * scale

        def dle(q):
            X = np.asarray(q, dtype=float) / scale
            return -(np.polyval(dp_le, X) - slope)

        return cls(root_mm * scale, R, le, te, dle, name="drosophila")

    # -- queries ------------------------------------------------------------
    def chord(self, r) -> np.ndarray:
        """Local chord (m) at radius r (m)."""
        return np.asarray(self.x_te(r), dtype=float) - np.asarray(self.x_le(r), dtype=float)

    def _segments(self, lo: float, hi: float) -> list[tuple[float, float]]:
        cuts = [lo] + [p for p in self.breakpoints if lo < p < hi] + [hi]
        return list(zip(cuts[:-1], cuts[1:]))

    def integrate(self, fn: Callable[[np.ndarray], np.ndarray], lo: float, hi: float, order: int = 64) -> float:
        """Gauss-Legendre quadrature of ``fn(r)`` over [lo, hi], split at the breakpoints.

        Each segment is further split into 32 panels, so that the square-root
        behaviour of a rounded tip is integrated to about 1e-7 relative.
        """
        xg, wg = np.polynomial.legendre.leggauss(order)
        total = 0.0
        for a0, a1 in self._segments(lo, hi):
            edges = np.linspace(a0, a1, 33)
            h = 0.5 * np.diff(edges)
            c = 0.5 * (edges[1:] + edges[:-1])
            q = (c[:, None] + h[:, None] * xg[None, :]).ravel()
            total += float(np.sum(np.asarray(fn(q)).reshape(c.size, -1) * (h[:, None] * wg[None, :])))
        return total

    def area(self, r_min: float | None = None) -> float:
        """Planform area (m^2) outboard of ``r_min`` (default: the whole planform)."""
        lo = self.r_root if r_min is None else max(self.r_root, r_min)
        return self.integrate(self.chord, lo, self.R)


def _check_hinge(name: str, a: float) -> None:
    if not (math.isfinite(a) and -1.0 <= a <= 1.0):
        raise GeometryError(f"{name}: hinge position a must lie on the chord, -1 <= a <= 1, got {a!r}")


@dataclasses.dataclass(frozen=True)
class ShapeParameters:
    """Wing shape parameters b_m r_n = int_0^1 (b/B)^m r^n dr (paper Section 3.8).

    ``r`` is the radius normalised by the tip radius R, ``B`` the maximum
    semichord.  Names ending in ``P`` carry the sweep factor sqrt(1 + phi^2) of
    eqs. (107)-(108) (integrated over 0..1, errata Section 5).  The integrals
    cover the aerodynamically active span only (outboard of any inactive root).
    """

    B: float
    R: float
    b1r0: float
    b1r2: float
    b2r1: float
    b3r0: float
    b1r3: float
    b2r2: float
    b3r1: float
    b4r0: float
    b1r2P: float
    b2r1P: float
    b3r0P: float
    b1r3P: float
    b2r2P: float
    b3r1P: float


@dataclasses.dataclass(frozen=True, eq=False)
class Wing:
    """A planform cut into spanwise strips: the unit the aerodynamics work on.

    Build it with :meth:`Wing.from_planform`.  Arrays have shape ``(n_strips,)``.

    Attributes
    ----------
    planform : Planform
    r : ndarray
        Radius of each strip's centre on the pitch axis, m.
    dr : ndarray
        Strip widths, m.
    b : ndarray
        Local semichord, m.
    a : ndarray
        Hinge position in semichords (-1 LE, +1 TE).
    phi : ndarray
        Sweep factor dx_LE/dr (paper Section 5.3), dimensionless.
    r_active : float
        Innermost radius that produces force (the inactive root is inboard), m.
    """

    planform: Planform
    r: np.ndarray
    dr: np.ndarray
    b: np.ndarray
    a: np.ndarray
    phi: np.ndarray
    r_active: float

    @classmethod
    def from_planform(
        cls,
        planform: Planform,
        n_strips: int = 20,
        *,
        r_inactive: float = 0.0,
        spacing: str = "uniform",
    ) -> "Wing":
        """Cut ``planform`` into ``n_strips`` strips.

        Parameters
        ----------
        planform : Planform
        n_strips : int
            Number of spanwise strips, at least 1.
        r_inactive : float
            Radius (m) inboard of which the wing produces no force (Robofly's
            60 mm sensor root, paper Section 8.1).  Default 0.
        spacing : {"uniform", "cosine"}
            Uniform strip widths, or widths that shrink towards both ends of
            the active span (half-cosine), which resolves pointed tips better.
        """
        if isinstance(n_strips, bool) or not isinstance(n_strips, (int, np.integer)) or n_strips < 1:
            raise GeometryError(f"n_strips must be an integer >= 1, got {n_strips!r}")
        if not (math.isfinite(r_inactive) and r_inactive >= 0.0):
            raise GeometryError(f"r_inactive must be >= 0 m, got {r_inactive!r}")
        lo = max(planform.r_root, float(r_inactive))
        if lo >= planform.R:
            raise GeometryError(
                f"planform '{planform.name}': the inactive root ({r_inactive!r} m) covers the whole wing "
                f"(R = {planform.R!r} m)"
            )
        if spacing == "uniform":
            edges = np.linspace(lo, planform.R, int(n_strips) + 1)
        elif spacing == "cosine":
            edges = lo + (planform.R - lo) * 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, int(n_strips) + 1)))
        else:
            raise GeometryError(f"spacing must be 'uniform' or 'cosine', got {spacing!r}")
        r = 0.5 * (edges[1:] + edges[:-1])
        dr = np.diff(edges)
        x_le = np.asarray(planform.x_le(r), dtype=float)
        x_te = np.asarray(planform.x_te(r), dtype=float)
        chord = x_te - x_le
        bad = np.flatnonzero(~(chord > 0.0))
        if bad.size:
            i = int(bad[0])
            raise GeometryError(
                f"planform '{planform.name}': non-positive chord {chord[i]:.6g} m at strip {i} (r = {r[i]:.6g} m)"
            )
        b = 0.5 * chord
        a = -(x_le + x_te) / chord
        bad = np.flatnonzero(~((a >= -1.0) & (a <= 1.0)))
        if bad.size:
            i = int(bad[0])
            raise GeometryError(
                f"planform '{planform.name}': hinge outside the chord at strip {i} (r = {r[i]:.6g} m): "
                f"a = {a[i]:.6g} semichords, must lie in [-1, 1]"
            )
        phi = np.asarray(planform.dx_le(r), dtype=float)
        for label, arr in (("semichord", b), ("hinge", a), ("sweep", phi)):
            if not np.all(np.isfinite(arr)):
                raise GeometryError(f"planform '{planform.name}': non-finite {label} on a strip")
        for arr in (r, dr, b, a, phi):
            arr.setflags(write=False)
        return cls(planform, r, dr, b, a, phi, lo)

    @property
    def n_strips(self) -> int:
        return int(self.r.size)

    @property
    def R(self) -> float:
        """Tip radius, m."""
        return self.planform.R

    @property
    def x_le(self) -> np.ndarray:
        """LE position of each strip relative to the pitch axis, m (negative ahead of it)."""
        return -self.b * (1.0 + self.a)

    @property
    def x_te(self) -> np.ndarray:
        """TE position of each strip relative to the pitch axis, m."""
        return self.b * (1.0 - self.a)

    @property
    def area(self) -> float:
        """Area of the strips, m^2 (sum of 2 b dr)."""
        return float(np.sum(2.0 * self.b * self.dr))

    def max_semichord(self) -> float:
        """Maximum semichord B of the active planform, m (dense sampling)."""
        q = np.linspace(self.r_active, self.R, 4001)
        return float(0.5 * np.max(self.planform.chord(q)))

    def shape_parameters(self) -> ShapeParameters:
        """The shape parameters of paper Section 3.8 and eqs. (107)-(108), by quadrature of the planform."""
        pf = self.planform
        R = pf.R
        B = self.max_semichord()

        def sp(m: int, n: int, swept: bool) -> float:
            def f(q):
                bb = 0.5 * pf.chord(q) / B
                val = np.maximum(bb, 0.0) ** m * (q / R) ** n
                if swept:
                    val = val * np.sqrt(1.0 + np.asarray(pf.dx_le(q)) ** 2)
                return val

            return pf.integrate(f, self.r_active, R) / R

        names = {f.name for f in dataclasses.fields(ShapeParameters)} - {"B", "R"}
        values = {}
        for nm in names:
            swept = nm.endswith("P")
            core = nm[:-1] if swept else nm
            values[nm] = sp(int(core[1]), int(core[3]), swept)
        return ShapeParameters(B=B, R=R, **values)
