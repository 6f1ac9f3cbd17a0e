"""Strip sums of the model against the shape-parameter closed forms (fixed root, constant a)."""

import math

import numpy as np
import pytest

from flapsim import AeroConfig, Planform, StripKinematics, Suction, Wing, WingAero
from flapsim.aero import wing_integrals as WI

KIN = dict(theta=0.3, theta_dot=-1.7, theta_ddot=2.5, beta=0.9, beta_dot=1.3, beta_ddot=-4.0,
           psi=0.0, psi_dot=0.4, psi_ddot=-1.1)


def _tip(wing, kin):
    """Tip-hinge kinematics: the strip velocities divided by r/R (they scale with r, eq. 129)."""
    s = wing.r / wing.R
    return dict(u_PT=float(kin.u_P[-1] / s[-1]), u_NT=float(kin.u_N[-1] / s[-1]),
                u_NT_dot=float(kin.u_N_dot[-1] / s[-1]))


@pytest.mark.parametrize("suction", list(Suction))
def test_strip_sums_converge_to_the_wing_integrals(suction):
    pf = Planform.ellipse(R=0.25, max_chord=0.08, r_root=0.02, a=-0.3)
    rho = 880.0
    errors = []
    for n in (10, 40, 160, 640):
        wing = Wing.from_planform(pf, n, spacing="cosine")
        sp = wing.shape_parameters()
        kin = StripKinematics.from_angles(wing, **KIN)
        tip = _tip(wing, kin)
        np.testing.assert_allclose(kin.u_N, tip["u_NT"] * wing.r / wing.R, rtol=1e-12)
        loads = WingAero(wing, rho=rho, config=AeroConfig(suction=suction)).step(
            WingAero(wing, rho=rho).initial_state(), kin, 0.0)
        c = loads.components
        bd, bdd, a = KIN["beta_dot"], KIN["beta_ddot"], -0.3
        qs = WI.quasi_steady_wing(u_PT=tip["u_PT"], u_NT=tip["u_NT"], beta_dot=bd, a=a, rho=rho, sp=sp, suction=suction)
        (amd, amk) = WI.added_mass_wing(u_NT=tip["u_NT"], u_NT_dot=tip["u_NT_dot"], beta_dot=bd, beta_ddot=bdd,
                                        a=a, rho=rho, sp=sp, suction=suction)
        MV, MH = WI.quasi_steady_root_moment(u_PT=tip["u_PT"], u_NT=tip["u_NT"], beta_dot=bd, beta=KIN["beta"],
                                             a=a, rho=rho, sp=sp, suction=suction)
        q = c["quasi_steady"]
        sb, cb = math.sin(KIN["beta"]), math.cos(KIN["beta"])
        strip_MV = float(np.sum((q.F_N * cb + q.F_P * sb) * wing.r))
        strip_MH = float(np.sum((-q.F_N * sb + q.F_P * cb) * wing.r))
        pairs = [
            (q.F_N.sum(), qs[0]), (q.F_P.sum(), qs[1]), (q.M.sum(), qs[2]), (strip_MV, MV), (strip_MH, MH),
            (c["added_mass_dirichlet"].F_N.sum(), amd[0]), (c["added_mass_dirichlet"].M.sum(), amd[2]),
            (c["added_mass_kutta"].F_N.sum(), amk[0]), (c["added_mass_kutta"].F_P.sum(), amk[1]),
            (c["added_mass_kutta"].M.sum(), amk[2]),
        ]
        if suction is Suction.PAPER:
            pairs.append((c["added_mass_dirichlet"].F_P.sum(), amd[1]))
        errors.append(max(abs(s - w) / (abs(w) + 1e-9) for s, w in pairs))
    assert errors[-1] < 1e-4
    assert errors[-1] < errors[0] / 20  # the strip sum converges to the closed forms


def test_polhamus_strip_sum_converges_to_the_swept_wing_integral():
    """With beta_dot = 0 the turn direction is the same on every strip, as eq. (106) assumes."""
    pf = Planform.ellipse(R=0.25, max_chord=0.08, r_root=0.0, a=-0.3)
    errs = []
    for n in (20, 80, 320):
        wing = Wing.from_planform(pf, n, spacing="cosine")
        kin = StripKinematics.from_angles(wing, **dict(KIN, beta_dot=0.0))
        tip = _tip(wing, kin)
        loads = WingAero(wing, rho=1.2).step(WingAero(wing, rho=1.2).initial_state(), kin, 0.0)
        p = loads.components["polhamus"]
        FN, FP = WI.polhamus_wing(u_NT=tip["u_NT"], beta_dot=0.0, a=-0.3, rho=1.2, sp=wing.shape_parameters(),
                                  T_P=float(np.sign(tip["u_NT"])))
        errs.append(max(abs(p.F_N.sum() / FN - 1), abs(p.F_P.sum() / FP - 1)))
    assert errs[-1] < 2e-3 and errs[-1] < errs[0]
