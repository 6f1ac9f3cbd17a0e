"""Whole-wing loads from wing shape parameters (paper Sections 3.8, 3.10, 4.10, 5.5).

For a wing whose root is fixed, whose hinge position ``a`` is the same on every
strip and whose strips all see the same pitch motion, every hinge velocity
scales with the radius: ``u = r u_T`` (eq. 129, r normalised by R).  The strip
integrals then reduce to the tip kinematics times the shape parameters
``b_m r_n`` of :class:`flapsim.wing.ShapeParameters`.  These closed forms are
the fast path of the paper; flapsim integrates strip by strip (which also
handles a varying ``a``, per-strip T_P and a moving root, errata A12), and the
tests check the strip sums against these forms.

Arguments: ``u_PT``, ``u_NT`` (m/s) and ``u_NT_dot`` (m/s^2) at the tip on the
hinge line; ``beta_dot`` (rad/s), ``beta_ddot`` (rad/s^2); ``a`` in semichords;
``rho`` in kg/m^3; ``sp`` the shape parameters (``sp.R`` and ``sp.B`` in m).
Forces are in N, moments in N m.  The corrected equations are used; the
errata item is named at each.
"""

from __future__ import annotations

import math

from ..wing import ShapeParameters
from .strip import Suction

__all__ = ["quasi_steady_wing", "added_mass_wing", "polhamus_wing", "quasi_steady_root_moment"]

PI = math.pi


def _suction_terms(u_NT, beta_dot, a, B, sp: ShapeParameters, suction: Suction, swept: bool):
    """Bracket of the parallel force: R B [...] terms with (un)swept shape parameters."""
    b1r2, b2r1, b3r0 = (sp.b1r2P, sp.b2r1P, sp.b3r0P) if swept else (sp.b1r2, sp.b2r1, sp.b3r0)
    if suction is Suction.EXACT:
        # errata (36): 2 pi rho R B [u_NT^2 b1r2 - 2 a B bd u_NT b2r1 + a^2 B^2 bd^2 b3r0]
        return u_NT**2 * b1r2 - 2.0 * a * B * beta_dot * u_NT * b2r1 + a * a * B * B * beta_dot**2 * b3r0
    # errata (36), paper bookkeeping: last term B^2 bd^2 (a^2 - a/2) b3r0
    return u_NT**2 * b1r2 + u_NT * B * beta_dot * (0.5 - 2.0 * a) * b2r1 + B * B * beta_dot**2 * (a * a - 0.5 * a) * b3r0


def quasi_steady_wing(*, u_PT, u_NT, beta_dot, a, rho, sp: ShapeParameters, suction=Suction.EXACT):
    """Quasi-steady ``(F_NQW, F_PQW, M_betaQW)`` of the whole wing.

    ``F_NQW = 2 pi rho R B u_PT [u_NT b1r2 + beta_dot B (1/2 - a) b2r1]`` (eq. 35);
    ``F_PQW`` from errata (36) in either bookkeeping;
    ``M_betaQW = pi rho R B^2 u_PT [u_NT (1 + 2a) b2r2 - 2 beta_dot B a^2 b3r1]``
    (eq. 47 with the errata's factor 2).
    """
    R, B = sp.R, sp.B
    F_N = 2.0 * PI * rho * R * B * u_PT * (u_NT * sp.b1r2 + beta_dot * B * (0.5 - a) * sp.b2r1)
    F_P = 2.0 * PI * rho * R * B * _suction_terms(u_NT, beta_dot, a, B, sp, suction, swept=False)
    M = PI * rho * R * B * B * u_PT * (u_NT * (1.0 + 2.0 * a) * sp.b2r2 - 2.0 * beta_dot * B * a * a * sp.b3r1)
    return F_N, F_P, M


def quasi_steady_root_moment(*, u_PT, u_NT, beta_dot, beta, a, rho, sp: ShapeParameters, suction=Suction.EXACT):
    """Root moments ``(M_VQW, M_HQW)`` = R^2 int (F_VQ, F_HQ) r dr, N m (eqs. 45-46, errata).

    Built from the r-weighted normal and parallel integrals and resolved with
    eqs. (130)-(131); with ``Suction.PAPER`` this is the errata's corrected
    (45) and (46) (sign of both S_beta terms, and F_HQ in 46).
    """
    R, B = sp.R, sp.B
    M_N = 2.0 * PI * rho * R * R * B * u_PT * (u_NT * sp.b1r3 + beta_dot * B * (0.5 - a) * sp.b2r2)
    if suction is Suction.EXACT:
        par = u_NT**2 * sp.b1r3 - 2.0 * a * B * beta_dot * u_NT * sp.b2r2 + a * a * B * B * beta_dot**2 * sp.b3r1
    else:
        par = u_NT**2 * sp.b1r3 + u_NT * B * beta_dot * (0.5 - 2.0 * a) * sp.b2r2 + B * B * beta_dot**2 * (a * a - 0.5 * a) * sp.b3r1
    M_P = 2.0 * PI * rho * R * R * B * par
    c, s = math.cos(beta), math.sin(beta)
    return M_N * c + M_P * s, -M_N * s + M_P * c


def added_mass_wing(*, u_NT, u_NT_dot, beta_dot, beta_ddot, a, rho, sp: ShapeParameters, suction=Suction.EXACT):
    """Added-mass loads of the whole wing, ``((F_N, F_P, M)_D, (F_N, F_P, M)_K)``.

    Dirichlet: ``F_NADW = pi rho R B^2 (u_NT_dot b2r1 - beta_ddot B a b3r0)``
    (the N part of errata (95)-(96), which add the missing R);
    ``F_PADW = -pi rho R B^2 beta_dot (u_NT b2r1 - beta_dot B a b3r0)`` (paper
    bookkeeping only); ``M = pi rho R B^3 (a u_NT_dot b3r1 - B beta_ddot (a^2 + 1/8) b4r0)``.
    Kutta-Joukowski (full, fraction 1): ``F_NAKW = 2 pi rho R B^2 (u_NT_dot b2r1 +
    beta_ddot B (1/2 - a) b3r0)`` (errata (97)-(98)); ``F_PAKW = -2 pi rho R B^2
    beta_dot (u_NT b2r1 + beta_dot B (1/2 - a) b3r0)``; ``M = pi rho R B^3 (2a - 1/2)
    (u_NT_dot b3r1 + beta_ddot B (1/2 - a) b4r0)``.
    """
    R, B = sp.R, sp.B
    k = PI * rho * R * B * B
    FN_D = k * (u_NT_dot * sp.b2r1 - beta_ddot * B * a * sp.b3r0)
    FP_D = -k * beta_dot * (u_NT * sp.b2r1 - beta_dot * B * a * sp.b3r0) if suction is Suction.PAPER else 0.0
    M_D = k * B * (a * u_NT_dot * sp.b3r1 - B * beta_ddot * (a * a + 0.125) * sp.b4r0)
    FN_K = 2.0 * k * (u_NT_dot * sp.b2r1 + beta_ddot * B * (0.5 - a) * sp.b3r0)
    FP_K = -2.0 * k * beta_dot * (u_NT * sp.b2r1 + beta_dot * B * (0.5 - a) * sp.b3r0)
    M_K = k * B * (2.0 * a - 0.5) * (u_NT_dot * sp.b3r1 + beta_ddot * B * (0.5 - a) * sp.b4r0)
    return (FN_D, FP_D, M_D), (FN_K, FP_K, M_K)


def polhamus_wing(*, u_NT, beta_dot, a, rho, sp: ShapeParameters, T_P: float, suction=Suction.EXACT):
    """Polhamus loads of the whole wing, ``(F_NPW, F_PPW)``, for one turn direction ``T_P`` (+1 or -1).

    ``F_PPW = -F_PQW`` (eq. 104); ``F_NPW = T_P 2 pi rho R B [ ... ]_P`` with the
    swept shape parameters (eq. 106 with the errata: "+" signs, times T_P,
    limits 0..1 in 107-108).  Valid when T_P is the same on every strip.
    """
    R, B = sp.R, sp.B
    F_P = -2.0 * PI * rho * R * B * _suction_terms(u_NT, beta_dot, a, B, sp, suction, swept=False)
    F_N = T_P * 2.0 * PI * rho * R * B * _suction_terms(u_NT, beta_dot, a, B, sp, suction, swept=True)
    return F_N, F_P
