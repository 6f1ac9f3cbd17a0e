"""Wingbeat pattern generators: joint angles with smooth first and second derivatives.

Pure functions of time and parameters (no MuJoCo).  Each shape returns
``(angle, rate, acceleration)`` in rad, rad/s, rad/s^2.  Times inside the cycle
are written as cycle fractions ``tau = f t`` as the literature does (Sane &
Dickinson 2001, J. Exp. Biol. 204:2607, Fig. 1); stroke reversal is at
``tau = 0`` (rear end of the stroke, start of the forward stroke) and
``tau = 1/2`` (front end).

Angle conventions follow the paper (Appendix A): the stroke angle ``theta`` is
positive towards the rear (+theta, "backwards"), so the forward stroke has
decreasing theta; the pitch ``beta`` is the angle of the chord from the stroke
plane (pi/2 is vertical with the LE up); in the forward stroke ``beta`` equals
the mid-stroke angle of attack ``alpha``, in the backward stroke ``pi - alpha``.
The deviation ``psi`` is positive downwards.

For a joint of a MuJoCo model the coupling maps these angles onto joint
positions through each joint's sign (see :class:`WingbeatPattern`).
"""

from __future__ import annotations

import dataclasses
import math

import numba

__all__ = ["StrokeShape", "PitchShape", "DeviationShape", "WingbeatPattern", "ROTATION_TIMINGS"]

TWO_PI = 2.0 * math.pi

#: The seven rotation timings of Sane & Dickinson 2001 (J. Exp. Biol. 204:2607, Fig. 6) as
#: (flip duration, flip start), cycle fractions, the flip start measured from stroke reversal (negative:
#: advanced).  All seven were flown at 180 deg stroke amplitude and 45 deg angle of attack there.
ROTATION_TIMINGS = {
    "slow-symmetric": (0.5, -0.25),
    "moderate-advanced": (0.25, -0.25),
    "advanced": (0.1, -0.1),  # "near-optimal": the rotation ends at reversal
    "short-symmetric": (0.1, -0.05),
    "delayed": (0.5, 0.0),  # lift drops greatly
    "long-advanced": (0.5, -0.5),  # the whole half-stroke before reversal spent rotating
    "short-early": (0.1, -0.5),  # a short flip just after the previous reversal
}


def _smoothstep(p: float):
    """Quintic ramp 0 -> 1 on p in [0, 1] with zero first and second derivatives at both ends."""
    if p <= 0.0:
        return 0.0, 0.0, 0.0
    if p >= 1.0:
        return 1.0, 0.0, 0.0
    return (p**3 * (10.0 - 15.0 * p + 6.0 * p * p), 30.0 * p * p * (1.0 - p) ** 2, 60.0 * p * (1.0 - p) * (1.0 - 2.0 * p))


@dataclasses.dataclass(frozen=True)
class StrokeShape:
    """Stroke (sweep) angle ``theta(t) = mean + amplitude * g(tau)``.

    ``kind="triangle"``: the smoothed triangle wave
    ``g = arcsin(K cos(2 pi tau)) / arcsin(K)`` (the Berman & Wang 2007 form of
    the smoothed triangle; ``K -> 0`` is a cosine, ``K -> 1`` a sharp
    triangle); ``kind="harmonic"``: ``g = cos(2 pi tau)``.

    Attributes
    ----------
    amplitude : float
        Half the peak-to-peak sweep, rad (> 0).
    mean : float
        Mean stroke angle (bias), rad.
    sharpness : float
        K in (0, 1) for the triangle, dimensionless.
    kind : str
    """

    amplitude: float
    mean: float = 0.0
    sharpness: float = 0.9
    kind: str = "triangle"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.amplitude) and self.amplitude > 0.0):
            raise ValueError(f"stroke amplitude must be a positive angle in rad, got {self.amplitude!r}")
        if self.kind not in ("triangle", "harmonic"):
            raise ValueError(f"stroke kind must be 'triangle' or 'harmonic', got {self.kind!r}")
        if self.kind == "triangle" and not (0.0 < self.sharpness < 1.0):
            raise ValueError(f"stroke sharpness K must lie in (0, 1), got {self.sharpness!r}")

    def __call__(self, tau: float, f: float):
        w = TWO_PI * f
        c, s = math.cos(TWO_PI * tau), math.sin(TWO_PI * tau)
        if self.kind == "harmonic":
            g, gd, gdd = c, -w * s, -w * w * c
        else:
            K = self.sharpness
            q = math.sqrt(1.0 - K * K * c * c)
            norm = math.asin(K)
            g = math.asin(K * c) / norm
            gd = -K * w * s / q / norm
            gdd = -K * w * w * c * (1.0 - K * K) / q**3 / norm
        A = self.amplitude
        return self.mean + A * g, A * gd, A * gdd


@dataclasses.dataclass(frozen=True)
class PitchShape:
    """Pitch angle with a flip at each stroke reversal.

    ``kind="trapezoid"``: ``beta`` holds ``alpha`` in the forward stroke and
    ``pi - alpha`` in the backward stroke, and flips between them over
    ``flip_duration`` (cycle fraction) starting ``flip_start`` (cycle fraction,
    negative = before reversal, "advanced") with a quintic ramp, so that the
    first and second derivatives are continuous (Sane & Dickinson 2001's
    trapezoid with smooth corners).  ``kind="harmonic"``: a
    sinusoid through the vertical at the same mid-flip times: ``beta = pi/2 - (pi/2 - alpha) sin(ph)``,
    ``ph = 2 pi (tau - flip_start - flip_duration/2)``.

    Attributes
    ----------
    alpha : float
        Mid-stroke angle of attack, rad, in (0, pi/2].
    flip_duration : float
        Cycle fraction, in (0, 1/2].
    flip_start : float
        Cycle fraction from reversal, in [-1/2, 1/2).
    kind : str
    """

    alpha: float = math.radians(45.0)
    flip_duration: float = 0.1
    flip_start: float = -0.1
    kind: str = "trapezoid"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.alpha) and 0.0 < self.alpha <= math.pi / 2):
            raise ValueError(f"pitch alpha must lie in (0, pi/2] rad, got {self.alpha!r}")
        if not (0.0 < self.flip_duration <= 0.5):
            raise ValueError(f"pitch flip_duration must lie in (0, 0.5] of a cycle, got {self.flip_duration!r}")
        if not (-0.5 <= self.flip_start < 0.5):
            raise ValueError(f"pitch flip_start must lie in [-0.5, 0.5) of a cycle, got {self.flip_start!r}")
        if self.kind not in ("trapezoid", "harmonic"):
            raise ValueError(f"pitch kind must be 'trapezoid' or 'harmonic', got {self.kind!r}")

    @classmethod
    def timing(cls, name: str, alpha: float = math.radians(45.0), kind: str = "trapezoid") -> "PitchShape":
        """A Sane & Dickinson 2001 rotation timing by name (see :data:`ROTATION_TIMINGS`)."""
        try:
            dur, start = ROTATION_TIMINGS[name]
        except KeyError:
            raise ValueError(f"unknown rotation timing {name!r}; known: {', '.join(ROTATION_TIMINGS)}") from None
        return cls(alpha=alpha, flip_duration=dur, flip_start=start, kind=kind)

    def __call__(self, tau: float, f: float):
        w = TWO_PI * f
        half = math.pi / 2 - self.alpha  # excursion from vertical
        if self.kind == "harmonic":
            ph = TWO_PI * (tau - self.flip_start - 0.5 * self.flip_duration)
            # vertical at ph = 0 (mid-flip), alpha at ph = pi/2 (mid forward stroke)
            return math.pi / 2 - half * math.sin(ph), -half * w * math.cos(ph), half * w * w * math.sin(ph)
        # Two flips a cycle: at reversal 0 (backward -> forward: pi - alpha -> alpha) and 1/2 (the reverse).
        t = (tau - self.flip_start) % 1.0
        d = self.flip_duration
        rate = 1.0 / (d / f)  # dp/dt
        if t < 0.5:  # from the flip at reversal 0 until the next
            p, pd, pdd = _smoothstep(t / d)
            s, sd, sdd = 1.0 - 2.0 * p, -2.0 * pd * rate, -2.0 * pdd * rate * rate
        else:
            p, pd, pdd = _smoothstep((t - 0.5) / d)
            s, sd, sdd = -1.0 + 2.0 * p, 2.0 * pd * rate, 2.0 * pdd * rate * rate
        # s = +1 backward stroke (pi - alpha), -1 forward stroke (alpha)
        return math.pi / 2 + half * s, half * sd, half * sdd


@dataclasses.dataclass(frozen=True)
class DeviationShape:
    """Deviation (plunge) angle, positive downwards.

    ``kind="none"``; ``"oval"``: half a sine per half-stroke,
    ``psi = amplitude sin(2 pi tau + phase)``; ``"figure8"``: a full sine per
    half-stroke, ``psi = amplitude sin(4 pi tau + phase)`` (Sane & Dickinson 2001, Fig. 1).

    Attributes
    ----------
    kind : str
    amplitude : float
        rad, >= 0.
    phase : float
        rad.
    """

    kind: str = "none"
    amplitude: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("none", "oval", "figure8"):
            raise ValueError(f"deviation kind must be 'none', 'oval' or 'figure8', got {self.kind!r}")
        if not (math.isfinite(self.amplitude) and self.amplitude >= 0.0):
            raise ValueError(f"deviation amplitude must be >= 0 rad, got {self.amplitude!r}")

    def __call__(self, tau: float, f: float):
        if self.kind == "none" or self.amplitude == 0.0:
            return 0.0, 0.0, 0.0
        n = 1.0 if self.kind == "oval" else 2.0
        w = TWO_PI * f * n
        ph = TWO_PI * n * tau + self.phase
        A = self.amplitude
        return A * math.sin(ph), A * w * math.cos(ph), -A * w * w * math.sin(ph)


@dataclasses.dataclass(frozen=True)
class WingbeatPattern:
    """Stroke, deviation and pitch of one wing as functions of time.

    Attributes
    ----------
    frequency : float
        Wingbeat frequency, Hz (> 0).
    stroke : StrokeShape
    pitch : PitchShape
    deviation : DeviationShape
    phase : float
        Cycle fraction added to ``f t`` (0: the run starts at the rear
        reversal, at the start of a forward stroke).
    """

    frequency: float
    stroke: StrokeShape
    pitch: PitchShape = dataclasses.field(default_factory=PitchShape)
    deviation: DeviationShape = dataclasses.field(default_factory=DeviationShape)
    phase: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.frequency) and self.frequency > 0.0):
            raise ValueError(f"wingbeat frequency must be positive, Hz, got {self.frequency!r}")

    def __call__(self, t: float) -> dict:
        """``{"theta": (angle, rate, acc), "psi": (...), "beta": (...)}`` at time t (s)."""
        f = self.frequency
        tau = f * t + self.phase
        return {"theta": self.stroke(tau, f), "psi": self.deviation(tau, f), "beta": self.pitch(tau, f)}


@numba.njit(cache=True, nogil=True, error_model="numpy")
def motor_voltage(amp: float, sigma: float, bias: float, f: float, tp: float, supply: float) -> float:
    """One motor's voltage of Flappy's split-cycle waveform (flapsim.hover.drive), V: a cosine of amplitude
    ``amp`` at ``f`` Hz whose first half-cycle lasts ``sigma`` of the period, on ``bias``, at ``tp`` s into the
    cycle, clipped to +-``supply``.  The Python drive and the native step both call this one law."""
    T = 1.0 / f
    if tp < sigma * T:
        u = amp * math.cos(math.pi * f * tp / sigma)
    else:
        u = amp * math.cos((2.0 * math.pi * f * tp - 2.0 * math.pi) / (2.0 * (1.0 - sigma)))
    return min(max(u + bias, -supply), supply)


#: The range of one motor's first half-cycle, cycle fraction (flapsim.hover.drive.SIGMA_RANGE).
SIGMA_LO, SIGMA_HI = 0.35, 0.65


@numba.njit(cache=True, nogil=True, error_model="numpy")
def motor_sigma(offset: float) -> float:
    """One motor's first half-cycle, cycle fraction: ``1/2 + offset`` (offset = common split -/+ split cycle for
    the left/right motor, flapsim.hover.drive) kept within [SIGMA_LO, SIGMA_HI], Flappy's split range."""
    return min(max(0.5 + offset, SIGMA_LO), SIGMA_HI)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def gust_ramp(t: float, start: float, duration: float) -> float:
    """The gust's share (0 to 1) at time ``t``: on over [start, start + duration] s, in and out over
    ``min(0.1 s, duration / 4)`` on a half cosine (flapsim.scenario.WindProfile; the native step too)."""
    if duration <= 0.0 or t <= start or t >= start + duration:
        return 0.0
    edge = min(0.1, duration / 4.0)
    up = min(1.0, (t - start) / edge, (start + duration - t) / edge)
    return 0.5 - 0.5 * math.cos(math.pi * up)
