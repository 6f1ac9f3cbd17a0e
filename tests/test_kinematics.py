"""Wingbeat pattern generators: derivatives against finite differences, shapes and timings."""

import math

import numpy as np
import pytest

from flapsim.kinematics import ROTATION_TIMINGS, DeviationShape, PitchShape, StrokeShape, WingbeatPattern

PATTERNS = [
    WingbeatPattern(0.168, StrokeShape(math.radians(80), sharpness=0.95), PitchShape.timing("advanced")),
    WingbeatPattern(34.0, StrokeShape(1.0, mean=0.1, kind="harmonic"), PitchShape(math.radians(35), 0.3, -0.1, "harmonic"),
                    DeviationShape("figure8", 0.1, 0.3)),
    WingbeatPattern(120.0, StrokeShape(0.9, sharpness=0.5), PitchShape.timing("delayed"), DeviationShape("oval", 0.05)),
]


@pytest.mark.parametrize("pattern", PATTERNS)
def test_rates_and_accelerations_match_finite_differences(pattern):
    T = 1 / pattern.frequency
    h = T * 1e-6
    for t in np.linspace(0.0131 * T, 2.9037 * T, 97):  # off the ramp corners, where the third derivative jumps
        now = pattern(t)
        plus, minus = pattern(t + h), pattern(t - h)
        for key in ("theta", "psi", "beta"):
            q, qd, qdd = now[key]
            scale = 1 + abs(qd) * T + abs(qdd) * T * T
            assert qd == pytest.approx((plus[key][0] - minus[key][0]) / (2 * h), abs=1e-5 * scale / T), key
            assert qdd == pytest.approx((plus[key][1] - minus[key][1]) / (2 * h), abs=1e-4 * scale / T**2), key


@pytest.mark.parametrize("pattern", PATTERNS)
def test_derivatives_are_continuous(pattern):
    """Second derivatives have no jumps: adjacent samples on a fine grid differ by little."""
    T = 1 / pattern.frequency
    ts = np.linspace(0, 2 * T, 20001)
    for key in ("theta", "psi", "beta"):
        acc = np.array([pattern(t)[key][2] for t in ts])
        span = np.ptp(acc) + 1e-12
        assert np.max(np.abs(np.diff(acc))) < 0.01 * span, key


def test_stroke_shape_and_direction():
    s = StrokeShape(math.radians(80), sharpness=0.99)
    f = 0.168
    assert s(0.0, f)[0] == pytest.approx(math.radians(80))  # rear reversal at tau = 0
    assert s(0.5, f)[0] == pytest.approx(-math.radians(80))
    assert s(0.25, f)[1] < 0  # forward stroke: theta decreases
    # near-constant sweep speed at mid-stroke for a sharp triangle: 2 Phi per half period
    mid = abs(s(0.25, f)[1])
    assert mid == pytest.approx(4 * math.radians(80) * f, rel=0.15)


def test_pitch_flip_timing():
    alpha = math.radians(45)
    for name, (dur, start) in ROTATION_TIMINGS.items():
        p = PitchShape.timing(name, alpha)
        assert p(start - 1e-9, 1.0)[0] == pytest.approx(math.pi - alpha)  # backward stroke before the flip
        assert p(start + dur + 1e-9, 1.0)[0] == pytest.approx(alpha)  # forward stroke after it
        assert p(start + dur / 2, 1.0)[0] == pytest.approx(math.pi / 2)  # vertical at mid-flip
        assert p(start + 0.5 + dur + 1e-9, 1.0)[0] == pytest.approx(math.pi - alpha)


@pytest.mark.parametrize(
    "build, words",
    [
        (lambda: StrokeShape(-1.0), "amplitude"),
        (lambda: StrokeShape(1.0, sharpness=1.0), "sharpness"),
        (lambda: PitchShape(alpha=2.0), "alpha"),
        (lambda: PitchShape(flip_duration=0.0), "flip_duration"),
        (lambda: PitchShape.timing("sideways"), "unknown rotation timing"),
        (lambda: DeviationShape("zigzag"), "deviation kind"),
        (lambda: WingbeatPattern(0.0, StrokeShape(1.0)), "frequency"),
    ],
)
def test_bad_parameters_are_rejected(build, words):
    with pytest.raises(ValueError, match=words):
        build()
