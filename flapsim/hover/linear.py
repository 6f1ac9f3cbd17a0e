"""Linear models of hover from full simulations, their modes, and an LQR controller designed on them.

The cycle-averaged dynamics of a flapping vehicle are those of its
*stroboscopic map*: sampled once per wingbeat at the same phase, the state
``x`` (deviations from hover) evolves as ``x_{k+1} = Phi x_k + Gamma u`` for a
constant input deviation ``u``.  :func:`linearise` measures ``Phi`` and
``Gamma`` by central finite differences of full simulations (the indicial-
Polhamus aerodynamics at every step, servos, the free body), each started at
the trim with one state or input perturbed; the continuous model follows
from the matrix logarithm,

    T [[A, B], [0, 0]] = log [[Phi, Gamma], [0, I]],    T = one wingbeat,

which is exact for linear dynamics whatever the ratio of the modes' time
scales to T (a first-order difference quotient would not be).

State (12), in the hover frame (yaw of the setpoint, body pitched at the
trim): ``x, y, z`` (m, centre of mass), ``vx, vy, vz`` (m/s), ``roll, pitch,
yaw`` (rad, rotation vector of the body relative to its trim attitude, body
axes), ``p, q, r`` (rad/s, body rates).  Inputs (6): ``amplitude,
differential, bias`` (rad), ``split_cycle`` (cycles), ``frequency`` (Hz) and ``pitch_amplitude``
(rad) about the trim; LQR commands the first four.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from . import batch
from .control import _heading, _yaw_error
from .drive import CONTROL_RATE_HZ
from .trim import Trim
from .vehicle import Hummingbird
from .wingbeat import WingbeatCommand

__all__ = ["STATES", "STATE_UNITS", "INPUTS", "INPUT_UNITS", "CONTROLS", "LinearModel", "Mode", "linearise", "lqr",
           "LQRHover", "LQRWeights", "expm", "logm", "fold_negative"]

STATES = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
STATE_UNITS = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
LONGITUDINAL = ("x", "z", "vx", "vz", "pitch", "q")
LATERAL = ("y", "vy", "roll", "yaw", "p", "r")
#: Inputs of the model: every wingbeat parameter (flapsim.hover.wingbeat.LIMITS), about the trim.
INPUTS = ("amplitude", "differential", "bias", "split_cycle", "frequency", "pitch_amplitude")
INPUT_UNITS = ("rad", "rad", "rad", "cycle", "Hz", "rad")
#: The inputs LQRHover commands (frequency and pitch amplitude stay at the trim).
CONTROLS = INPUTS[:4]
#: Finite-difference steps (central), in the units above.
STATE_STEPS = (0.01, 0.01, 0.01, 0.05, 0.05, 0.05, 0.02, 0.02, 0.02, 0.5, 0.5, 0.5)
INPUT_STEPS = (0.02, 0.04, 0.02, 0.02, 0.5, 0.02)


# ---- matrix functions (numpy only) -----------------------------------------------------------------------
def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (accurate to round-off)."""
    M = np.asarray(M, dtype=float)
    norm = float(np.max(np.sum(np.abs(M), axis=1)))
    s = max(0, int(math.ceil(math.log2(norm / 0.5))) + 1) if norm > 0.5 else 0
    X = M / 2.0 ** s
    E, term = np.eye(len(M)), np.eye(len(M))
    for k in range(1, 30):
        term = term @ X / k
        E = E + term
        if float(np.max(np.abs(term))) < 1e-18:
            break
    for _ in range(s):
        E = E @ E
    return E


def logm(P: np.ndarray) -> np.ndarray:
    """Principal matrix logarithm by inverse scaling and squaring (square roots by Denman-Beavers) and a series.

    Raises ``ValueError`` if ``P`` has an eigenvalue on the closed negative real axis (no real logarithm).
    """
    P = np.asarray(P, dtype=float)
    ev = np.linalg.eigvals(P)
    if np.any((np.abs(ev.imag) < 1e-12) & (ev.real <= 0)):
        raise ValueError("logm: the matrix has an eigenvalue on the negative real axis (the map is not the "
                         "exponential of a real generator: sample it over a shorter time)")
    n, k = len(P), 0
    X = P.copy()
    while float(np.linalg.norm(X - np.eye(n), 2)) > 0.25:
        Y, Z = X.copy(), np.eye(n)
        for _ in range(100):  # Denman-Beavers: Y -> sqrt(X)
            Y, Z = 0.5 * (Y + np.linalg.inv(Z)), 0.5 * (Z + np.linalg.inv(Y))
            if float(np.max(np.abs(Y @ Y - X))) < 1e-14 * max(1.0, float(np.max(np.abs(X)))):
                break
        X, k = Y, k + 1
        if k > 60:
            raise ValueError("logm: no convergence")
    D = X - np.eye(n)
    L, term = np.zeros((n, n)), np.eye(n)
    for j in range(1, 200):
        term = term @ D
        L = L + ((-1) ** (j + 1)) * term / j
        if float(np.max(np.abs(term))) / j < 1e-17:
            break
    return L * 2.0 ** k


# ---- the linear model ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Mode:
    """One eigenvalue of A with its eigenvector's leading states."""

    eigenvalue: complex
    kind: str  # "unstable oscillatory", "stable oscillatory", "unstable real", "subsidence", "neutral"
    period_s: float | None
    time_s: float | None  # doubling time (unstable) or half-life (stable), s
    states: tuple  # the states with the largest share of the (scaled) eigenvector

    def describe(self) -> str:
        lam = self.eigenvalue
        s = f"{lam.real:+9.3f} {lam.imag:+9.3f}j 1/s  {self.kind:<22}"
        if self.period_s:
            s += f" period {self.period_s:6.3f} s"
        if self.time_s:
            s += f"  {'doubles' if lam.real > 0 else 'halves'} in {self.time_s:6.3f} s"
        return s + "  [" + ", ".join(self.states) + "]"


@dataclasses.dataclass(frozen=True)
class LinearModel:
    """``x' = A x + B u`` about a hover trim (see the module docstring for states, inputs and units).

    Attributes
    ----------
    A : ndarray (12, 12)
        1/s (rows: rates of :data:`STATES`; e.g. A[vx, pitch] in m/s^2 per rad).
    B : ndarray (12, 6)
        Rates per unit input (e.g. B[vz, amplitude] in m/s^2 per rad).
    Phi, Gamma : ndarray
        The map the model was identified from: ``beats`` wingbeats (one by default).
    period : float
        Wingbeat period T, s.
    trim : Trim
    """

    A: np.ndarray
    B: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    period: float
    trim: Trim
    inputs: tuple = INPUTS  # the columns of B: the command type's inputs
    input_units: tuple = INPUT_UNITS
    about: str = "held"  # "held": identified from held-body releases at the trim; "orbit": from the orbit

    def discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Ad, Bd)`` of the model sampled every ``dt`` seconds with the input held (zero-order hold)."""
        n, m = self.B.shape
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:] = self.A * dt, self.B * dt
        E = expm(M)
        return E[:n, :n], E[:n, n:]

    def modes(self, states=None) -> list[Mode]:
        """The eigenvalues of A (or of its block over ``states``), fastest-growing first
        (|lambda| < 0.05 1/s is "neutral"), each with the states that dominate its eigenvector (after scaling each state by a typical excursion: 1 cm, 0.1 m/s, 0.1 rad,
        1 rad/s, so that metres and radians weigh alike).  One entry per complex-conjugate pair."""
        idx = [STATES.index(s) for s in (states or STATES)]
        scale = np.array([0.01] * 3 + [0.1] * 3 + [0.1] * 3 + [1.0] * 3)[idx]
        w, V = np.linalg.eig(self.A[np.ix_(idx, idx)])
        out = []
        for i in np.argsort(-w.real, kind="stable"):
            lam = complex(w[i])
            osc = abs(lam.imag) > 1e-9 * max(1.0, abs(lam.real))
            if osc and lam.imag < 0:
                continue  # the conjugate of a pair already listed
            v = np.abs(V[:, i]) / scale
            v = v / (v.max() or 1.0)
            names = tuple(STATES[idx[j]] for j in np.argsort(-v) if v[j] > 0.3)[:4]
            if abs(lam) < 0.05:  # slower than a 14 s doubling or half-life: neutral for hover
                kind, period, t = "neutral", None, None
            elif osc:
                kind = ("unstable" if lam.real > 0 else "stable") + " oscillatory"
                period, t = 2 * math.pi / abs(lam.imag), (math.log(2) / abs(lam.real) if lam.real else None)
            else:
                kind = "unstable real" if lam.real > 0 else "subsidence"
                period, t = None, math.log(2) / abs(lam.real)
            out.append(Mode(lam, kind, period, t, names))
        return out

    def report(self) -> str:
        T = self.period  # the map's period: a whole number of wingbeats
        beat = 1.0 / float(self.trim.command.frequency)  # one wingbeat, s
        n = max(1, int(round(T / beat)))
        what = "one-wingbeat" if n == 1 else f"{n}-wingbeat"
        about = "the orbit" if self.about == "orbit" else "the trim"
        lines = [f"linear hover model about {about} (from the {what} map, T = {T * 1e3:.2f} ms; wingbeat "
                 f"{beat * 1e3:.2f} ms)",
                 "eigenvalue (1/s), kind, period, doubling time or half-life (also in wingbeats), dominant states"]
        for title, group in (("longitudinal (x, z, vx, vz, pitch, q)", LONGITUDINAL),
                             ("lateral (y, vy, roll, yaw, p, r)", LATERAL)):
            lines.append(title + ":")
            for m in self.modes(group):
                beats = []
                if m.period_s:
                    beats.append(f"period {m.period_s / beat:.0f}")
                if m.time_s:
                    beats.append(f"{'doubling' if m.eigenvalue.real > 0 else 'half-life'} {m.time_s / beat:.1f}")
                lines.append("  " + m.describe() + (f"  (beats: {', '.join(beats)})" if beats else ""))
        lines.append("insect hover for comparison (Sun & Xiong 2005, J. Exp. Biol. 208:447, bumblebee, T = 6.4 ms): "
                     "longitudinal unstable oscillatory, period 0.32 s (50 beats), doubling 0.1 s (16 beats); "
                     "subsidence, half-life 0.024 s (3.8 beats) and 0.37 s (58 beats)")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"states": list(STATES), "state_units": list(STATE_UNITS), "inputs": list(self.inputs),
                "input_units": list(self.input_units), "A": self.A.tolist(), "B": self.B.tolist(),
                "period_s": self.period,
                "modes": {name: [{"eigenvalue": [m.eigenvalue.real, m.eigenvalue.imag], "kind": m.kind,
                                  "period_s": m.period_s, "time_s": m.time_s, "states": list(m.states)}
                                 for m in self.modes(group)]
                          for name, group in (("longitudinal", LONGITUDINAL), ("lateral", LATERAL))}}


def _attitude(R_trim: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector of R relative to R_trim, body axes, rad."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, (R_trim.T @ R).ravel())
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def _state(vehicle: Hummingbird, R_trim: np.ndarray) -> np.ndarray:
    m, d = vehicle.model, vehicle.data
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    b = vehicle.torso
    R = d.xmat[b].reshape(3, 3)
    return np.concatenate([d.subtree_com[b], d.subtree_linvel[b], _attitude(R_trim, R), d.qvel[3:6]])


def _fly(vehicle: Hummingbird, trim: Trim, command: WingbeatCommand, dx: np.ndarray, beats: int, settle: int):
    """Start at the trim pose offset by ``dx``, flap ``settle`` beats with the body held, release at a stroke
    reversal, fly ``beats`` free; return the measured state at release and at the end."""
    m, d = vehicle.model, vehicle.data
    R_trim = np.zeros(9)
    q_trim = np.zeros(4)
    mujoco.mju_euler2Quat(q_trim, np.array([0.0, trim.body_pitch, 0.0]), "XYZ")
    mujoco.mju_quat2Mat(R_trim, q_trim)
    R_trim = R_trim.reshape(3, 3)
    vehicle.reset(command, position=(0.0, 0.0, 0.3), rpy=(0.0, trim.body_pitch, 0.0))
    # the attitude offset: a rotation vector in body axes about the trim attitude
    q_off = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q_off, dx[6:9] / (np.linalg.norm(dx[6:9]) or 1.0), float(np.linalg.norm(dx[6:9])))
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, q_trim, q_off)
    d.qpos[:3] = np.array([0.0, 0.0, 0.3]) + dx[:3]
    d.qpos[3:7] = q
    mujoco.mj_forward(m, d)
    vehicle.hold(settle, command.frequency)
    vehicle.release(velocity=dx[3:6], angular_velocity=dx[9:12])
    x0 = _state(vehicle, R_trim)
    vehicle.fly(int(round(beats / command.frequency / m.opt.timestep)))
    return x0, _state(vehicle, R_trim)


def _fly_orbit(vehicle: Hummingbird, orbit, command, dx: np.ndarray, beats: int, R_trim: np.ndarray):
    """Start on ``orbit`` (flapsim.hover.orbit) offset by ``dx``, fly ``beats`` with ``command``; return the
    measured state at the start and at the end."""
    from .orbit import start

    q_off = np.zeros(4)
    ang = float(np.linalg.norm(dx[6:9]))
    mujoco.mju_axisAngle2Quat(q_off, dx[6:9] / (ang or 1.0), ang)
    rpy = np.zeros(3)
    mujoco.mju_quat2Vel(rpy, q_off, 1.0)  # (the small rotation as roll, pitch, yaw: exact enough, and measured)
    start(vehicle, orbit, position=np.array([0.0, 0.0, 0.3]) + dx[:3], rpy=tuple(rpy), velocity=dx[3:6],
          angular_velocity=dx[9:12], command=command)
    x0 = _state(vehicle, R_trim)
    vehicle.fly(int(round(beats / command.frequency / vehicle.model.opt.timestep)))
    return x0, _state(vehicle, R_trim)


def linearise(vehicle: Hummingbird, trim: Trim, *, beats: int = 1, settle: int = 6, progress=None,
              threads: int | None = None, orbit=None) -> LinearModel:
    """The linear hover model of ``vehicle`` about ``trim`` (see the module docstring); 2 x (12 + k) runs
    for the k inputs of the trim's command type (6 wingbeat inputs; the robot's 4 voltage inputs), flown at
    once in ``threads`` threads on the native engine (:func:`flapsim.hover.batch.run`; the same result).

    With ``orbit`` (a :class:`flapsim.hover.orbit.Orbit` of this vehicle) each flight starts on the free
    robot's hover motion instead of from a held-body release after ``settle`` wingbeats, and the model is
    about the orbit's command and body pitch (its ``trim`` is ``trim`` with those)."""
    if beats < 1 or settle < 0:
        raise ValueError(f"beats must be >= 1 and settle >= 0, got {beats}, {settle}")
    if orbit is not None:
        from .orbit import on_orbit

        trim = on_orbit(trim, orbit)
    ctype = type(trim.command)
    inputs, units, input_steps = tuple(ctype.LIMITS), ctype.UNITS, ctype.FD_STEPS
    n, k = len(STATES), len(inputs)
    # the 2 (n + k) flights, independent: flown at once on forks of the vehicle (flapsim.hover.batch)
    jobs = []
    for j, step in enumerate(STATE_STEPS):
        for sign in (1, -1):
            dx = np.zeros(n)
            dx[j] = sign * step
            jobs.append((trim.command, dx))
    for name, step in zip(inputs, input_steps):
        for sign in (1, -1):
            jobs.append((trim.command.changed(**{name: sign * step}), np.zeros(n)))
    if orbit is not None:
        cp, sp = math.cos(trim.body_pitch), math.sin(trim.body_pitch)
        R_trim = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # the orbit's pitch, heading 0
        if progress:
            progress(f"linearise: {len(jobs)} flights of {beats} wingbeat(s) from the robot's orbit")
        flown = batch.run(vehicle, lambda v, job: _fly_orbit(v, orbit, job[0], job[1], beats, R_trim), jobs,
                          threads=threads)
    elif progress:
        progress(f"linearise: {len(jobs)} flights of {settle} + {beats} wingbeats (states +- "
                 + ", ".join(f"{s:g} {u}" for s, u in zip(STATE_STEPS, STATE_UNITS)) + "; inputs +- "
                 + ", ".join(f"{s:g} {u}" for s, u in zip(input_steps, units)) + ")")
    if orbit is None:
        flown = batch.run(vehicle, lambda v, job: _fly(v, trim, job[0], job[1], beats, settle), jobs,
                          threads=threads)
    X0p, X0m, XTp, XTm = (np.zeros((n, n)) for _ in range(4))
    for j in range(n):
        (X0p[:, j], XTp[:, j]), (X0m[:, j], XTm[:, j]) = flown[2 * j], flown[2 * j + 1]
    Phi = (XTp - XTm) @ np.linalg.inv(X0p - X0m)  # from the measured starts: exact for any start offsets
    Gamma = np.zeros((n, k))
    for j, step in enumerate(input_steps):
        (x0p, xTp), (x0m, xTm) = flown[2 * n + 2 * j], flown[2 * n + 2 * j + 1]
        # remove the part due to any difference in the measured starts
        Gamma[:, j] = ((xTp - xTm) - Phi @ (x0p - x0m)) / (2 * step)
    T = beats / trim.command.frequency
    M = np.eye(n + k)
    M[:n, :n], M[:n, n:] = Phi, Gamma
    M, folded = fold_negative(M)
    if folded and progress:
        progress(f"linearise: multiplier(s) {', '.join(f'{v:+.3f}' for v in folded)} per {beats} wingbeat(s) "
                 "folded to their magnitude (see fold_negative)")
    L = logm(M) / T
    return LinearModel(A=L[:n, :n], B=L[:n, n:], Phi=Phi, Gamma=Gamma, period=T, trim=trim, inputs=inputs,
                       input_units=tuple(units), about="held" if orbit is None else "orbit")


def fold_negative(M: np.ndarray) -> tuple[np.ndarray, list]:
    """``M`` with each real eigenvalue <= 0 replaced by its magnitude, and the values replaced.

    A map's real negative multiplier has no real generator: the deviation flips sign every sample.  The
    robot's one-wingbeat map has one (its yaw rate, -0.25 per wingbeat, measured with the reversal placed
    within the step and the filament merge linear: a yaw-rate deviation is gone within about a wingbeat and comes back reversed).  Folded to its
    magnitude it becomes a subsidence that decays as fast per wingbeat, which is what a controller that
    acts once per wingbeat or slower sees of it; the rest of the map is unchanged.

    Each one is moved by a rank-one update along its own spectral projector, ``M + (|l| - l) v u^T / (u^T v)``
    (``v``, ``u``: its right and left eigenvectors), which leaves every other eigenvalue and eigenvector as they
    are.  (Rebuilding the whole map from its eigendecomposition, as an earlier version did, is not: the
    augmented map [[Phi, Gamma], [0, I]] has a defective eigenvalue 1 (positions and inputs), its eigenvector
    matrix is near singular, and a change of 1e-8 in the flights moved the input columns of the model by
    their own size: seen as MuJoCo 4.1.0 against 4.0.1.)"""
    w, V = np.linalg.eig(M)
    neg = (np.abs(w.imag) <= 1e-12 * np.maximum(1.0, np.abs(w))) & (w.real <= 0.0)
    if not neg.any():
        return M, []
    M = np.asarray(M, dtype=float)
    wl, U = np.linalg.eig(M.T)
    out = M.copy()
    done = np.zeros(len(w), dtype=bool)
    taken = np.zeros(len(wl), dtype=bool)
    scale = max(1.0, float(np.max(np.abs(w))))
    for k in np.flatnonzero(neg):
        if done[k]:
            continue
        lam = float(w[k].real)
        # the cluster of (numerically) equal negative multipliers and as many left eigenvectors nearest them
        idx = np.flatnonzero(neg & ~done & (np.abs(w - w[k]) <= 1e-8 * scale))
        order = [j for j in np.argsort(np.abs(wl - w[k])) if not taken[j]][:len(idx)]
        Vc, Uc = _real_basis(V[:, idx]), _real_basis(U[:, order])
        if Vc is None or Uc is None or np.linalg.cond(Uc.T @ Vc) > 1e8:
            raise ValueError(f"fold_negative: the multiplier {lam:+.3g} is defective (no spectral projector)")
        out = out + (max(abs(lam), 1e-12) - lam) * (Vc @ np.linalg.solve(Uc.T @ Vc, Uc.T))
        done[idx] = True
        taken[order] = True
    # the folded map must have no real multiplier <= 0 left and keep every other one
    w2 = np.linalg.eigvals(out)
    left = (np.abs(w2.imag) <= 1e-12 * np.maximum(1.0, np.abs(w2))) & (w2.real <= 0.0)
    want = np.where(neg, np.abs(w.real), w)
    if left.any() or not np.allclose(np.sort_complex(w2), np.sort_complex(want), atol=1e-6 * scale):
        raise ValueError("fold_negative: the fold did not keep the other multipliers (a defective or clustered "
                         "negative multiplier)")
    return out, [float(v) for v in w.real[neg]]


# ---- LQR -----------------------------------------------------------------------------------------------
def _real_basis(X: np.ndarray):
    """A real orthonormal basis of the span of a cluster's (numerically real) eigenvectors ``X`` (n, k), or None
    if they span fewer than k dimensions (a defective multiplier).  LAPACK may return a repeated real
    multiplier as a pair l +- 1e-16j with conjugate eigenvectors, whose real parts alone are parallel: their
    real and imaginary parts together span the same real subspace."""
    k = X.shape[1]
    B = np.hstack([X.real, X.imag])
    Q, sv, _ = np.linalg.svd(B, full_matrices=False)
    if sv[k - 1] <= 1e-8 * sv[0]:
        return None
    return Q[:, :k]


def lqr(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, *, tol: float = 1e-12,
        max_iter: int = 100000) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: the gain ``K`` (``u = -K x``) and the Riccati solution ``P``, by iterating the Riccati map."""
    P = Q.copy()
    for _ in range(max_iter):
        BtP = Bd.T @ P
        K = np.linalg.solve(R + BtP @ Bd, BtP @ Ad)
        P_new = Q + Ad.T @ P @ (Ad - Bd @ K)
        P_new = 0.5 * (P_new + P_new.T)
        if float(np.max(np.abs(P_new - P))) <= tol * max(1.0, float(np.max(np.abs(P_new)))):
            P = P_new
            break
        P = P_new
    else:
        raise ValueError("lqr: the Riccati iteration did not converge (is the model stabilisable?)")
    BtP = Bd.T @ P
    return np.linalg.solve(R + BtP @ Bd, BtP @ Ad), P


@dataclasses.dataclass(frozen=True)
class LQRWeights:
    """Bryson's rule: the largest acceptable deviation of each state group and input (SI units).

    Attributes
    ----------
    rate_hz : float
        Controller rate, Hz (the model is discretised at it).
    position_m, velocity_m_s, angle_rad, rate_rad_s : float
        Acceptable position (m), velocity (m/s), attitude (rad) and body-rate (rad/s) deviations.  The robot's
        own default body-rate weight is 1 rad/s (:meth:`for_variant`).
    yaw_rad : float
        Acceptable yaw deviation, rad.
    integral_m_s : float
        Acceptable integral of the position error, m s (integral action: removes a steady offset that a
        trim error or a steady wind would leave).
    integral_yaw_rad_s : float
        Acceptable integral of the yaw error, rad s (integral action on yaw: the split cycle then trims a
        steady yaw moment, such as a randomised robot's asymmetry leaves, instead of a standing yaw error).
    yaw_error_limit_rad : float
        The yaw error the controller acts on (and integrates) is clipped to +- this, rad: a vehicle whose
        yaw moment is beyond the split cycle's reach turns, but its position loop, which works in the frame
        of its measured heading, still holds it in place.  The clip must leave the yaw loop the split cycle
        a vehicle needs: the robot's yaw gain is about 0.12-0.13 of split per rad, so at the former 0.3 rad (with
        the integral held within 0.3 rad s) it commanded at most about 0.08 of the 0.15 range, and randomised
        seed 7, which needs 0.12-0.13, turned at a turn a second (``tests/test_orbit.py``).
    input_fraction : float
        Acceptable input deviation as a fraction of each input's range (LIMITS).
    error_limit_m : float
        The position error the controller acts on is clipped to +- this per axis, m (a large setpoint
        change becomes a steady approach instead of saturating the wingbeat inputs).
    integral_limit_m_s : float
        The integral of the position error is held within +- this per axis, m s (anti-windup).
    integral_yaw_limit_rad_s : float
        The integral of the yaw error is held within +- this, rad s (anti-windup; see ``yaw_error_limit_rad``).
    reference_hz : float
        Setpoint changes pass through a critically damped second-order reference model of this natural
        frequency (as in the cascaded controller); the controller regulates the deviation from its position
        and velocity, Hz.  0: the setpoint itself.
    delay_steps : int
        Control periods between a reading and the command taking effect, in the design model (the sensors'
        one-wingbeat average, the wait for the next stroke reversal and the half-beat blend); the designed
        controller remembers its last ``delay_steps`` commands.  0: no delay modelled.
    """

    rate_hz: float = 68.0
    position_m: float = 0.03
    velocity_m_s: float = 0.1
    angle_rad: float = 0.1
    rate_rad_s: float = 2.0
    yaw_rad: float = 0.2
    integral_m_s: float = 0.01
    integral_yaw_rad_s: float = 0.1
    input_fraction: float = 0.05
    error_limit_m: float = 0.05
    yaw_error_limit_rad: float = 1.0
    integral_limit_m_s: float = 0.06
    integral_yaw_limit_rad_s: float = 1.0
    reference_hz: float = 0.6
    delay_steps: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.delay_steps, bool) or not isinstance(self.delay_steps, int) or not 0 <= self.delay_steps <= 20:
            raise ValueError(f"LQR weight delay_steps must be an integer in [0, 20], got {self.delay_steps!r}")
        for f in dataclasses.fields(self):
            if f.name == "delay_steps":
                continue
            v = getattr(self, f.name)
            if f.name == "reference_hz" and isinstance(v, (int, float)) and not isinstance(v, bool) and v == 0:
                continue  # 0: no reference model
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"LQR weight {f.name} must be a positive number, got {v!r}")

    @classmethod
    def for_variant(cls, variant: str, **overrides) -> "LQRWeights":
        """The default weights of a vehicle variant, with ``overrides`` (what ``sim.run`` and ``flapsim tune``
        fly).  The robot (behind its own noisy, late sensors) weighs its body rates at 1 rad/s: at 2 rad/s (both
        measured at 68 Hz) it rocked more, and of ten randomised robots flying the five scenarios 4 passed the acceptance as written
        and 8 about their own attitude, against 6 and 10 at 1 rad/s (README, randomised vehicles; their gusts
        reach 4.1-5.4 cm against 3.4-4.8).  The idealised variants (noise-free sensors by default) keep 2 rad/s:
        at 1 rad/s the passive one hovered at RMS 0.71 cm and 4.2 deg against 0.32 cm and 1.7 deg.
        The robot's LQR runs four times a wingbeat (136 Hz; its voltage command takes effect when it is
        written): at twice a wingbeat 6 of the ten randomised robots passed the acceptance as written, and
        its gusts reached 4.1-5.4 cm; at 136 Hz 7 of 10 and 3.4-4.6 cm, and 9 of 10 since each robot's hover
        is levelled by its common split (``orbit.level``; README, randomised vehicles).  The orbit's settling
        flight keeps its own weights
        (``orbit.SETTLE_LQR``, twice a wingbeat)."""
        base = {"robot": {"rate_rad_s": 1.0, "rate_hz": CONTROL_RATE_HZ}}.get(variant, {})
        return cls(**{**base, **overrides})

    def matrices(self, limits=None) -> tuple[np.ndarray, np.ndarray]:
        """Q and R; ``limits`` are the command type's input ranges (default the wingbeat command's)."""
        from .wingbeat import LIMITS

        limits = LIMITS if limits is None else limits
        dev = np.array([self.position_m] * 3 + [self.velocity_m_s] * 3 + [self.angle_rad] * 2 + [self.yaw_rad]
                       + [self.rate_rad_s] * 3 + [self.integral_m_s] * 3  # LQI integrals: position,
                       + [self.integral_yaw_rad_s])  # and yaw
        span = np.array([limits[n][1] - limits[n][0] for n in CONTROLS])
        return np.diag(1.0 / dev ** 2), np.diag(1.0 / (self.input_fraction * span) ** 2)


class LQRHover:
    """A hover controller ``u = -K x`` from an LQR design on a :class:`LinearModel` (the controller interface).

    The state comes from the sensors' reading: position and its finite-difference velocity, attitude relative to
    the trim attitude, body rates from the gyro; four more states integrate the position and yaw errors (LQI).
    The IMU's position stands in for the centre of mass (0.4 mm apart on the hummingbird).

    The position, velocity and attitude errors are taken in the frame of the vehicle's measured heading (the
    trim attitude turned to the body's yaw), and the yaw error (to the setpoint's yaw) enters on its own,
    clipped at ``yaw_error_limit_rad``: a yaw error then does not leak into the roll and pitch loops through
    a frame that no longer matches the body's, as it does when the errors are taken at the setpoint's yaw.
    """

    def __init__(self, model: LinearModel, weights: LQRWeights | None = None):
        self.model = model
        self.weights = weights or LQRWeights()
        self.rate_hz = self.weights.rate_hz
        Q, R = self.weights.matrices(type(model.trim.command).LIMITS)
        dt = 1.0 / self.rate_hz
        Ad, Bd = model.discrete(dt)
        Bd = Bd[:, :len(CONTROLS)]
        n, m = Bd.shape
        d = self.weights.delay_steps
        # augmented state: [x (12), integrals of the position and yaw errors (4), the last d commands (d m)]
        #   x_{k+1} = Ad x_k + Bd u_{k-d},  xi_{k+1} = xi_k + dt (p_k, yaw_k),  the command queue shifts by one
        ni = 4
        N = n + ni + d * m
        Aa = np.zeros((N, N))
        Aa[:n, :n], Aa[n:n + ni, n:n + ni] = Ad, np.eye(ni)
        Aa[n:n + 3, :3] = dt * np.eye(3)
        Aa[n + 3, STATES.index("yaw")] = dt
        Ba = np.zeros((N, m))
        if d == 0:
            Ba[:n] = Bd
        else:
            q0 = n + ni  # queue: slot j holds u_{k-1-j}; the oldest, u_{k-d}, acts now
            Aa[:n, q0 + (d - 1) * m: q0 + d * m] = Bd
            Ba[q0:q0 + m] = np.eye(m)
            for j in range(1, d):
                Aa[q0 + j * m: q0 + (j + 1) * m, q0 + (j - 1) * m: q0 + j * m] = np.eye(m)
        Qa = np.zeros((N, N))
        Qa[:n + ni, :n + ni] = Q
        self.K, self.P = lqr(Aa, Ba, Qa, R)
        self.closed_loop_eigenvalues = np.log(np.linalg.eigvals(Aa - Ba @ self.K).astype(complex)) * self.rate_hz
        self._xi = np.zeros(ni)
        self._queue = np.zeros(d * m)
        self._ref = None

    def reset(self, trim: Trim, setpoint) -> None:
        self.trim = trim
        self.last = {}
        self._xi = np.zeros_like(self._xi)
        self._queue = np.zeros_like(self._queue)
        self._ref = None  # reference model: position, velocity (m, m/s)

    def update(self, reading, setpoint):
        cp, sp = math.cos(self.trim.body_pitch), math.sin(self.trim.body_pitch)
        Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        heading = _heading(reading.rotation @ Ry.T)  # the body's yaw with the trim pitch taken out, rad
        cy, sy = math.cos(heading), math.sin(heading)
        Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        R_ref = Rz @ Ry
        lim = self.weights.error_limit_m
        target = np.asarray(setpoint.position, dtype=float)
        p_ref, v_ref = target, np.zeros(3)
        fr = self.weights.reference_hz
        if fr > 0:  # critically damped reference model, semi-implicit Euler (stable for w dt < 2)
            if self._ref is None:
                self._ref = (reading.position.copy(), np.zeros(3))
            w, dt = 2 * math.pi * fr, 1.0 / self.rate_hz
            p_ref, v_ref = self._ref
            v_ref = v_ref + (w * w * (target - p_ref) - 2 * w * v_ref) * dt
            p_ref = p_ref + v_ref * dt
            self._ref = (p_ref, v_ref)
        raw = Rz.T @ (reading.position - p_ref)
        e_p = np.clip(raw, -lim, lim)
        e_v = Rz.T @ (reading.velocity - v_ref)
        att = _attitude(R_ref, reading.rotation)  # roll and pitch about the trim; its yaw is second order
        att[2] += _yaw_error(heading, setpoint.yaw, self.weights.yaw_error_limit_rad)
        # the integrals are kept in the setpoint's frame (a turning vehicle keeps what they have learnt) and
        # turned into the heading's frame for the gain
        cs, ss = math.cos(heading - setpoint.yaw), math.sin(heading - setpoint.yaw)
        xi = self._xi.copy()
        xi[:2] = [cs * xi[0] + ss * xi[1], -ss * xi[0] + cs * xi[1]]
        x = np.concatenate([e_p, e_v, att, reading.gyro, xi, self._queue])
        u = -self.K @ x
        # anti-windup: the integrals are held within +- integral_limit_m_s and +- integral_yaw_limit_rad_s
        xm, ym = self.weights.integral_limit_m_s, self.weights.integral_yaw_limit_rad_s
        e_sp = np.array([cs * e_p[0] - ss * e_p[1], ss * e_p[0] + cs * e_p[1], e_p[2]])  # in the setpoint's frame
        self._xi = np.clip(self._xi + np.append(e_sp, att[2]) / self.rate_hz, [-xm] * 3 + [-ym], [xm] * 3 + [ym])
        cmd = self.trim.command.changed(**dict(zip(CONTROLS, u, strict=True)))
        if self._queue.size:  # the command as applied (saturated), newest first
            m = len(CONTROLS)
            applied = np.array(cmd.as_tuple()[:m]) - np.array(self.trim.command.as_tuple()[:m])
            self._queue = np.concatenate([applied, self._queue[:-m]])
        self.last = {"state": x, "input": u}
        return cmd
