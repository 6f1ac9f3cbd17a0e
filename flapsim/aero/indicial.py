"""Indicial functions as sums of exponentials, integrated recursively.

An indicial function of the distance ``s`` travelled in semichords is written
``psi'(s) = 1 - sum_i A_i exp(-b_i s)`` (paper eqs. 109 and 113); its
perturbation form is ``psi(s) = psi'(s) - 1`` (eqs. 111 and 115).

The Duhamel integral of an input ``u(s)`` with a step ``u(s0)`` at the start,

    y(s) = u(s0) psi(s - s0) + int_{s0}^{s} du/dsigma psi(s - sigma) dsigma,

(eqs. 110-116 with the errata: upper limit s, and the initial step added) is
``y = -sum_i x_i`` with one state per exponential,

    x_i(s) = A_i [u(s0) e^{-b_i (s - s0)} + int du/dsigma e^{-b_i (s - sigma)} dsigma].

With ``u`` linear in ``s`` over a step of length ``ds`` the update is exact:

    x_i <- x_i e^{-b_i ds} + A_i du (1 - e^{-b_i ds}) / (b_i ds),

which becomes ``x_i + A_i du`` for a step change (``ds = 0``).  No history is
stored.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["IndicialCoefficients", "WAGNER", "KUSSNER", "IndicialState"]


@dataclasses.dataclass(frozen=True)
class IndicialCoefficients:
    """``psi'(s) = 1 - sum A_i exp(-b_i s)``: amplitudes ``A`` and rates ``b`` (per semichord)."""

    name: str
    A: tuple[float, ...]
    b: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.A) != len(self.b) or not self.A:
            raise ValueError(f"indicial set '{self.name}': A and b must be non-empty and of equal length")
        for label, vals in (("A", self.A), ("b", self.b)):
            arr = np.asarray(vals, dtype=float)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"indicial set '{self.name}': {label} contains a non-finite value")
        if any(v <= 0.0 for v in self.b):
            raise ValueError(f"indicial set '{self.name}': every rate b_i must be positive, got {self.b}")

    def value(self, s) -> np.ndarray:
        """``psi'(s)``, the indicial response to a unit step."""
        s = np.asarray(s, dtype=float)
        return 1.0 - sum(Ai * np.exp(-bi * s) for Ai, bi in zip(self.A, self.b))

    def perturbation(self, s) -> np.ndarray:
        """``psi(s) = psi'(s) - 1`` (eqs. 111, 115)."""
        return self.value(s) - 1.0

    def frequency_response(self, k) -> np.ndarray:
        """Response to ``exp(i k s)`` (k the reduced frequency): ``1 - sum A_i k/(k - i b_i)``.

        For the Wagner set this approximates Theodorsen's C(k) = H1(k) / (H1(k) + i H0(k)) (Hankel functions of
        the second kind).
        """
        k = np.asarray(k, dtype=float)
        return 1.0 - sum(Ai * k / (k - 1j * bi) for Ai, bi in zip(self.A, self.b))


#: Wagner function as printed in the paper, eq. (109) (W. P. Jones's set; errata to 109).
WAGNER = {
    "paper": IndicialCoefficients("paper", (0.165, 0.335), (0.041, 0.32)),
    "rt_jones": IndicialCoefficients("rt_jones", (0.165, 0.335), (0.0455, 0.3)),
}
#: Küssner function: the paper's Sears-Sparks set, eq. (113), and R. T. Jones's three-term set
#: (as given in J. G. Leishman, Principles of Helicopter Aerodynamics, 2nd ed., 2006, Ch. 8), the default:
#: within 0.015 of the exact function, where the Sears-Sparks set is up to 0.094 off (tests/test_indicial.py).
KUSSNER = {
    "paper": IndicialCoefficients("paper", (0.5, 0.5), (0.13, 1.0)),
    "rt_jones": IndicialCoefficients("rt_jones", (0.236, 0.513, 0.171), (0.058, 0.364, 2.42)),
}




class IndicialState:
    """Exponential states of one indicial function for ``n`` independent strips.

    Parameters
    ----------
    coeffs : IndicialCoefficients
    n : int
        Number of strips.

    The state starts "fresh": the first :meth:`advance` treats its input as a
    step from zero (an impulsive start).  :meth:`restart` zeroes the states
    but keeps the last input, so that only later *changes* of the input are
    carried (the paper's stroke-reversal rule, Section 6.6).
    """

    __slots__ = ("coeffs", "_A", "_b", "x", "u_prev")

    def __init__(self, coeffs: IndicialCoefficients, n: int):
        self.coeffs = coeffs
        self._A = np.asarray(coeffs.A, dtype=float)
        self._b = np.asarray(coeffs.b, dtype=float)
        self.x = np.zeros((int(n), self._A.size))
        self.u_prev = np.zeros(int(n))

    def copy(self) -> "IndicialState":
        new = IndicialState.__new__(IndicialState)
        new.coeffs = self.coeffs
        new._A, new._b = self._A, self._b
        new.x = self.x.copy()
        new.u_prev = self.u_prev.copy()
        return new

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, IndicialState):
            return NotImplemented
        return (
            self.coeffs == other.coeffs
            and np.array_equal(self.x, other.x)
            and np.array_equal(self.u_prev, other.u_prev)
        )

    def reset(self) -> None:
        """Back to the fresh state (no input seen)."""
        self.x[:] = 0.0
        self.u_prev[:] = 0.0

    def restart(self) -> None:
        """Forget the response so far; keep the last input (stroke reversal)."""
        self.x[:] = 0.0

    def propose(self, u: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """States after advancing by ``ds`` semichords to input ``u``, without committing."""
        z = np.multiply.outer(ds, self._b)  # (n, k)
        em = np.expm1(-z)  # e^{-z} - 1, accurate for small z
        # (1 - e^{-z})/z, equal to 1 at z = 0
        phi = np.divide(-em, z, out=np.ones_like(z), where=z > 1e-300)
        du = u - self.u_prev
        return self.x * (1.0 + em) + np.multiply.outer(du, self._A) * phi

    def commit(self, x_new: np.ndarray, u: np.ndarray) -> None:
        self.x[...] = x_new
        self.u_prev[...] = u

    def advance(self, u: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """Advance to input ``u`` over ``ds`` (per strip); return the perturbation ``y = -sum x_i``."""
        x_new = self.propose(u, ds)
        self.commit(x_new, u)
        return -x_new.sum(axis=1)

    def output(self) -> np.ndarray:
        """The current perturbation ``y = -sum_i x_i`` (same units as the input)."""
        return -self.x.sum(axis=1)
