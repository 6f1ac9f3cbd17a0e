"""The compiled coupling step of one wing: body kinematics in, wrench out, in one numba call.

The reference is :meth:`flapsim.coupling.session.Aerodynamics._wing_step_reference`
(numpy); this kernel does the same arithmetic on the rows of MuJoCo's arrays
(passed as plain numpy arrays: nothing here imports MuJoCo) and calls
:func:`flapsim.aero.compiled.aero_step` in between.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..aero.compiled import aero_step
from .rawmem import f64_view

__all__ = ["wing_step", "session_step", "lift_and_drag", "Arena", "OK", "REVERSAL", "BAD_KINEMATICS", "BAD_LOADS",
           "BAD_LAYOUT"]

#: Status bits of a wing's step.  BAD_LAYOUT: its slots do not fit the buffers handed in (a bug, not physics):
#: nothing was read or written.
OK, REVERSAL, BAD_KINEMATICS, BAD_LOADS, BAD_LAYOUT = 0, 1, 2, 4, 8


@numba.njit(cache=True, nogil=True, error_model="numpy")
def wing_step(xpos, xmat, cvel, subtree_com, xipos, body, root, up_body, wind, dt,
              p_body, E_body, up_local, e_ref, uN_prev, bd_prev,
              cfg, geo, A_w, b_w, A_k, b_k, sc, hist, wag_x, wag_u, kus_x, kus_u, wagc_x, wagc_u, kusc_x, kusc_u,
              s, speed_prev, gamma_prev,
              wg, wxv, wzv, wgt, wxt, meta, bx, bg, bz,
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
    status = aero_step(cfg, geo, A_w, b_w, A_k, b_k, sc, hist, wag_x, wag_u, kus_x, kus_u, wagc_x, wagc_u,
                       kusc_x, kusc_u, s, speed_prev, gamma_prev, wg, wxv, wzv, wgt, wxt, meta, bx, bg, bz, u_P, u_N, bd, uNd, bdd, beta, theta, psi, dt,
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


# ---- all wings of a session in one call ---------------------------------------------------------------
# Handing ~50 arrays to a numba kernel costs ~4 us per call (unboxing each); a session therefore keeps
# every array its wings' kernels touch as views into one flat float64 "arena", and one call steps them all.

#: The arrays of one wing in the arena, in the order the kernel reads them: (owner, attribute) in
#: :func:`_owners`, shape from :func:`_shape`.
SLOTS = ("cfg", "geo", "A_w", "b_w", "A_k", "b_k", "p_body", "E_body", "up", "e_ref",
         "sc", "hist", "wag_x", "wag_u", "kus_x", "kus_u", "wagc_x", "wagc_u", "kusc_x", "kusc_u",
         "s", "speed_prev", "gamma_prev",
         "wg", "wxv", "wzv", "wgt", "wxt", "meta", "bx", "bg", "bz", "uN_prev", "bd_prev",
         "kin", "P", "vec", "ang", "wrench", "out", "total", "w_N")
#: The slots that geometry and options fix (the leading ones of SLOTS); the rest change every step.
CONST_SLOTS = SLOTS[:10]
_HEAD = ("n", "kw", "kk", "K", "M", "cap", "body", "root", "up_body")
_NH = len(_HEAD)
(_CFG, _GEO, _AW, _BW, _AK, _BK, _PBODY, _EBODY, _UP, _EREF, _SC, _HIST, _WAGX, _WAGU, _KUSX, _KUSU,
 _WAGCX, _WAGCU, _KUSCX, _KUSCU, _S, _SPEED,
 _GPREV, _WG, _WXV, _WZV, _WGT, _WXT, _META, _BX, _BG, _BZ, _UNPREV, _BDPREV, _KIN, _P, _VEC, _ANG, _WRENCH, _OUT,
 _TOTAL, _WN) = range(len(SLOTS))


def _owners(w):
    """(object, attribute) holding each slot's array for one coupling wing ``w`` (session._Wing)."""
    st, aero, o = w.state, w.aero, w.out
    return [(aero, "_cfg"), (aero, "_geo"), (st.wagner, "_A"), (st.wagner, "_b"), (st.kussner, "_A"),
            (st.kussner, "_b"), (w, "p_body"), (w, "E_body"), (w, "up_local"), (w, "e_ref"),
            (st, "sc"), (st, "hist"), (st.wagner, "x"), (st.wagner, "u_prev"), (st.kussner, "x"),
            (st.kussner, "u_prev"), (st.wagner_circ, "x"), (st.wagner_circ, "u_prev"), (st.kussner_circ, "x"),
            (st.kussner_circ, "u_prev"), (st, "s"), (st, "speed_prev"), (st, "gamma_prev"),
            (st.wake, "gamma"), (st.wake, "x"), (st.wake, "z"), (st.wake, "gamma_t"), (st.wake, "x_t"),
            (st.wake, "meta"), (st.wake, "_bx"),
            (st.wake, "_bg"), (st.wake, "_bz"), (w, "u_N_prev"), (w, "beta_dot_prev"),
            (w, "kin"), (o, "_P"), (o, "_vec"), (o, "_ang"), (o, "_wrench"), (w, "loads_buf"), (w, "total_buf"),
            (w, "w_N_buf")]


class Arena:
    """Every array of the compiled wings of one session as views into two buffers, and the call that steps them.

    ``constants`` holds what the wings' geometry and options fix (slots :data:`CONST_SLOTS`); ``state``
    everything a step changes (the wake, the indicial states, the previous-step values and the outputs).  The
    native engine (:mod:`flapsim.coupling.native`) keeps the first in the MuJoCo model and the second in
    each MjData, and calls the same :func:`session_step`.  Building an arena moves the arrays (same values)
    into the buffers and rebinds the owners' attributes to the views, so the numpy code and the user see the
    very arrays the kernel writes.
    """

    def __init__(self, wings, status=None):
        owners = [_owners(w) for w in wings]
        sizes = [[int(np.asarray(getattr(obj, attr)).size) for obj, attr in row] for row in owners]
        nc = len(CONST_SLOTS)
        self.constants = np.zeros(max(sum(sum(r[:nc]) for r in sizes), 1))
        self.state = np.zeros(max(sum(sum(r[nc:]) for r in sizes), 1))
        self.layout = np.zeros((len(wings), _NH + len(SLOTS)), dtype=np.int64)
        pos = [0, 0]
        for k, (w, row, sz) in enumerate(zip(wings, owners, sizes)):
            wk = w.state.wake
            self.layout[k, :_NH] = (w.decl.wing.n_strips, w.state.wagner.x.shape[1], w.state.kussner.x.shape[1],
                                    wk.gamma.shape[0], wk.gamma.shape[1], wk._bx.shape[0], w.body, w.root, w.up_body)
            for j, ((obj, attr), size) in enumerate(zip(row, sz)):
                which = 0 if j < nc else 1
                buf = self.constants if which == 0 else self.state
                old = np.ascontiguousarray(getattr(obj, attr), dtype=np.float64)
                view = buf[pos[which]:pos[which] + size].reshape(old.shape)
                view[...] = old
                setattr(obj, attr, view)
                self.layout[k, _NH + j] = pos[which]
                pos[which] += size
        self.status = np.zeros(len(wings), dtype=np.int64) if status is None else status

    def reset_positions(self):
        """Offsets into ``state`` of each wing's ``theta_min`` and ``theta_max`` scalars, whose reset values are
        +inf and -inf (every other state value resets to 0)."""
        from ..aero.model import _SCALARS

        i_min, i_max = _SCALARS.index("theta_min"), _SCALARS.index("theta_max")
        return [(int(L[_NH + _SC]) + i_min, int(L[_NH + _SC]) + i_max) for L in self.layout]

    def step(self, xpos, xmat, cvel, subtree_com, xipos, xfrc_applied, qacc, qfrc_applied, stab_dofs, stab_inertia,
             stab_torque, have_prev, wind, dt) -> int:
        """Step every wing and write its wrench into ``xfrc_applied`` (zero where the step failed); each wing's
        status bits (see :func:`wing_step`) go to ``status``; returns their OR (a Python int: 0 most steps).
        Also the added-mass stabiliser's cancelling torque: ``stab_torque = stab_inertia * qacc[stab_dofs]``
        (0 without a previous step), written to ``qfrc_applied[stab_dofs]`` (see session.Aerodynamics)."""
        return session_step(xpos, xmat, cvel, subtree_com, xipos, xfrc_applied, qacc, qfrc_applied, stab_dofs,
                            stab_inertia, stab_torque, have_prev, wind, dt, self.constants, self.state, self.layout,
                            self.status)


@numba.njit(inline="always")
def _v(p, o, shape):
    """The slot at offset ``o`` (float64s) of the buffer at address ``p``, as an array of ``shape`` that holds no
    reference (a slice of the buffer would count one, twice per slot and step: see :mod:`.rawmem`)."""
    return f64_view(p + 8 * o, shape)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def session_step(xpos, xmat, cvel, subtree_com, xipos, xfrc_applied, qacc, qfrc_applied, stab_dofs, stab_inertia,
                 stab_torque, have_prev, wind, dt, cbuf, buf, layout, status):
    """:func:`wing_step` for every wing of an :class:`Arena`, each wrench written to its body's xfrc_applied row;
    returns the OR of the wings' status bits.  Writes the stabiliser's torque first (from last step's qacc).
    ``cbuf`` holds the constant slots (:data:`CONST_SLOTS`), ``buf`` the state slots (see :class:`Arena`)."""
    for j in range(stab_dofs.shape[0]):
        stab_torque[j] = stab_inertia[j] * qacc[stab_dofs[j]] if have_prev else 0.0
        qfrc_applied[stab_dofs[j]] = stab_torque[j]
    any_status = 0
    cp, bp = cbuf.ctypes.data, buf.ctypes.data  # the slots are raw views (_v): the buffers outlive this call
    # raw views need each buffer to be contiguous float64s (8-byte strides); the layout (Arena's: ordered slots,
    # each wing's after the last) must then end inside each buffer, which its last slot shows
    dense = cbuf.strides[0] == 8 and buf.strides[0] == 8
    for k in range(layout.shape[0]):
        L = layout[k]
        n, kw, kk, K, M, cap = L[0], L[1], L[2], L[3], L[4], L[5]
        o = L[_NH:]
        if not dense or o[_EREF] + 3 > cbuf.shape[0] or o[_WN] + n > buf.shape[0]:
            status[k] = BAD_LAYOUT
            any_status |= BAD_LAYOUT
            for j in range(6):
                xfrc_applied[L[6], j] = 0.0
            continue
        kin = _v(bp, o[_KIN], (6, n))
        status[k] = wing_step(
            xpos, xmat, cvel, subtree_com, xipos, L[6], L[7], L[8], wind, dt,
            _v(cp, o[_PBODY], (n, 3)), _v(cp, o[_EBODY], (3, 3)), _v(cp, o[_UP], 3),
            _v(cp, o[_EREF], 3), _v(bp, o[_UNPREV], n), _v(bp, o[_BDPREV], n),
            _v(cp, o[_CFG], o[_GEO] - o[_CFG]), _v(cp, o[_GEO], (8, n)),
            _v(cp, o[_AW], kw), _v(cp, o[_BW], kw), _v(cp, o[_AK], kk), _v(cp, o[_BK], kk),
            _v(bp, o[_SC], o[_HIST] - o[_SC]), _v(bp, o[_HIST], (2, 5)),
            _v(bp, o[_WAGX], (n, kw)), _v(bp, o[_WAGU], n),
            _v(bp, o[_KUSX], (n, kk)), _v(bp, o[_KUSU], n),
            _v(bp, o[_WAGCX], (n, kw)), _v(bp, o[_WAGCU], n),
            _v(bp, o[_KUSCX], (n, kk)), _v(bp, o[_KUSCU], n),
            _v(bp, o[_S], n), _v(bp, o[_SPEED], n), _v(bp, o[_GPREV], n),
            _v(bp, o[_WG], (K, M, n)), _v(bp, o[_WXV], (K, M, n)),
            _v(bp, o[_WZV], (K, 1, n)),
            _v(bp, o[_WGT], (K, n, M)), _v(bp, o[_WXT], (K, n, M)),
            _v(bp, o[_META], 4),
            _v(bp, o[_BX], (cap, n)), _v(bp, o[_BG], (cap, n)), _v(bp, o[_BZ], n),
            kin[0], kin[1], kin[2], kin[3], kin[4], kin[5],
            _v(bp, o[_P], (n, 3)), _v(bp, o[_VEC], (5, 3)), _v(bp, o[_ANG], 3),
            _v(bp, o[_WRENCH], 6), _v(bp, o[_OUT], (6, 3, n)),
            _v(bp, o[_TOTAL], (3, n)), _v(bp, o[_WN], n))
        wrench = _v(bp, o[_WRENCH], 6)
        ok = (status[k] & (BAD_KINEMATICS | BAD_LOADS)) == 0
        for j in range(6):
            xfrc_applied[L[6], j] = wrench[j] if ok else 0.0
        any_status |= status[k]
    return any_status


@numba.njit(cache=True, nogil=True)
def lift_and_drag(loads, vec, wrench, sign, i, lift, drag, by):
    """One wing's lift and drag at step ``i``, N: along ``up`` (vec[3]) and against the stroke direction (vec[4])
    times ``sign``, of the whole wrench into ``lift[i]``, ``drag[i]`` and of each component (``loads`` (6, 3, n):
    F_N, F_P per strip) into ``by[0, c, i]``, ``by[1, c, i]``.  The reference is
    :meth:`flapsim.coupling.session.WingState.component_forces` projected (tested equal)."""
    n = loads.shape[2]
    for c in range(loads.shape[0]):
        sN = 0.0
        sP = 0.0
        for j in range(n):
            sN += loads[c, 0, j]
            sP += loads[c, 1, j]
        up = 0.0
        st = 0.0
        for k in range(3):
            f = sN * vec[0, k] - sP * vec[1, k]  # world force: F_N along the normal, F_P against the chord
            up += f * vec[3, k]
            st += f * vec[4, k]
        by[0, c, i] = up
        by[1, c, i] = -st * sign
    up = 0.0
    st = 0.0
    for k in range(3):
        up += wrench[k] * vec[3, k]
        st += wrench[k] * vec[4, k]
    lift[i] = up
    drag[i] = -st * sign
