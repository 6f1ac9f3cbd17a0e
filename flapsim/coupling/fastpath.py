"""The compiled coupling step of one wing: body kinematics in, wrench out, in one numba call.

The reference is :meth:`flapsim.coupling.session.Aerodynamics._wing_step_reference`
(numpy); this kernel does the same arithmetic on the rows of MuJoCo's arrays
(passed as plain numpy arrays: nothing here imports MuJoCo) and calls
:func:`flapsim.aero.compiled.aero_step` in between.
"""

from __future__ import annotations

import math

import numba

from ..aero.compiled import aero_step

__all__ = ["wing_step", "OK", "REVERSAL", "BAD_KINEMATICS", "BAD_LOADS"]

OK, REVERSAL, BAD_KINEMATICS, BAD_LOADS = 0, 1, 2, 4


@numba.njit(cache=True, nogil=True, error_model="numpy")
def wing_step(xpos, xmat, cvel, subtree_com, xipos, body, root, up_body, wind, dt,
              p_body, E_body, up_local, e_ref, uN_prev, bd_prev,
              cfg, geo, A_w, b_w, A_k, b_k, sc, hist, wag_x, wag_u, kus_x, kus_u, s, speed_prev, gamma_prev,
              wg, wxv, wzv, meta, bx, bg, bz,
              u_P, u_N, bd, uNd, bdd, beta, P, vec, ang, wrench, out, total, w_N):
    """One accepted step of one wing.  Returns a bit set of REVERSAL, BAD_KINEMATICS, BAD_LOADS.

    Writes the strip kinematics (u_P, u_N, bd, uNd, bdd, beta), the strip hinge points ``P`` (n, 3), the unit
    vectors ``vec`` (rows: normal, chord, span, up, stroke direction), the angles ``ang`` (theta, psi, beta) and
    the world wrench ``wrench`` (force, torque about the body's COM).  With BAD_KINEMATICS the wake state is left
    untouched; with BAD_LOADS it has advanced but ``wrench`` must not be used.
    """
    n = p_body.shape[0]
    R = xmat[body]  # row-major 3x3
    x0 = xpos[body]
    # E = R @ E_body, columns: chord (LE->TE), span, normal
    Ec0 = R[0] * E_body[0, 0] + R[1] * E_body[1, 0] + R[2] * E_body[2, 0]
    Ec1 = R[3] * E_body[0, 0] + R[4] * E_body[1, 0] + R[5] * E_body[2, 0]
    Ec2 = R[6] * E_body[0, 0] + R[7] * E_body[1, 0] + R[8] * E_body[2, 0]
    Es0 = R[0] * E_body[0, 1] + R[1] * E_body[1, 1] + R[2] * E_body[2, 1]
    Es1 = R[3] * E_body[0, 1] + R[4] * E_body[1, 1] + R[5] * E_body[2, 1]
    Es2 = R[6] * E_body[0, 1] + R[7] * E_body[1, 1] + R[8] * E_body[2, 1]
    En0 = R[0] * E_body[0, 2] + R[1] * E_body[1, 2] + R[2] * E_body[2, 2]
    En1 = R[3] * E_body[0, 2] + R[4] * E_body[1, 2] + R[5] * E_body[2, 2]
    En2 = R[6] * E_body[0, 2] + R[7] * E_body[1, 2] + R[8] * E_body[2, 2]
    ox, oy, oz = cvel[body, 0], cvel[body, 1], cvel[body, 2]
    vx, vy, vz = cvel[body, 3], cvel[body, 4], cvel[body, 5]
    c = subtree_com[root]
    bdot = -(ox * Es0 + oy * Es1 + oz * Es2)  # u_NE = u_N + b bd (zeta - a)
    bad = False
    for i in range(n):
        p0, p1, p2 = p_body[i, 0], p_body[i, 1], p_body[i, 2]
        P[i, 0] = x0[0] + R[0] * p0 + R[1] * p1 + R[2] * p2
        P[i, 1] = x0[1] + R[3] * p0 + R[4] * p1 + R[5] * p2
        P[i, 2] = x0[2] + R[6] * p0 + R[7] * p1 + R[8] * p2
        dx, dy, dz = P[i, 0] - c[0], P[i, 1] - c[1], P[i, 2] - c[2]
        # fluid relative to the strip: wind - (v_c + omega x (P - c))
        rx = wind[0] - (vx + oy * dz - oz * dy)
        ry = wind[1] - (vy + oz * dx - ox * dz)
        rz = wind[2] - (vz + ox * dy - oy * dx)
        u_P[i] = rx * Ec0 + ry * Ec1 + rz * Ec2
        u_N[i] = rx * En0 + ry * En1 + rz * En2
        bd[i] = bdot
        if dt > 0.0:
            uNd[i] = (u_N[i] - uN_prev[i]) / dt  # eq. (62) in the wing frame, backward difference
            bdd[i] = (bd[i] - bd_prev[i]) / dt
        else:
            uNd[i] = 0.0
            bdd[i] = 0.0
        if not (math.isfinite(u_P[i]) and math.isfinite(u_N[i]) and math.isfinite(uNd[i]) and math.isfinite(bdd[i])):
            bad = True
    # stroke-plane angles (paper Fig. 35)
    Ru = xmat[up_body]
    up0 = Ru[0] * up_local[0] + Ru[1] * up_local[1] + Ru[2] * up_local[2]
    up1 = Ru[3] * up_local[0] + Ru[4] * up_local[1] + Ru[5] * up_local[2]
    up2 = Ru[6] * up_local[0] + Ru[7] * up_local[1] + Ru[8] * up_local[2]
    er0 = Ru[0] * e_ref[0] + Ru[1] * e_ref[1] + Ru[2] * e_ref[2]
    er1 = Ru[3] * e_ref[0] + Ru[4] * e_ref[1] + Ru[5] * e_ref[2]
    er2 = Ru[6] * e_ref[0] + Ru[7] * e_ref[1] + Ru[8] * e_ref[2]
    s_up = Es0 * up0 + Es1 * up1 + Es2 * up2
    psi = -math.asin(max(-1.0, min(1.0, s_up)))
    ep0, ep1, ep2 = Es0 - s_up * up0, Es1 - s_up * up1, Es2 - s_up * up2
    norm = max(math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2), 1e-12)
    ep0, ep1, ep2 = ep0 / norm, ep1 / norm, ep2 / norm
    H0, H1, H2 = up1 * ep2 - up2 * ep1, up2 * ep0 - up0 * ep2, up0 * ep1 - up1 * ep0  # up x e_p: +theta
    # theta = atan2(e_ref . (e_p x up), e_ref . e_p), e_p x up = -H
    theta = math.atan2(-(er0 * H0 + er1 * H1 + er2 * H2), er0 * ep0 + er1 * ep1 + er2 * ep2)
    b_ang = math.atan2(-(Ec0 * up0 + Ec1 * up1 + Ec2 * up2), Ec0 * H0 + Ec1 * H1 + Ec2 * H2)
    if bad or not (math.isfinite(theta) and math.isfinite(psi) and math.isfinite(b_ang) and math.isfinite(bdot)):
        return BAD_KINEMATICS
    for i in range(n):
        beta[i] = b_ang
    vec[0, 0], vec[0, 1], vec[0, 2] = En0, En1, En2
    vec[1, 0], vec[1, 1], vec[1, 2] = Ec0, Ec1, Ec2
    vec[2, 0], vec[2, 1], vec[2, 2] = Es0, Es1, Es2
    vec[3, 0], vec[3, 1], vec[3, 2] = up0, up1, up2
    vec[4, 0], vec[4, 1], vec[4, 2] = H0, H1, H2
    ang[0], ang[1], ang[2] = theta, psi, b_ang
    status = aero_step(cfg, geo, A_w, b_w, A_k, b_k, sc, hist, wag_x, wag_u, kus_x, kus_u, s, speed_prev,
                       gamma_prev, wg, wxv, wzv, meta, bx, bg, bz, u_P, u_N, bd, uNd, bdd, beta, theta, psi, dt,
                       out, total, w_N)
    # wrench: sum_i arm_i x (F_N,i E_n - F_P,i E_c) - M E_s, arm from the body's COM
    sN = sP = sM = 0.0
    aN0 = aN1 = aN2 = aP0 = aP1 = aP2 = 0.0
    xi = xipos[body]
    for i in range(n):
        FN, FP = total[0, i], total[1, i]
        sN += FN
        sP += FP
        sM += total[2, i]
        r0, r1, r2 = P[i, 0] - xi[0], P[i, 1] - xi[1], P[i, 2] - xi[2]
        aN0 += FN * r0
        aN1 += FN * r1
        aN2 += FN * r2
        aP0 += FP * r0
        aP1 += FP * r1
        aP2 += FP * r2
    wrench[0] = sN * En0 - sP * Ec0
    wrench[1] = sN * En1 - sP * Ec1
    wrench[2] = sN * En2 - sP * Ec2
    wrench[3] = (aN1 * En2 - aN2 * En1) - (aP1 * Ec2 - aP2 * Ec1) - sM * Es0
    wrench[4] = (aN2 * En0 - aN0 * En2) - (aP2 * Ec0 - aP0 * Ec2) - sM * Es1
    wrench[5] = (aN0 * En1 - aN1 * En0) - (aP0 * Ec1 - aP1 * Ec0) - sM * Es2
    for k in range(6):
        if not math.isfinite(wrench[k]):
            return status | BAD_LOADS
    for i in range(n):
        uN_prev[i] = u_N[i]
        bd_prev[i] = bd[i]
    return status
