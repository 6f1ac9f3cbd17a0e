"""The returning-wake filament: a stroke's shed events merged into point vortices (flapsim.aero.wake).

Each event is shared between the two nearest bin centres, the nearer taking the larger share linearly (1 at a
centre, 1/2 midway), so that the filament is a continuous function of where the vorticity was shed."""

import numpy as np
import pytest

from flapsim.aero import compiled
from flapsim.aero.wake import SecondaryWake

N_STRIPS, BINS = 3, 6


def _wake(x, g):
    """A wake holding the events (positions x, circulations g; each (events, strips)) of one stroke."""
    w = SecondaryWake(N_STRIPS, n_strokes=2, n_bins=BINS, capacity=64)
    for xe, ge in zip(x, g):
        w.shed(np.asarray(xe, dtype=float), np.zeros(N_STRIPS), np.asarray(ge, dtype=float))
    return w


def _events(seed=0, n=40):
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.03, 0.05, (n, N_STRIPS)), rng.normal(0.0, 1e-3, (n, N_STRIPS))


def test_the_filament_keeps_the_circulation_and_the_first_moment_of_its_strength():
    """Kelvin: the bins' circulations sum to the shed circulation; and the |gamma|-weighted mean position
    of the events is that of the bins (each bin's vortex sits at the centroid of what it holds)."""
    x, g = _events()
    w = _wake(x, g)
    G, X = w._bin(len(x), BINS)
    np.testing.assert_allclose(G.sum(axis=0), g.sum(axis=0), rtol=0, atol=1e-15)
    # the weights each bin holds: the |gamma| shares; recomputed from the output as the first moment
    share = np.zeros((BINS, N_STRIPS))
    for i in range(N_STRIPS):
        lo, hi = x[:, i].min(), x[:, i].max()
        u = (x[:, i] - lo) / (hi - lo) * BINS - 0.5
        for ue, ge in zip(u, np.abs(g[:, i])):
            k = int(np.clip(np.floor(ue), 0, BINS - 1))
            f = 0.0 if ue <= 0 or ue >= BINS - 1 else ue - k
            share[k, i] += (1 - f) * ge
            if f:
                share[k + 1, i] += f * ge
    np.testing.assert_allclose((share * X).sum(axis=0), (np.abs(g) * x).sum(axis=0), rtol=1e-12)


def test_an_event_at_a_bin_centre_goes_to_that_bin_and_one_midway_is_shared_equally():
    # events spanning [0, 6] mm: bin centres at 0.5, 1.5, ... 5.5 mm
    x = np.array([[0.0] * N_STRIPS, [6e-3] * N_STRIPS, [2.5e-3] * N_STRIPS, [4e-3] * N_STRIPS])
    g = np.array([[0.0] * N_STRIPS, [0.0] * N_STRIPS, [1.0] * N_STRIPS, [2.0] * N_STRIPS])
    G, X = _wake(x, g)._bin(4, BINS)
    np.testing.assert_allclose(G[:, 0], [0, 0, 1.0, 1.0, 1.0, 0], atol=1e-12)  # 2.5 mm: bin 2; 4 mm: half 3, half 4
    assert X[2, 0] == pytest.approx(2.5e-3) and X[4, 0] == pytest.approx(4e-3)


def test_an_event_crossing_a_bin_boundary_moves_the_filament_continuously():
    """The former nearest-bin merge moved an event's whole circulation to the next bin when it crossed a
    boundary: the filament jumped.  Now a move of 1e-9 m changes the bins by about 1e-9 / bin width of it."""
    x, g = _events(seed=1)
    lo, hi = x[:, 0].min(), x[:, 0].max()
    boundary = lo + 3 * (hi - lo) / BINS  # between bins 2 and 3 (and, now, half-way between their centres)
    j = int(np.argsort(np.abs(x[1:-1, 0] - 0.5 * (lo + hi)))[0]) + 1  # an event inside, not an extreme
    assert x[j, 0] not in (lo, hi)
    out = []
    for dx in (-1e-9, 1e-9):
        xs = x.copy()
        xs[j, 0] = boundary + dx
        out.append(_wake(xs, g)._bin(len(x), BINS))
    jump = np.abs(out[1][0] - out[0][0]).max()
    assert jump < 1e-6 * abs(g[j, 0]), (jump, g[j, 0])  # (2e-9 m of a bin width of 1.3e-2 m: 1.5e-7 of it)


def test_the_compiled_merge_is_the_reference_merge():
    for seed in range(4):
        x, g = _events(seed=seed, n=17 + seed)
        w = _wake(x, g)
        for m in (1, 2, BINS, 11):
            G, X = w._bin(len(x), m)
            Gc, Xc = np.empty((m, N_STRIPS)), np.empty((m, N_STRIPS))
            compiled._bin(w._bx, w._bg, len(x), m, N_STRIPS, Gc, Xc)
            np.testing.assert_allclose(Gc, G, rtol=1e-14, atol=1e-18)  # (the two sum the shares in other orders)
            np.testing.assert_allclose(Xc, X, rtol=1e-13, atol=1e-18)
