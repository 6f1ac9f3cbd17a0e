"""The compiled step: :meth:`flapsim.WingAero.step` as one numba kernel.

The reference implementation is the numpy code of :mod:`flapsim.aero.model`,
:mod:`~flapsim.aero.strip`, :mod:`~flapsim.aero.indicial` and
:mod:`~flapsim.aero.wake`; this module computes the same thing, strip by
strip in one loop, on the same :class:`~flapsim.aero.model.WakeState` arrays
(so that the two paths can be swapped at any step and compared).  Every
formula here is the one of the reference function named beside it, with the
same equation numbers and errata choices; ``tests/test_compiled.py`` checks
that both give the same loads and states to round-off.

Why: one wing step of the reference costs ~130 us of Python and numpy call
overhead for ~3 us of arithmetic.  Only the arithmetic is left here.

Nothing here imports MuJoCo.  The kernels are compiled on first use (a few
seconds) and cached on disk beside this file (``__pycache__``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .model import _SCALARS

__all__ = ["pack_config", "pack_geometry", "aero_step", "CFG", "GEO"]

PI = math.pi
TWO_PI = 2.0 * math.pi

#: Slots of the packed configuration array (see :func:`pack_config`).
CFG = {name: i for i, name in enumerate((
    "rho", "kutta_fraction", "polhamus_point", "wake_point", "suction_exact", "turn", "vertical",
    "polhamus_on", "downwash_fixed", "r_in", "R", "ref", "shed_bound", "descent",
    "on_quasi_steady", "on_polhamus", "on_wagner", "on_kussner", "on_added_mass_dirichlet", "on_added_mass_kutta",
))}
#: Rows of the packed per-strip geometry (see :func:`pack_geometry`).
GEO = {name: i for i, name in enumerate(("r", "b", "a", "sweep", "te_arm", "le_arm", "delta", "dr"))}

CFG_RHO, CFG_KF, CFG_PP, CFG_WP = CFG["rho"], CFG["kutta_fraction"], CFG["polhamus_point"], CFG["wake_point"]
CFG_EXACT, CFG_TURN, CFG_VERT, CFG_POL = CFG["suction_exact"], CFG["turn"], CFG["vertical"], CFG["polhamus_on"]
CFG_DOWNWASH, CFG_RIN, CFG_R, CFG_REF = CFG["downwash_fixed"], CFG["r_in"], CFG["R"], CFG["ref"]
CFG_ON = CFG["on_quasi_steady"]
CFG_SHED, CFG_DESCENT = CFG["shed_bound"], CFG["descent"]
CFG_ON_W, CFG_ON_K = CFG["on_wagner"], CFG["on_kussner"]
#: Descent modes as the kernel codes them (cfg slot "descent"), in the order of flapsim.aero.model.Descent.
DESCENT_SELF, DESCENT_MOMENTUM, DESCENT_WAKELESS, DESCENT_FIXED = range(4)

# WakeState.sc slots, in the order WakeState defines them, and SecondaryWake.meta slots
_STEPS, _TIME, _DIR, _XREF, _TREV, _STROKES, _DOWNWASH, _IMPULSE, _TMIN, _TMAX, _HISTN, _WLIMPULSE, _DXPREV = (
    _SCALARS.index(n) for n in ("steps", "time", "direction", "x_ref_prev", "t_reversal", "strokes", "downwash",
                                "lift_impulse", "theta_min", "theta_max", "hist_n", "wakeless_impulse", "dx_prev"))
_COUNT, _HEAD, _LEN, _BW = range(4)  # SecondaryWake.meta: count, head, _len, _bw


def pack_config(aero) -> np.ndarray:
    """The options of a :class:`~flapsim.WingAero` as the float array the kernel reads."""
    from . import strip as S
    from .model import COMPONENT_NAMES, Descent, Shedding, WagnerDirection

    cfg, wing = aero.config, aero.wing
    c = np.zeros(len(CFG))
    c[CFG["rho"]] = aero.rho
    c[CFG["kutta_fraction"]] = cfg.kutta_fraction
    c[CFG["polhamus_point"]] = cfg.polhamus_point
    c[CFG["wake_point"]] = cfg.wake_point
    c[CFG["suction_exact"]] = cfg.suction is S.Suction.EXACT
    c[CFG["turn"]] = (S.TurnDirection.MIDCHORD, S.TurnDirection.LEADING_EDGE, S.TurnDirection.HINGE).index(
        cfg.turn_direction)
    c[CFG["vertical"]] = cfg.wagner_direction is WagnerDirection.VERTICAL
    c[CFG["polhamus_on"]] = cfg.components.polhamus
    c[CFG["downwash_fixed"]] = math.nan if cfg.downwash is None else float(cfg.downwash)
    c[CFG["shed_bound"]] = cfg.shedding is Shedding.BOUND
    c[CFG["descent"]] = list(Descent).index(cfg.descent)
    c[CFG["r_in"]] = wing.r_active if cfg.swept_area_excludes_root else 0.0
    c[CFG["R"]] = wing.R
    c[CFG["ref"]] = aero._ref
    for name in COMPONENT_NAMES:
        c[CFG["on_" + name]] = getattr(cfg.components, name)
    return c


def pack_geometry(aero) -> np.ndarray:
    """Per-strip constants of a :class:`~flapsim.WingAero`, shape (8, n): see :data:`GEO`."""
    w = aero.wing
    g = np.zeros((len(GEO), w.n_strips))
    g[GEO["r"]] = w.r
    g[GEO["b"]] = w.b
    g[GEO["a"]] = w.a
    g[GEO["sweep"]] = np.sqrt(1.0 + w.phi * w.phi)  # sqrt(1 + phi^2) of eq. (100), constant per strip
    g[GEO["te_arm"]] = aero._te_arm
    g[GEO["le_arm"]] = aero._le_arm
    g[GEO["delta"]] = aero._delta
    g[GEO["dr"]] = w.dr
    return g


_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _bin(bx, bg, L, m, n, g_out, x_out):
    """SecondaryWake._bin: merge the first L events of every strip into m bins along X."""
    for i in range(n):
        lo = math.inf
        hi = -math.inf
        for e in range(L):
            v = bx[e, i]
            lo = min(lo, v)
            hi = max(hi, v)
        width = hi - lo if hi - lo > 0.0 else 1.0
        for k in range(m):
            g_out[k, i] = 0.0
        wa = np.zeros(m)
        wx = np.zeros(m)
        for e in range(L):
            u = (bx[e, i] - lo) / width * m - 0.5  # in bins from the first bin's centre
            if 0.0 < u < m - 1:
                k = int(u)
                f = u - k
            elif u >= m - 1:
                k, f = m - 1, 0.0
            else:  # before the first centre (or not a number: bin 0, as the reference merge does)
                k, f = 0, 0.0
            ag = abs(bg[e, i])
            g_out[k, i] += (1.0 - f) * bg[e, i]
            wa[k] += (1.0 - f) * ag
            wx[k] += (1.0 - f) * ag * bx[e, i]
            if f > 0.0:
                g_out[k + 1, i] += f * bg[e, i]
                wa[k + 1] += f * ag
                wx[k + 1] += f * ag * bx[e, i]
        for k in range(m):
            if wa[k] > 0.0:
                x_out[k, i] = wx[k] / wa[k]
            else:
                x_out[k, i] = lo + (k + 0.5) * (hi - lo) / m


@numba.njit(cache=True, nogil=True, error_model="numpy", fastmath={"reassoc", "contract", "nsz", "arcp"})
def _induced_z(g, x, z, xa, za, d2):
    """sum_j g_j (xa - x_j) / ((xa - x_j)^2 + (za - z_j)^2 + d2) over contiguous vortices (2 pi w_z)."""
    s = 0.0
    for j in range(g.shape[0]):
        dx = xa - x[j]
        dz = za - z[j]
        s += g[j] * dx / (dx * dx + dz * dz + d2)
    return s


@_jit
def _self_induced(wgt, wxt, wzv, count, i, delta2, w_out, G, X, Z):
    """SecondaryWake.self_induced_velocity for strip i: the |Gamma|-weighted mean vertical velocity (m/s) that
    the held filaments induce at the vortices of each filament, written to w_out[:count].  The strip's
    vortices are gathered into the contiguous scratch arrays G, X, Z (>= count * bins) first, so that the
    sum over them vectorises."""
    M = wgt.shape[2]
    N = count * M
    for q in range(count):
        for p in range(M):
            G[q * M + p] = wgt[q, i, p]
            X[q * M + p] = wxt[q, i, p]
            Z[q * M + p] = wzv[q, 0, i]
    for k in range(count):
        num = 0.0
        den = 0.0
        for j in range(M):
            t = k * M + j
            wz = _induced_z(G[:N], X[:N], Z[:N], X[t], Z[t], delta2)
            ag = abs(G[t])
            num += ag * wz / TWO_PI
            den += ag
        w_out[k] = num / den if den > 0.0 else 0.0


@_jit
def _finish_stroke(cfg, geo, sc, hist, wg, wxv, wzv, wgt, wxt, meta, bx, bg, bz, time):
    """WingAero._finish_stroke: the stroke's filament closed (SecondaryWake.close_stroke), the filaments moved
    down (Descent: self-induced, or u_i T/2 with u_i of eq. 118, errata A8, A9) at the reversal's ``time``; the
    indicial states restart in aero_step, per strip, at that instant (_restart_within)."""
    duration = time - sc[_TREV]
    hist[0, :] = hist[1, :]
    hist[1, 0] = sc[_IMPULSE]
    hist[1, 1] = duration
    hist[1, 2] = sc[_TMIN]
    hist[1, 3] = sc[_TMAX]
    hist[1, 4] = sc[_WLIMPULSE]
    sc[_HISTN] = min(sc[_HISTN] + 1.0, 2.0)
    K = wg.shape[0]
    n = bz.shape[0]
    # close the stroke: its filament at the mean shedding height
    L = int(meta[_LEN])
    if L:
        slot = int(meta[_HEAD])
        _bin(bx, bg, L, wg.shape[1], n, wg[slot], wxv[slot])
        for i in range(n):
            wzv[slot, 0, i] = bz[i] / meta[_BW]
            for j in range(wg.shape[1]):
                wgt[slot, i, j] = wg[slot, j, i]
                wxt[slot, i, j] = wxv[slot, j, i]
        meta[_HEAD] = (slot + 1) % K
        meta[_COUNT] = min(meta[_COUNT] + 1.0, float(K))
    meta[_LEN] = 0.0
    meta[_BW] = 0.0
    count = int(meta[_COUNT])
    mode = int(cfg[CFG_DESCENT])
    if mode == DESCENT_SELF:
        w = np.empty((n, K))
        G, X, Z = np.empty(K * wg.shape[1]), np.empty(K * wg.shape[1]), np.empty(K * wg.shape[1])
        for i in range(n):
            _self_induced(wgt, wxt, wzv, count, i, geo[6, i] * geo[6, i], w[i], G, X, Z)
        num = 0.0
        den = 0.0
        for k in range(count):
            for i in range(n):
                ag = 0.0
                for j in range(wg.shape[1]):
                    ag += abs(wg[k, j, i])
                num += w[i, k] * ag
                den += ag
                wzv[k, 0, i] += w[i, k] * duration
        u_i = -num / den if den > 0.0 else 0.0
    else:
        if mode == DESCENT_FIXED:
            u_i = cfg[CFG_DOWNWASH]
        else:
            col = 0 if mode == DESCENT_MOMENTUM else 4
            nh = int(sc[_HISTN])
            impulse = 0.0
            span = 0.0
            tmax = -math.inf
            tmin = math.inf
            for h in range(2 - nh, 2):
                impulse += hist[h, col]
                span += hist[h, 1]
                tmin = min(tmin, hist[h, 2])
                tmax = max(tmax, hist[h, 3])
            R, r_in, rho = cfg[CFG_R], cfg[CFG_RIN], cfg[CFG_RHO]
            area = 0.5 * (tmax - tmin) * (R * R - r_in * r_in)
            mean = impulse / span if span > 0 else 0.0
            u_i = math.sqrt(mean / (2.0 * rho * area)) if (mean > 0.0 and rho > 0.0 and area > 0.0) else 0.0
        drop = u_i * duration
        for k in range(count):
            for i in range(n):
                wzv[k, 0, i] -= drop
    sc[_DOWNWASH] = u_i
    for i in range(n):
        bz[i] = 0.0
    sc[_STROKES] += 1.0
    sc[_TREV] = time
    sc[_IMPULSE] = 0.0
    sc[_WLIMPULSE] = 0.0
    sc[_TMIN] = math.inf
    sc[_TMAX] = -math.inf


@_jit
def _restart_within(x, u_prev, xc, uc_prev, A, rate, i, u, uc, ds, frac, bound, gamma_prev):
    """The indicial restart of a stroke reversal (Section 6.6) at ``frac`` of the step: strip i's states advance
    to the reversal (the inputs interpolated linearly, the distance ``frac ds``), the circulation's lag there
    is kept out of the shedding (Shedding.BOUND, if ``bound``), the states restart keeping the input.
    Returns the part of the step's output that the restart forgets, weighted by ``frac``, for the caller to
    add to the restarted output (WingAero._restart_within)."""
    _advance2(x, u_prev, xc, uc_prev, A, rate, i, u_prev[i] + frac * (u - u_prev[i]),
              uc_prev[i] + frac * (uc - uc_prev[i]), frac * ds)
    kept = 0.0
    for j in range(x.shape[1]):
        if bound:
            gamma_prev[i] += xc[i, j]
        kept -= x[i, j] * math.exp(-((1.0 - frac) * ds) * rate[j])
        x[i, j] = 0.0
        xc[i, j] = 0.0
    return frac * kept


@_jit
def _restart_strips(cfg, geo, wag_x, wag_u, kus_x, kus_u, wagc_x, wagc_u, kusc_x, kusc_u, A_w, b_w, A_k, b_k,
                    speed_prev, gamma_prev, wgt, wxt, wzv, count, u_P, u_N, bd, beta, x_h0, spsi, dt, frac,
                    w_N, kept):
    """The restart of a reversal at ``frac`` of the step, every strip (_restart_within): the step's inputs as
    the strip loop of aero_step computes them, the normal velocity the wake induces blended across the close
    (``w_N`` holds the one before it on entry, the blend on return), and the outputs the restarts forgot
    written to ``kept`` (2, n): Wagner, Küssner.  A pass of its own at reversal steps only: inside the strip
    loop, the restart's code made every step of the Python engine's kernel 30 % slower."""
    r, b, a, sweep, le_arm, delta = geo[0], geo[1], geo[2], geo[3], geo[5], geo[6]
    rho, exact, turn = cfg[CFG_RHO], cfg[CFG_EXACT] != 0.0, int(cfg[CFG_TURN])
    vertical, pol_on = cfg[CFG_VERT] != 0.0, cfg[CFG_POL] != 0.0
    shed_bound = cfg[CFG_SHED] != 0.0
    on_w, on_k = cfg[CFG_ON_W] != 0.0, cfg[CFG_ON_K] != 0.0
    for i in range(u_P.shape[0]):
        cb, sb = math.cos(beta[i]), math.sin(beta[i])
        bi, ai, uP, uN, bdi = b[i], a[i], u_P[i], u_N[i], bd[i]
        ds = (math.hypot(uP, uN) + speed_prev[i]) * (0.5 * dt) / bi
        base = _wake_input(uP, uN, bdi, sb, cb, bi, ai, sweep[i], rho, exact, turn, pol_on, vertical)
        gamma = TWO_PI * bi * (uN + bi * bdi * (0.5 - ai))
        wn = 0.0
        if count:
            wx, wz = _wake_velocity(wgt, wxt, wzv, count, i, r[i] * x_h0 - le_arm[i] * cb,
                                    r[i] * -spsi + le_arm[i] * sb, delta[i] * delta[i])
            wn = wx * sb + wz * cb
            wn += frac * (w_N[i] - wn)  # the part of the step before the reversal sees the wake before the close
        w_N[i] = wn
        dF_K = (_wake_input(uP, uN + wn, bdi, sb, cb, bi, ai, sweep[i], rho, exact, turn, pol_on, vertical) - base
                if count else 0.0)
        kept[0, i] = _restart_within(wag_x, wag_u, wagc_x, wagc_u, A_w, b_w, i, base, gamma, ds, frac,
                                     shed_bound and on_w, gamma_prev)
        kept[1, i] = _restart_within(kus_x, kus_u, kusc_x, kusc_u, A_k, b_k, i, dF_K, TWO_PI * bi * wn, ds, frac,
                                     shed_bound and on_k, gamma_prev)


@_jit
def _wake_velocity(wgt, wxt, wzv, count, i, xl, zl, d2):
    """(w_x, w_z), m/s, that the ``count`` filaments induce at (xl, zl) on strip i (wake.induced_velocity)."""
    wx = 0.0
    wz = 0.0
    for k in range(count):
        dz = zl - wzv[k, 0, i]
        sq, sx = _filament_sums(wgt[k, i], wxt[k, i], xl, dz * dz + d2)
        wx -= sq * dz
        wz += sx
    return wx / TWO_PI, wz / TWO_PI  # Gamma/(2 pi) (-(z - zv), x - xv) / (d^2 + delta^2)


@_jit
def _suction(u_N, bd, b, a, rho, exact):
    """strip.leading_edge_suction: 2 pi rho b u_Nm^2 (EXACT) or 2 pi rho b u_Nr u_Nm (PAPER, eq. 24)."""
    u_Nm = u_N - b * bd * a
    if exact:
        return 2.0 * PI * rho * b * u_Nm * u_Nm
    return 2.0 * PI * rho * b * (u_N + b * bd * (0.5 - a)) * u_Nm


@_jit
def _polhamus_normal(u_N, bd, b, a, sweep, rho, exact, turn):
    """strip.polhamus: (F_N, F_P) per unit span, eqs. (100)-(102), T_P by errata A2; sweep = sqrt(1 + phi^2)."""
    F_PQ = _suction(u_N, bd, b, a, rho, exact)
    if turn == 0:
        v = u_N - b * bd * a
    elif turn == 1:
        v = u_N - b * bd * (1.0 + a)
    else:
        v = u_N
    T_P = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else (0.0 if v == 0.0 else v))
    return F_PQ * sweep * T_P, -F_PQ


@_jit
def _wake_input(u_P, u_N, bd, sb, cb, b, a, sweep, rho, exact, turn, pol_on, vertical):
    """WingAero._wake_input: the force per unit span the wake models work on (Section 6.8, errata A4)."""
    F = 2.0 * PI * rho * b * u_P * (u_N + b * bd * (0.5 - a))  # eq. (23)
    pN = 0.0
    pP = 0.0
    if pol_on:
        pN, pP = _polhamus_normal(u_N, bd, b, a, sweep, rho, exact, turn)
        F = F + pN
    if vertical:
        par = _suction(u_N, bd, b, a, rho, exact)
        if pol_on:
            par = par + pP
        return F * cb + par * sb
    return F


@_jit
def _advance2(x, u_prev, xc, uc_prev, A, rate, i, u, uc, ds):
    """IndicialState.advance for strip i of two inputs through one indicial function (the force ``u`` on
    states ``x``, the circulation ``uc`` on ``xc``): exact for inputs linear in s over the step.
    Returns the two outputs -sum x_j."""
    du = u - u_prev[i]
    duc = uc - uc_prev[i]
    y = 0.0
    yc = 0.0
    for j in range(A.shape[0]):
        z = ds * rate[j]
        em = math.expm1(-z)
        ph = -em / z if z > 1e-300 else 1.0
        xn = x[i, j] * (1.0 + em) + du * A[j] * ph
        x[i, j] = xn
        y -= xn
        xcn = xc[i, j] * (1.0 + em) + duc * A[j] * ph
        xc[i, j] = xcn
        yc -= xcn
    u_prev[i] = u
    uc_prev[i] = uc
    return y, yc


@numba.njit(cache=True, nogil=True, error_model="numpy", fastmath={"reassoc", "contract", "nsz", "arcp"})
def _filament_sums(g, xv, x, c):
    """sum_j g_j / ((x - x_j)^2 + c) and sum_j g_j (x - x_j) / ((x - x_j)^2 + c) over one filament's bins.

    Contiguous bins and reassociated sums let LLVM vectorise the division, ~2x faster than the strided
    scalar loop; the sums then differ from the reference's order by round-off only.  The fast-math flags
    exclude no-NaN/no-inf, so that a non-finite value still propagates to the checks of the step."""
    sq = 0.0
    sx = 0.0
    for j in range(g.shape[0]):
        dx = x - xv[j]
        q = g[j] / (dx * dx + c)
        sq += q
        sx += q * dx
    return sq, sx


@_jit
def aero_step(cfg, geo, A_w, b_w, A_k, b_k,
              sc, hist, wag_x, wag_u, kus_x, kus_u, wagc_x, wagc_u, kusc_x, kusc_u, s, speed_prev, gamma_prev,
              wg, wxv, wzv, wgt, wxt, meta, bx, bg, bz,
              u_P, u_N, bd, uNd, bdd, beta, theta, psi, dt,
              out, total, w_N):
    """One step of WingAero.step (reference: flapsim.aero.model).  Writes ``out`` (6, 3, n) (component loads
    per strip, N and N m), ``total`` (3, n) (enabled components) and ``w_N`` (n); advances the state.

    Returns 1 if a stroke reversal happened at this step, else 0.  The caller has checked the inputs.
    """
    n = u_P.shape[0]
    r, b, a, sweep = geo[0], geo[1], geo[2], geo[3]
    te_arm, le_arm, delta, dr = geo[4], geo[5], geo[6], geo[7]
    rho, kf = cfg[CFG_RHO], cfg[CFG_KF]
    exact, turn = cfg[CFG_EXACT] != 0.0, int(cfg[CFG_TURN])
    vertical, pol_on = cfg[CFG_VERT] != 0.0, cfg[CFG_POL] != 0.0
    zp, zw = cfg[CFG_PP], cfg[CFG_WP]
    ref = int(cfg[CFG_REF])
    first = sc[_STEPS] == 0.0
    time = sc[_TIME] + (0.0 if first else dt)
    x_h0 = theta  # x_h = r theta, z_h = -r sin psi (unrolled stroke plane, flapsim.aero.wake)
    spsi = math.sin(psi)

    # ---- stroke reversal: the TE of the max-chord strip changes direction (errata A6), located within the
    # step: its velocity, the displacement over each step, crosses zero at ``frac`` of this step (linear
    # interpolation of the last two displacements, each read at its step's middle, placed half a step later).
    # The reversal's instant, and with it the restart, the stroke's duration and the wake the step sees, then
    # move continuously with the wing's motion instead of jumping a whole step (see WingAero._reversal).
    reversal = 0
    frac = 0.0
    x_ref = r[ref] * x_h0 + te_arm[ref] * math.cos(beta[ref])
    if not first:
        dx = x_ref - sc[_XREF]
        d = 0.0 if abs(dx) <= 1e-12 * cfg[CFG_R] else (1.0 if dx > 0.0 else -1.0)
        if d != 0.0 and sc[_DIR] != 0.0 and d != sc[_DIR]:
            reversal = 1
            dp = sc[_DXPREV]
            frac = min(max(dp / (dp - dx), 0.0), 1.0)
            # the normal velocity the wake induces before the stroke closes, at every strip's LE, kept in the
            # w_N output until the strip loop blends it with the one after the close
            count0 = int(meta[_COUNT])
            for i in range(n):
                cb_, sb_ = math.cos(beta[i]), math.sin(beta[i])
                wx, wz = _wake_velocity(wgt, wxt, wzv, count0, i, r[i] * x_h0 - le_arm[i] * cb_,
                                        r[i] * -spsi + le_arm[i] * sb_, delta[i] * delta[i])
                w_N[i] = wx * sb_ + wz * cb_
            _finish_stroke(cfg, geo, sc, hist, wg, wxv, wzv, wgt, wxt, meta, bx, bg, bz, time - (1.0 - frac) * dt)
            # the restarts at the reversal; what they forgot, for this step's load, in the Wagner and Küssner
            # rows of ``out`` until the strip loop writes those rows
            _restart_strips(cfg, geo, wag_x, wag_u, kus_x, kus_u, wagc_x, wagc_u, kusc_x, kusc_u, A_w, b_w, A_k,
                            b_k, speed_prev, gamma_prev, wgt, wxt, wzv, int(meta[_COUNT]), u_P, u_N, bd, beta, x_h0,
                            spsi, dt, frac, w_N, out[2:4, 0, :])
        if d != 0.0:
            sc[_DIR] = d
            sc[_DXPREV] = dx
    sc[_XREF] = x_ref

    # ---- the shedding buffer: merge in place when full (SecondaryWake._compact)
    cap = bx.shape[0]
    if int(meta[_LEN]) == cap:
        m = cap // 2
        gtmp = np.empty((m, n))
        xtmp = np.empty((m, n))
        _bin(bx, bg, cap, m, n, gtmp, xtmp)
        bg[:m] = gtmp
        bx[:m] = xtmp
        meta[_LEN] = m
    row = int(meta[_LEN])
    count = int(meta[_COUNT])
    shed_bound = cfg[CFG_SHED] != 0.0
    on_w, on_k = cfg[CFG_ON_W] != 0.0, cfg[CFG_ON_K] != 0.0
    lift = 0.0
    wakeless = 0.0
    for i in range(n):
        bi, ai, rh = b[i], a[i], rho
        uP, uN, bdi = u_P[i], u_N[i], bd[i]
        if i == 0 or beta[i] != beta[i - 1]:  # a rigid wing has one pitch angle: one cos and sin per wing
            cb, sb = math.cos(beta[i]), math.sin(beta[i])
        x_h = r[i] * x_h0
        z_h = r[i] * -spsi
        u_Nm = uN - bi * bdi * ai
        u_Nr = uN + bi * bdi * (0.5 - ai)
        # quasi-steady, eqs. (23), (24)/A1, (44) with the errata
        out[0, 0, i] = 2.0 * PI * rh * bi * uP * u_Nr
        out[0, 1, i] = _suction(uN, bdi, bi, ai, rh, exact)
        out[0, 2, i] = PI * rh * bi * bi * uP * (uN * (1.0 + 2.0 * ai) - 2.0 * bdi * bi * ai * ai)
        # Polhamus, eqs. (100)-(102), acting at polhamus_point (A10)
        pN, pP = _polhamus_normal(uN, bdi, bi, ai, sweep[i], rh, exact, turn)
        out[1, 0, i] = pN
        out[1, 1, i] = pP
        out[1, 2, i] = pN * bi * (ai - zp)
        # added mass: Dirichlet eqs. (65)-(67), (76), (86), (88); Kutta-Joukowski eqs. (68)-(70), (77), (90), (92)
        out[4, 0, i] = PI * rh * bi * bi * (uNd[i] - bdd[i] * bi * ai)
        out[4, 1, i] = 0.0 if exact else -PI * rh * bi * bi * bdi * u_Nm
        out[4, 2, i] = PI * rh * bi ** 3 * ai * uNd[i] - PI * rh * bi ** 4 * bdd[i] * (ai * ai + 0.125)
        acc_r = uNd[i] + bdd[i] * bi * (0.5 - ai)
        out[5, 0, i] = 2.0 * PI * rh * bi * bi * acc_r * kf
        out[5, 1, i] = -2.0 * PI * rh * bi * bi * bdi * u_Nr * kf
        out[5, 2, i] = PI * rh * bi ** 3 * (2.0 * ai - 0.5) * acc_r * kf
        # distance travelled in semichords (A5), trapezoidal
        speed = math.hypot(uP, uN)
        if first:
            ds = 0.0
        else:
            ds = (speed + speed_prev[i]) * (0.5 * dt) / bi
            s[i] = (1.0 - frac) * ds if reversal else s[i] + ds
        speed_prev[i] = speed
        ds = (1.0 - frac) * ds  # after the restart (a reversal: _restart_strips) or the whole step (frac = 0)
        # primary wake: Wagner (Sections 6.2, 6.6)
        F = 2.0 * PI * rh * bi * uP * u_Nr
        if pol_on:
            F = F + pN
        if vertical:
            par = out[0, 1, i]
            if pol_on:
                par = par + pP
            base = F * cb + par * sb
        else:
            base = F
        gamma = TWO_PI * bi * u_Nr  # quasi-steady bound circulation, eqs. (19)-(20)
        y_w, g_w = _advance2(wag_x, wag_u, wagc_x, wagc_u, A_w, b_w, i, base, gamma, ds)
        if reversal:
            y_w += out[2, 0, i]  # what the restart forgot (_restart_strips)
        # secondary wakes at the LE through Küssner (A7, A8)
        if count:
            if reversal:
                wn = w_N[i]  # blended across the close (_restart_strips)
            else:
                wx, wz = _wake_velocity(wgt, wxt, wzv, count, i, x_h - le_arm[i] * cb, z_h + le_arm[i] * sb,
                                        delta[i] * delta[i])
                wn = wx * sb + wz * cb  # eq. (121)
            dF_K = _wake_input(uP, uN + wn, bdi, sb, cb, bi, ai, sweep[i], rh, exact, turn, pol_on, vertical) - base
        else:
            wn = 0.0
            dF_K = 0.0
        w_N[i] = wn
        dg_k = TWO_PI * bi * wn
        y_k, g_k = _advance2(kus_x, kus_u, kusc_x, kusc_u, A_k, b_k, i, dF_K, dg_k, ds)
        y_k += dF_K
        if reversal:
            y_k += out[3, 0, i]  # Duhamel with the full psi'_K (errata A7)
        # shed vorticity into the stroke's buffer (Kelvin; Shedding)
        if shed_bound:
            if on_w:
                gamma += g_w
            if on_k:
                gamma += dg_k + g_k
        bx[row, i] = x_h + te_arm[i] * cb
        bg[row, i] = gamma - gamma_prev[i]
        bz[i] += z_h - te_arm[i] * sb
        gamma_prev[i] = gamma
        arm = bi * (ai - zw)
        if vertical:
            out[2, 0, i], out[2, 1, i], out[2, 2, i] = y_w * cb, y_w * sb, y_w * cb * arm
            out[3, 0, i], out[3, 1, i], out[3, 2, i] = y_k * cb, y_k * sb, y_k * cb * arm
        else:
            out[2, 0, i], out[2, 1, i], out[2, 2, i] = y_w, 0.0, y_w * arm
            out[3, 0, i], out[3, 1, i], out[3, 2, i] = y_k, 0.0, y_k * arm
        # per strip, then the enabled total
        for q3 in range(3):
            tot = 0.0
            for c6 in range(6):
                out[c6, q3, i] *= dr[i]
                if cfg[CFG_ON + c6] != 0.0:
                    tot += out[c6, q3, i]
            total[q3, i] = tot
        lift += total[0, i] * cb + total[1, i] * sb  # F_V, eq. (130)
        wN_, wP_ = out[0, 0, i], out[0, 1, i]  # the wakeless lift (Section 6.8) for Descent.WAKELESS_MOMENTUM
        if pol_on:
            wN_ += out[1, 0, i]
            wP_ += out[1, 1, i]
        wakeless += wN_ * cb + wP_ * sb
    meta[_LEN] = row + 1
    meta[_BW] += 1.0
    if not first:
        sc[_IMPULSE] += lift * dt
        sc[_WLIMPULSE] += wakeless * dt
    sc[_TMIN] = min(sc[_TMIN], theta)
    sc[_TMAX] = max(sc[_TMAX], theta)
    sc[_STEPS] += 1.0
    sc[_TIME] = time
    return reversal
