"""Secondary (returning) wakes of the modified Loewy model and momentum downwash.

Each strip is a two-dimensional problem in the *unrolled stroke plane*: ``X``
is the arc length along the stroke at the strip's radius (positive in the +theta
direction, the paper's "backwards" H), ``Z`` is height, positive up.  The
circulations here are counter-clockwise positive in the (X, Z) plane.  The
paper's bound circulation is clockwise positive in the (chord, normal) frame,
which has the orientation of (X, Z), so a bound circulation ``Gamma`` of the
paper is ``-Gamma`` here, and by Kelvin's theorem a change ``dGamma`` of the
paper's bound circulation sheds ``+dGamma`` (counter-clockwise) into the wake.

During a stroke the shed vorticity is collected at the trailing-edge positions
where it leaves the wing.  At stroke reversal the stroke's vorticity becomes a
straight horizontal filament (paper Section 6.6, assumption 8), represented by
``n_bins`` point vortices along the stroke's extent at the stroke's mean shedding
height, and every filament moves down by the drop ``h = u_i T/2`` (Sections
6.4-6.6, errata A8).  The most recent filament therefore lies one drop below
the wing, the n-th one n drops below, as in Loewy's sum, eq. (117).  Only the
last ``n_strokes`` filaments are kept, so memory is bounded however long the
run.  The velocity they induce at each strip's leading edge uses a
desingularised 2-D Biot-Savart kernel with core radius ``delta``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SecondaryWake", "induced_velocity", "momentum_downwash"]

TWO_PI = 2.0 * math.pi


def induced_velocity(gamma, xv, zv, x, z, delta):
    """Velocity induced at points (x, z) by 2-D point vortices.

    Parameters
    ----------
    gamma, xv, zv : ndarray, shape (..., n)
        Counter-clockwise circulations (m^2/s) and positions (m) of the
        vortices; the last axis is the strip, earlier axes are summed.
    x, z : ndarray, shape (n,)
        Where the velocity is wanted, m.
    delta : ndarray, shape (n,)
        Core radius of the desingularised kernel, m.

    Returns
    -------
    (w_x, w_z) : ndarray, shape (n,)
        ``w = sum Gamma/(2 pi) (-(z - zv), x - xv) / (d^2 + delta^2)``, m/s.
    """
    dx = x - xv
    dz = z - zv
    k = gamma / (TWO_PI * (dx * dx + dz * dz + delta * delta))
    lead = tuple(range(k.ndim - 1))
    return -(k * dz).sum(axis=lead), (k * dx).sum(axis=lead)


def momentum_downwash(mean_lift: float, rho: float, swept_area: float) -> float:
    """Hover downwash of momentum theory, ``u_i = sqrt(F / (2 rho A_S))`` (eq. 118), m/s.

    ``mean_lift`` is the mean vertical force (N), ``swept_area`` the area the
    wing sweeps (partial actuator disc, Fig. 42), m^2.  Zero when the mean lift
    is not positive or the fluid has no density.
    """
    if mean_lift <= 0.0 or rho <= 0.0 or swept_area <= 0.0:
        return 0.0
    return math.sqrt(mean_lift / (2.0 * rho * swept_area))


class SecondaryWake:
    """The returning-wake filaments of the last ``n_strokes`` strokes, per strip.

    Parameters
    ----------
    n : int
        Number of strips.
    n_strokes : int
        Number of finished strokes remembered (filaments), >= 1.
    n_bins : int
        Point vortices per filament, >= 1.
    capacity : int
        Shedding events buffered during one stroke before they are merged in
        place (a stroke longer than this keeps its circulation, spread over
        ``capacity/2`` positions).
    """

    def __init__(self, n: int, n_strokes: int = 10, n_bins: int = 24, capacity: int = 4096):
        if n_strokes < 1 or n_bins < 1:
            raise ValueError(f"n_strokes and n_bins must be >= 1, got {n_strokes}, {n_bins}")
        self.n = int(n)
        self.n_bins = int(n_bins)
        self.gamma = np.zeros((int(n_strokes), self.n_bins, self.n))
        self.x = np.zeros_like(self.gamma)
        self.z = np.zeros((int(n_strokes), 1, self.n))
        # the same filaments strip-major, (stroke, strip, bin): the compiled step's vectorised sum reads these
        self.gamma_t = np.zeros((int(n_strokes), self.n, self.n_bins))
        self.x_t = np.zeros_like(self.gamma_t)
        # counters in one array, shared with the compiled step (flapsim.aero.compiled):
        # filaments held, next ring slot, buffered shedding events, summed shedding weight
        self.meta = np.zeros(4)
        cap = max(int(capacity), 2 * self.n_bins)
        self._bx = np.zeros((cap, self.n))
        self._bg = np.zeros((cap, self.n))
        self._bz = np.zeros(self.n)

    count = property(lambda self: int(self.meta[0]), lambda self, v: self.meta.__setitem__(0, v),
                     doc="Filaments held (finished strokes remembered).")
    head = property(lambda self: int(self.meta[1]), lambda self, v: self.meta.__setitem__(1, v),
                    doc="Ring slot the next filament goes to.")
    _len = property(lambda self: int(self.meta[2]), lambda self, v: self.meta.__setitem__(2, v))
    _bw = property(lambda self: float(self.meta[3]), lambda self, v: self.meta.__setitem__(3, v))

    # -- state management ---------------------------------------------------
    def copy(self) -> "SecondaryWake":
        new = SecondaryWake.__new__(SecondaryWake)
        new.__dict__.update({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()})
        return new

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SecondaryWake):
            return NotImplemented
        L = self._len
        return (
            self.count == other.count and self.head == other.head and L == other._len
            and self._bw == other._bw
            and np.array_equal(self.gamma, other.gamma) and np.array_equal(self.x, other.x)
            and np.array_equal(self.z, other.z) and np.array_equal(self._bz, other._bz)
            and np.array_equal(self._bx[:L], other._bx[:L]) and np.array_equal(self._bg[:L], other._bg[:L])
        )

    def reset(self) -> None:
        self.gamma[:] = 0.0
        self.x[:] = 0.0
        self.gamma_t[:] = 0.0
        self.x_t[:] = 0.0
        self.z[:] = 0.0
        self.meta[:] = 0.0
        self._bz[:] = 0.0

    @property
    def nbytes(self) -> int:
        """Memory held by the wake arrays, bytes (constant over a run)."""
        return sum(a.nbytes for a in (self.gamma, self.x, self.z, self.gamma_t, self.x_t, self._bx, self._bg,
                                       self._bz))

    # -- shedding -----------------------------------------------------------
    def shed(self, x_te: np.ndarray, z_te: np.ndarray, d_gamma: np.ndarray) -> None:
        """Record counter-clockwise circulation ``d_gamma`` (m^2/s) shed at the TE positions."""
        if self._len == self._bx.shape[0]:
            self._compact()
        i = self._len
        self._bx[i] = x_te
        self._bg[i] = d_gamma
        self._bz += z_te
        self._bw += 1.0
        self._len = i + 1

    def _bin(self, L: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Merge the first ``L`` buffered events of every strip into ``m`` bins along X.

        Each event is shared between the two bins whose centres it lies between, the nearer centre taking the
        larger share, linearly (1 at a centre, 1/2 midway: "cloud-in-cell" deposition; beyond the end centres
        it goes to the end bin).
        The bins' circulations and centroids are then continuous functions of the events' positions: with the
        nearest bin instead, an event crossing a bin boundary moved its whole circulation by a bin width, and
        the simulation's state after a few wingbeats jumped as its start moved (a finite-difference
        derivative or a shooting trim saw the jumps)."""
        bx, bg = self._bx[:L], self._bg[:L]
        lo, hi = bx.min(axis=0), bx.max(axis=0)
        width = np.where(hi - lo > 0.0, hi - lo, 1.0)
        u = (bx - lo) / width * m - 0.5  # in bins from the first bin's centre
        # clamped to the end centres (not a number: bin 0, as the compiled merge does)
        u = np.where((u > 0.0) & (u < m - 1), u, np.where(u >= m - 1, m - 1.0, 0.0))
        k = u.astype(np.int64)  # (u >= 0: truncation is the floor)
        f = u - k  # the share of the next bin (0 at the end centres)
        k1 = np.minimum(k + 1, m - 1)
        col = m * np.arange(self.n)[None, :]
        flat = np.concatenate([(k + col).ravel(), (k1 + col).ravel()])
        share = np.concatenate([(1.0 - f).ravel(), f.ravel()])
        ag = np.abs(bg).ravel()
        size = m * self.n
        g = np.bincount(flat, weights=share * np.tile(bg.ravel(), 2), minlength=size)
        wa = np.bincount(flat, weights=share * np.tile(ag, 2), minlength=size)
        wx = np.bincount(flat, weights=share * np.tile(ag * bx.ravel(), 2), minlength=size)
        centre = (lo[None, :] + (np.arange(m)[:, None] + 0.5) * (hi - lo)[None, :] / m).T.ravel()
        xm = np.where(wa > 0.0, wx / np.where(wa > 0.0, wa, 1.0), centre)
        return g.reshape(self.n, m).T, xm.reshape(self.n, m).T

    def _compact(self) -> None:
        m = self._bx.shape[0] // 2
        g, xm = self._bin(self._len, m)
        self._bg[:m], self._bx[:m] = g, xm
        self._len = m

    def close_stroke(self) -> None:
        """End the current stroke: its shed vorticity becomes a filament at the stroke's mean shedding height.

        Nothing moves here; :meth:`descend` moves the filaments down afterwards."""
        if self._len:
            g, xm = self._bin(self._len, self.n_bins)
            slot = self.head
            self.gamma[slot] = g
            self.x[slot] = xm
            self.gamma_t[slot] = g.T
            self.x_t[slot] = xm.T
            self.z[slot, 0] = self._bz / self._bw
            self.head = (slot + 1) % self.gamma.shape[0]
            self.count = min(self.count + 1, self.gamma.shape[0])
        self._len = 0
        self._bz[:] = 0.0
        self._bw = 0.0

    def descend(self, dz) -> None:
        """Move every held filament by ``dz`` (m, positive up): a number, or per filament and strip, (count, 1, n)."""
        k = self.count
        if k:
            self.z[:k] += dz

    def finish_stroke(self, drop: float) -> None:
        """End the current stroke, then move all filaments, the new one included, down by ``drop`` (m).

        The prescribed descent of the paper (Section 6.6, errata A8): ``drop = u_i T/2``."""
        self.close_stroke()
        self.descend(-drop)

    def self_induced_velocity(self, delta: np.ndarray) -> np.ndarray:
        """Vertical velocity (m/s, up) at which each held filament moves under the velocity the filaments induce.

        Per strip (the 2-D problem of that radius), the velocity that all held point vortices induce at each
        vortex (Biot-Savart with the core ``delta``, m, per strip; a vortex induces nothing at its own centre),
        averaged over the vortices of each filament with weights ``|Gamma|``.  Returns shape (count, 1, n).
        By Helmholtz's vortex theorems the vortices move with the fluid; the filaments are kept straight
        (the paper's assumption 15, Section 11.1), so each moves at its vortices' mean speed."""
        k = self.count
        out = np.zeros((k, 1, self.n))
        if k == 0:
            return out
        B = self.n_bins
        g = self.gamma[:k].transpose(2, 0, 1).reshape(self.n, k * B)  # (strip, vortex)
        x = self.x[:k].transpose(2, 0, 1).reshape(self.n, k * B)
        z = np.repeat(self.z[:k, 0, :].T, B, axis=1)
        dx = x[:, :, None] - x[:, None, :]  # (strip, at, from)
        dz = z[:, :, None] - z[:, None, :]
        kern = g[:, None, :] / (TWO_PI * (dx * dx + dz * dz + (delta * delta)[:, None, None]))
        w_z = (kern * dx).sum(axis=2)  # (strip, vortex)
        a = np.abs(g).reshape(self.n, k, B)
        wsum = a.sum(axis=2)
        mean = np.where(wsum > 0.0, (a * w_z.reshape(self.n, k, B)).sum(axis=2) / np.where(wsum > 0.0, wsum, 1.0), 0.0)
        out[:, 0, :] = mean.T
        return out

    def velocity_at(self, x: np.ndarray, z: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (m/s) induced by the remembered filaments at (x, z), one point per strip."""
        if self.count == 0:
            zero = np.zeros(self.n)
            return zero, zero.copy()
        k = self.count  # slots fill from 0 until the ring is full
        return induced_velocity(self.gamma[:k], self.x[:k], self.z[:k], x, z, delta)
