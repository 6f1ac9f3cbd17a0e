"""Per-strip forces of the indicial-Polhamus model: quasi-steady, added mass, Polhamus.

Pure functions of numpy arrays (any common shape, usually ``(n_strips,)``);
every result is *per metre of span*: forces in N/m, moments in N m/m.

Conventions (paper Appendix A, with the errata's reading):

* chordwise coordinate zeta in [-1, 1]: LE at -1, TE at +1, hinge at ``a``;
* ``u_P``, ``u_N``: velocity of the fluid relative to the wing at the hinge,
  parallel to the chord towards the TE and normal to it towards the wing's
  upper side, m/s;
* ``beta_dot``: pitch rate, rad/s, positive pitching up (LE up), so that the
  fluid normal velocity at zeta is ``u_NE = u_N + b*beta_dot*(zeta - a)``
  (eq. 124);
* forces: ``F_N`` normal towards the upper side, ``F_P`` parallel towards the
  LE; moment ``M`` about the hinge, positive pitching up (A.3, A.4).

Derived velocities (eqs. 125-128): ``u_Nm = u_N - b beta_dot a`` (mid-chord),
``u_Nr = u_N + b beta_dot (1/2 - a)`` (3/4 chord), ``u_Nl = u_N - b beta_dot (1 + a)``
(leading edge).
"""

from __future__ import annotations

import enum
import math

import numpy as np

__all__ = [
    "Suction",
    "TurnDirection",
    "quasi_steady",
    "leading_edge_suction",
    "polhamus",
    "added_mass_dirichlet",
    "added_mass_kutta",
    "point_force_moment",
]

PI = math.pi


class Suction(enum.Enum):
    """How the leading-edge suction (parallel force) is booked (errata A1).

    ``EXACT``: the wakeless leading-edge suction ``2 pi rho b u_Nm^2`` is the
    whole quasi-steady parallel force (the LE singularity gives exactly this,
    errata eqs. 17-18); the Dirichlet parallel added-mass force of eq. (76) is
    then already inside it and is not counted again; the Polhamus analogy
    rotates all of it.

    ``PAPER``: the paper's bookkeeping: quasi-steady ``F_PQ = 2 pi rho b u_Nr u_Nm``
    (eq. 24) plus Sedov's ``F_PAD`` (eq. 76) in the added mass; the Polhamus
    analogy rotates ``F_PQ`` only.  Use it to reproduce the paper's Figs. 9-32.
    The two agree in total parallel force with Polhamus off.
    """

    EXACT = "exact"
    PAPER = "paper"


class TurnDirection(enum.Enum):
    """Which normal velocity sets the side the Polhamus force turns to (T_P, eq. 102).

    ``MIDCHORD`` (default, errata A2): sign of ``u_Nm``, the sign of the
    leading-edge singularity coefficient ``4 b u_Nm`` of the wakeless solution.
    ``LEADING_EDGE``: sign of ``u_Nl``, the literal reading of the paper's text.
    ``HINGE``: sign of ``u_N``.
    """

    MIDCHORD = "midchord"
    LEADING_EDGE = "leading_edge"
    HINGE = "hinge"


def _u_Nm(u_N, beta_dot, b, a):
    return u_N - b * beta_dot * a  # eq. (126)


def _u_Nr(u_N, beta_dot, b, a):
    return u_N + b * beta_dot * (0.5 - a)  # eq. (127)


def leading_edge_suction(*, u_N, beta_dot, b, a, rho, suction: Suction = Suction.EXACT):
    """Quasi-steady parallel force towards the LE per unit span, N/m.

    ``EXACT``: ``2 pi rho b u_Nm^2`` (errata to eqs. 17-18, 24);
    ``PAPER``: ``2 pi rho b u_Nr u_Nm`` (eq. 24).
    """
    u_Nm = _u_Nm(u_N, beta_dot, b, a)
    if suction is Suction.EXACT:
        return 2.0 * PI * rho * b * u_Nm * u_Nm
    return 2.0 * PI * rho * b * _u_Nr(u_N, beta_dot, b, a) * u_Nm


def quasi_steady(*, u_P, u_N, beta_dot, b, a, rho, suction: Suction = Suction.EXACT):
    """Wakeless quasi-steady loads of a thin flat strip with the rotational terms kept.

    Returns ``(F_N, F_P, M)`` per unit span (N/m, N/m, N m/m):

    * ``F_N = 2 pi rho b u_P u_Nr`` -- eq. (23), the Kutta-Joukowski parts (19)-(20);
      the Dirichlet parts carry no net normal force.
    * ``F_P`` -- the leading-edge suction, see :func:`leading_edge_suction`.
    * ``M = pi rho b^2 u_P [u_N (1 + 2a) - 2 beta_dot b a^2]`` -- eq. (44) with the
      errata correction (-2 beta_dot b a^2, the sum of (41) and (43)).  With
      ``beta_dot = 0`` the normal force acts at the quarter chord.
    """
    u_Nr = _u_Nr(u_N, beta_dot, b, a)
    F_N = 2.0 * PI * rho * b * u_P * u_Nr
    F_P = leading_edge_suction(u_N=u_N, beta_dot=beta_dot, b=b, a=a, rho=rho, suction=suction)
    M = PI * rho * b * b * u_P * (u_N * (1.0 + 2.0 * a) - 2.0 * beta_dot * b * a * a)
    return F_N, F_P, M


def point_force_moment(F_N, *, b, a, zeta):
    """Hinge moment (N m/m) of a normal force ``F_N`` applied at chordwise point ``zeta``.

    Arm ``b (a - zeta)``: a force ahead of the hinge pitches the wing up.
    """
    return F_N * b * (a - zeta)


def polhamus(
    *,
    u_N,
    beta_dot,
    b,
    a,
    phi,
    rho,
    suction: Suction = Suction.EXACT,
    turn: TurnDirection = TurnDirection.MIDCHORD,
    zeta: float = -0.5,
):
    """The Polhamus leading-edge suction analogy with sweep (paper Section 5).

    The quasi-steady suction ``F_PQ`` is removed (``F_PP = -F_PQ``, eq. 101) and
    the leading-edge suction ``F_S = F_PQ sqrt(1 + phi^2)`` (eq. 100, phi the
    sweep factor dx_LE/dr) becomes a normal force on the side given by T_P
    (eq. 102).  With ``Suction.EXACT`` ``F_PQ >= 0`` and T_P carries the side;
    with ``Suction.PAPER`` the literal eq. (102), ``F_PQ sqrt(1+phi^2) T_P``, is used,
    which can turn the force the wrong way when u_Nr and u_Nm differ in sign
    (errata A1).

    The paper gives no chordwise point for this force (errata A10); it acts at
    ``zeta`` (default -0.5, the quarter chord; -1 is the leading edge).

    Returns ``(F_N, F_P, M)`` per unit span.
    """
    F_PQ = leading_edge_suction(u_N=u_N, beta_dot=beta_dot, b=b, a=a, rho=rho, suction=suction)
    if turn is TurnDirection.MIDCHORD:
        v = _u_Nm(u_N, beta_dot, b, a)
    elif turn is TurnDirection.LEADING_EDGE:
        v = u_N - b * beta_dot * (1.0 + a)  # eq. (125)
    else:
        v = u_N
    T_P = np.sign(v)
    F_N = F_PQ * np.sqrt(1.0 + phi * phi) * T_P
    return F_N, -F_PQ, point_force_moment(F_N, b=b, a=a, zeta=zeta)


def added_mass_dirichlet(*, u_N, u_N_dot, beta_dot, beta_ddot, b, a, rho, suction: Suction = Suction.EXACT):
    """Dirichlet (non-circulatory, zero net circulation) added-mass loads per unit span.

    ``u_N_dot`` is the rate of change of ``u_N`` in the wing frame, m/s^2: with
    the stroke-frame accelerations, ``u_N_dot = du_H/dt S_beta + du_V/dt C_beta +
    beta_dot u_P`` (eq. 62 with the errata's coefficient 1, not 2).
    ``beta_ddot`` is the pitch acceleration, rad/s^2.

    * ``F_N = pi rho b^2 (u_N_dot - beta_ddot b a)`` -- eqs. (65)-(67);
    * ``F_P = -pi rho b^2 beta_dot u_Nm`` -- Sedov's eq. (76), only with
      ``Suction.PAPER`` (with ``EXACT`` it is part of the leading-edge suction);
    * ``M = pi rho b^3 a u_N_dot - pi rho b^4 beta_ddot (a^2 + 1/8)`` -- eqs. (86), (88).

    The normal force is that of the mid-chord acceleration, and the moment is
    that of this force at mid-chord plus the couple ``-pi rho b^4 beta_ddot/8``.
    """
    F_N = PI * rho * b * b * (u_N_dot - beta_ddot * b * a)
    if suction is Suction.PAPER:
        F_P = -PI * rho * b * b * beta_dot * _u_Nm(u_N, beta_dot, b, a)
    else:
        F_P = np.zeros_like(F_N)
    M = PI * rho * b**3 * a * u_N_dot - PI * rho * b**4 * beta_ddot * (a * a + 0.125)
    return F_N, F_P, M


def added_mass_kutta(*, u_N, u_N_dot, beta_dot, beta_ddot, b, a, rho):
    """Kutta-Joukowski added-mass loads per unit span (the K parts of Section 4).

    * ``F_N = 2 pi rho b^2 (u_N_dot + beta_ddot b (1/2 - a))`` -- eqs. (68)-(70),
      the 3/4-chord acceleration;
    * ``F_P = -2 pi rho b^2 beta_dot u_Nr`` -- eq. (77);
    * ``M = pi rho b^3 (2a - 1/2) (u_N_dot + beta_ddot b (1/2 - a))`` -- eq. (90) and
      eq. (92) with the errata's factor (2a - 1/2): the normal force acts at
      zeta = 1/4.

    The fraction of this part that a model keeps (1 by theory, 1/2 the paper's
    best fit, Fig. 22) is applied by the caller.
    """
    acc_r = u_N_dot + beta_ddot * b * (0.5 - a)
    F_N = 2.0 * PI * rho * b * b * acc_r
    F_P = -2.0 * PI * rho * b * b * beta_dot * _u_Nr(u_N, beta_dot, b, a)
    M = PI * rho * b**3 * (2.0 * a - 0.5) * acc_r
    return F_N, F_P, M
