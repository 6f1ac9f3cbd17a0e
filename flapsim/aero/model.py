"""The indicial-Polhamus model of one wing: components, wake state, one step at a time.

Usage::

    wing = Wing.from_planform(Planform.drosophila(R=0.25), 20, r_inactive=0.06)
    aero = WingAero(wing, rho=880.0)
    state = aero.initial_state()
    for t in times:
        kin = StripKinematics.from_angles(wing, theta=..., theta_dot=..., ...)
        loads = aero.step(state, kin, dt)
        lift = loads.vertical()          # N, upwards in the stroke frame

Every component is evaluated at every step, so that users can see what each
effect would be; the switches of :class:`Components` choose which act on the
wing (enter :meth:`WingLoads.total`) and which feed the wake models (the
Polhamus switch decides whether the wake sees the Polhamus-modified force,
paper Section 6.8, like the paper's ``usepolhamus``).
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ..wing import Wing
from . import strip as S
from .indicial import KUSSNER, WAGNER, IndicialCoefficients, IndicialState
from .wake import SecondaryWake, momentum_downwash

__all__ = [
    "Components",
    "WagnerDirection",
    "Shedding",
    "Descent",
    "AeroConfig",
    "StripKinematics",
    "StripLoads",
    "WingLoads",
    "WakeState",
    "WingAero",
    "COMPONENT_NAMES",
    "BACKENDS",
]

#: Names of the load components, in the paper's build-up order (Section 9).
COMPONENT_NAMES = (
    "quasi_steady",
    "polhamus",
    "wagner",
    "kussner",
    "added_mass_dirichlet",
    "added_mass_kutta",
)


@dataclasses.dataclass(frozen=True)
class Components:
    """Which load components act on the wing (all on by default)."""

    quasi_steady: bool = True
    polhamus: bool = True
    wagner: bool = True
    kussner: bool = True
    added_mass_dirichlet: bool = True
    added_mass_kutta: bool = True

    @classmethod
    def only(cls, *names: str) -> "Components":
        """Switches with exactly ``names`` on."""
        unknown = set(names) - set(COMPONENT_NAMES)
        if unknown:
            raise ValueError(f"unknown component(s) {sorted(unknown)}; known: {', '.join(COMPONENT_NAMES)}")
        return cls(**{n: (n in names) for n in COMPONENT_NAMES})

    def enabled(self) -> tuple[str, ...]:
        return tuple(n for n in COMPONENT_NAMES if getattr(self, n))


class WagnerDirection(enum.Enum):
    """Direction of the primary-wake (Wagner) correction (errata A4).

    ``NORMAL`` (default): Duhamel on the strip's normal force, correction normal
    to the chord (paper Section 6.8).  ``VERTICAL``: Duhamel on the vertical
    force, correction vertical only (what Sections 9.2 and 10.2 imply the
    paper's code did: no effect on drag).
    """

    NORMAL = "normal"
    VERTICAL = "vertical"


class Shedding(enum.Enum):
    """Which bound circulation's changes are shed into the returning wake (Kelvin's theorem, Section 6.1).

    ``BOUND`` (default): the circulation the wing carries in the model, the quasi-steady circulation
    ``Gamma_Q = 2 pi b u_Nr`` (eqs. 19-20) with its Wagner lag and the Küssner-filtered
    secondary-wake term, each through the same indicial functions as the forces (eqs. 110-116); the
    jump of the lag when the indicial states restart at a reversal (Section 6.6) is not shed, so a
    stroke's filament holds what the wing carried.  ``QUASI_STEADY``: the wakeless ``Gamma_Q``, so
    that the wake depends on the kinematics only (the one-way flow of the paper's Fig. 6; with
    :attr:`Descent.MOMENTUM` it closes a loop in which the filaments do not weaken as the lift falls).
    """

    BOUND = "bound"
    QUASI_STEADY = "quasi-steady"


class Descent(enum.Enum):
    """How the returning-wake filaments move down between strokes.

    ``SELF_INDUCED`` (default): at each reversal every filament moves for the finished stroke's
    duration at the mean vertical velocity that the filaments induce at its own vortices
    (:meth:`flapsim.aero.wake.SecondaryWake.self_induced_velocity`): Helmholtz's vortex theorems,
    the filaments kept straight as in the paper.  ``MOMENTUM``: all drop by ``u_i T/2`` (Section 6.6,
    errata A8) with ``u_i`` of eq. (118) from the model's own mean lift over the last cycle (errata
    A9).  ``WAKELESS_MOMENTUM``: the same with the mean of the quasi-steady (+ Polhamus, Section 6.8)
    lift, the paper's literal one-way flow (constant ``u_i`` once the kinematics are periodic).
    ``FIXED``: ``u_i`` is :attr:`AeroConfig.downwash`.
    """

    SELF_INDUCED = "self-induced"
    MOMENTUM = "momentum"
    WAKELESS_MOMENTUM = "wakeless-momentum"
    FIXED = "fixed"


BACKENDS = ("auto", "compiled", "reference")


def resolve_backend(backend: str) -> str:
    """``"compiled"`` or ``"reference"`` for a requested backend (``"auto"``: compiled when numba imports)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "reference":
        return backend
    try:
        from . import compiled  # noqa: F401  (numba)
    except ImportError as exc:
        if backend == "compiled":
            raise ImportError(f"backend='compiled' needs numba: {exc}") from exc
        return "reference"
    return "compiled"


def _coeffs(value, table, label) -> IndicialCoefficients:
    if isinstance(value, IndicialCoefficients):
        return value
    try:
        return table[value]
    except (KeyError, TypeError):
        raise ValueError(f"{label}: unknown coefficient set {value!r}; known: {', '.join(table)}") from None


@dataclasses.dataclass(frozen=True)
class AeroConfig:
    """Options of the indicial-Polhamus model; the defaults are the corrected model of the paper.

    Attributes
    ----------
    components : Components
        Which components act on the wing.
    kutta_fraction : float
        Fraction of the Kutta-Joukowski added mass kept: 1 by theory, 1/2 the
        paper's best fit (Fig. 22).  Dimensionless, >= 0.
    suction : Suction
        Parallel-force bookkeeping (errata A1), ``EXACT`` by default.
    turn_direction : TurnDirection
        Which normal velocity gives T_P (errata A2), ``MIDCHORD`` by default.
    polhamus_point : float
        Chordwise point (zeta, semichords from mid-chord, -1 = LE) where the
        Polhamus normal force acts (errata A10).  Default -0.5, quarter chord.
    wake_point : float
        Chordwise point where the Wagner and Küssner corrections act, default
        -0.5 (quarter chord, errata A10).
    wagner : str or IndicialCoefficients
        Wagner coefficients: ``"paper"`` (eq. 109, W. P. Jones's set; default) or ``"rt_jones"``
        (R. T. Jones 1940), or your own.  Both are within 0.01 of the exact Wagner function.
    kussner : str or IndicialCoefficients
        Küssner coefficients: ``"rt_jones"`` (default: R. T. Jones's three-term set,
        1 - 0.236 e^-0.058s - 0.513 e^-0.364s - 0.171 e^-2.42s, within 0.015 of the exact Küssner
        function) or ``"paper"`` (eq. 113, the Sears-Sparks 1941 set, up to 0.094 off for s < 1,
        e.g. 0.127 against 0.221 at s = 0.25), or your own.  The exact function is the step response
        of the Sears function referred to the leading edge (``tests/test_indicial.py``).
    wagner_direction : WagnerDirection
    shedding : Shedding
        Which circulation the wake is shed from, ``BOUND`` by default (see :class:`Shedding`).
    descent : Descent
        How the filaments move down, ``SELF_INDUCED`` by default (see :class:`Descent`).
    remembered_strokes : int
        Secondary-wake filaments kept (finished strokes), >= 1.  Default 10.
    filament_bins : int
        Point vortices per filament, >= 1.  Default 24.
    shedding_buffer : int
        Shedding events (steps) of one stroke buffered per strip before they are merged in place into
        ``shedding_buffer / 2`` positions, >= 2 ``filament_bins``.  Default 4096: a Robofly stroke at its
        timestep fits.  A stroke that fits gives the same wake whatever the size; the buffer is most of a
        wing's state (2 x 8 bytes x strips x this), which the native step copies with every MjData.
    vortex_core : float
        Core radius of the filament vortices in local semichords, > 0.
        Default 1.0.
    downwash : float or None
        The fixed downwash u_i (m/s, >= 0) of ``descent=Descent.FIXED``; None otherwise.
    swept_area_excludes_root : bool
        For eq. (118): if True the swept sector excludes the disc inboard of
        the active span; default False (the sector Phi R^2 / 2, Fig. 42).
    """

    components: Components = dataclasses.field(default_factory=Components)
    kutta_fraction: float = 1.0
    suction: S.Suction = S.Suction.EXACT
    turn_direction: S.TurnDirection = S.TurnDirection.MIDCHORD
    polhamus_point: float = -0.5
    wake_point: float = -0.5
    wagner: str | IndicialCoefficients = "paper"
    kussner: str | IndicialCoefficients = "rt_jones"
    wagner_direction: WagnerDirection = WagnerDirection.NORMAL
    shedding: Shedding = Shedding.BOUND
    descent: Descent = Descent.SELF_INDUCED
    remembered_strokes: int = 10
    filament_bins: int = 24
    shedding_buffer: int = 4096
    vortex_core: float = 1.0
    downwash: float | None = None
    swept_area_excludes_root: bool = False

    def __post_init__(self) -> None:
        def bad(name, why):
            raise ValueError(f"AeroConfig.{name}: {why}, got {getattr(self, name)!r}")

        if not isinstance(self.components, Components):
            bad("components", "must be a Components")
        if not (math.isfinite(self.kutta_fraction) and self.kutta_fraction >= 0.0):
            bad("kutta_fraction", "must be a finite number >= 0")
        for name, enum_type in (("suction", S.Suction), ("turn_direction", S.TurnDirection),
                                ("wagner_direction", WagnerDirection), ("shedding", Shedding),
                                ("descent", Descent)):
            if not isinstance(getattr(self, name), enum_type):
                bad(name, f"must be a {enum_type.__name__}")
        for name in ("polhamus_point", "wake_point"):
            v = getattr(self, name)
            if not (math.isfinite(v) and -1.0 <= v <= 1.0):
                bad(name, "must lie on the chord, -1 <= zeta <= 1")
        for name in ("remembered_strokes", "filament_bins", "shedding_buffer"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                bad(name, "must be an integer >= 1")
        if self.shedding_buffer < 2 * self.filament_bins:
            bad("shedding_buffer", f"must hold at least 2 filament_bins ({2 * self.filament_bins}) events")
        if not (math.isfinite(self.vortex_core) and self.vortex_core > 0.0):
            bad("vortex_core", "must be a positive number of semichords")
        if self.descent is Descent.FIXED:
            if self.downwash is None or not (math.isfinite(self.downwash) and self.downwash >= 0.0):
                bad("downwash", "must be a finite speed >= 0 m/s with descent=Descent.FIXED")
        elif self.downwash is not None:
            bad("downwash", f"is used only with descent=Descent.FIXED (descent is {self.descent.name})")
        _coeffs(self.wagner, WAGNER, "AeroConfig.wagner")
        _coeffs(self.kussner, KUSSNER, "AeroConfig.kussner")

    @classmethod
    def paper_literal(cls, **changes) -> "AeroConfig":
        """The paper's one-way wake: the wakeless circulation shed, ``u_i`` from the wakeless mean lift.

        Everything the returning wake does then follows from the kinematics alone (Fig. 6, Section 11.1:
        "the wake moves under constant downwash velocity u_i")."""
        return cls(**{"shedding": Shedding.QUASI_STEADY, "descent": Descent.WAKELESS_MOMENTUM, **changes})


def _as_strip_array(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"StripKinematics.{name} must be a scalar or have shape ({n},), got {arr.shape}")
    return arr


@dataclasses.dataclass(frozen=True)
class StripKinematics:
    """Kinematics of every strip at one instant; arrays of shape ``(n_strips,)``.

    Attributes
    ----------
    u_P, u_N : ndarray
        Fluid velocity relative to the wing at the hinge, parallel (towards the
        TE) and normal (towards the upper side), m/s.
    beta_dot : ndarray
        Pitch rate, rad/s (positive pitching up).
    u_N_dot : ndarray
        Rate of change of u_N in the wing frame, m/s^2 (eq. 62, errata).
    beta_ddot : ndarray
        Pitch acceleration, rad/s^2.
    beta : ndarray
        Pitch angle of the chord from the stroke plane, rad (paper Fig. 36):
        0 chord horizontal with the LE towards -theta, pi/2 chord vertical with
        the LE up.
    theta : float
        Stroke (sweep) angle, rad; positive towards the paper's +theta
        ("backwards", the direction of u_H).
    psi : float
        Deviation (plunge) angle, rad, positive downwards (paper's +psi).
    """

    u_P: np.ndarray
    u_N: np.ndarray
    beta_dot: np.ndarray
    u_N_dot: np.ndarray
    beta_ddot: np.ndarray
    beta: np.ndarray
    theta: float
    psi: float = 0.0

    @classmethod
    def from_angles(
        cls,
        wing: Wing,
        *,
        theta: float,
        theta_dot: float,
        theta_ddot: float,
        beta: float,
        beta_dot: float,
        beta_ddot: float,
        psi: float = 0.0,
        psi_dot: float = 0.0,
        psi_ddot: float = 0.0,
    ) -> "StripKinematics":
        """Kinematics of a wing with a fixed root in still fluid, from its joint angles.

        Velocities of the fluid relative to the hinge at radius r (eqs.
        119-122, with the errata's cos psi in 119):
        ``u_H = -r theta_dot cos psi``, ``u_V = r psi_dot``,
        ``u_N = u_H sin beta + u_V cos beta``, ``u_P = u_H cos beta - u_V sin beta``,
        and ``u_N_dot = du_H/dt sin beta + du_V/dt cos beta + beta_dot u_P``
        (eq. 62 with coefficient 1, errata).
        """
        r = wing.r
        cpsi, spsi = math.cos(psi), math.sin(psi)
        sb, cb = math.sin(beta), math.cos(beta)
        u_H = -r * theta_dot * cpsi
        u_V = r * psi_dot
        du_H = -r * (theta_ddot * cpsi - theta_dot * psi_dot * spsi)
        du_V = r * psi_ddot
        u_N = u_H * sb + u_V * cb
        u_P = u_H * cb - u_V * sb
        n = wing.n_strips
        return cls(
            u_P=u_P,
            u_N=u_N,
            beta_dot=np.full(n, float(beta_dot)),
            u_N_dot=du_H * sb + du_V * cb + beta_dot * u_P,
            beta_ddot=np.full(n, float(beta_ddot)),
            beta=np.full(n, float(beta)),
            theta=float(theta),
            psi=float(psi),
        )

    _STRIP_FIELDS = ("u_P", "u_N", "beta_dot", "u_N_dot", "beta_ddot", "beta")

    def validated(self, n: int) -> "StripKinematics":
        """This kinematics with every per-strip field a float array of shape ``(n,)``; raises on bad input.

        Returns ``self`` when nothing needs converting (the common case).
        """
        fields = None
        for name in self._STRIP_FIELDS:
            v = getattr(self, name)
            if not (type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (n,)):
                fields = fields or {f: getattr(self, f) for f in self._STRIP_FIELDS}
                fields[name] = _as_strip_array(name, v, n)
        kin = self if fields is None else StripKinematics(**fields, theta=self.theta, psi=self.psi)
        # One reduction: any NaN or inf in any field makes the sum non-finite.
        total = kin.u_P + kin.u_N + kin.beta_dot + kin.u_N_dot + kin.beta_ddot + kin.beta
        if not (np.isfinite(total).all() and math.isfinite(kin.theta) and math.isfinite(kin.psi)):
            for name in self._STRIP_FIELDS + ("theta", "psi"):
                if not np.all(np.isfinite(getattr(kin, name))):
                    raise ValueError(f"StripKinematics.{name} contains a non-finite value")
        return kin


class StripLoads:
    """Loads of one component on every strip, in the wing frame (views into :class:`WingLoads`).

    Attributes
    ----------
    F_N : ndarray
        Normal force on each strip, N (towards the wing's upper side).
    F_P : ndarray
        Parallel force, N (towards the LE).
    M : ndarray
        Pitching moment about the hinge, N m (positive pitching up).
    zeta : ndarray
        Chordwise point (semichords, -1 LE, +1 TE) where F_N acts so that it
        gives M about the hinge; the hinge itself where F_N is zero.
    """

    __slots__ = ("F_N", "F_P", "M", "_b", "_a")

    def __init__(self, F_N, F_P, M, *, b, a):
        self.F_N, self.F_P, self.M = F_N, F_P, M
        self._b, self._a = b, a

    @property
    def zeta(self) -> np.ndarray:
        arm = self.F_N * self._b
        safe = np.abs(arm) > 1e-300
        return np.where(safe, self._a - self.M / np.where(safe, arm, 1.0), self._a)

    def __repr__(self) -> str:
        return f"StripLoads(F_N={self.F_N!r}, F_P={self.F_P!r}, M={self.M!r})"


class WingLoads:
    """All loads of one wing at one step, with the wake diagnostics.

    Attributes
    ----------
    array : ndarray, shape (n_components, 3, n_strips)
        Per component (in :data:`COMPONENT_NAMES` order) the normal force (N),
        parallel force (N) and hinge moment (N m) of every strip.
    components : dict of str to StripLoads
        The same, by name: every component, whether or not it acts.
    enabled : tuple of str
        The components that act on the wing.
    beta : ndarray
        Pitch angle of each strip, rad, to resolve into the stroke frame.
    time : float
        Simulation time of the step, s.
    downwash : float
        Current u_i, m/s.
    w_N : ndarray
        Normal velocity induced by the secondary wakes at each LE, m/s.
    s : ndarray
        Distance travelled since the start of the stroke, semichords.
    stroke : int
        Number of stroke reversals so far.
    reversal : bool
        True if a stroke reversal happened at this step.
    """

    def __init__(self, array, mask, *, beta, b, a, time, downwash, w_N, s, stroke, reversal, total=None):
        self.array = array
        self._mask = mask
        self.enabled = tuple(n for n, on in zip(COMPONENT_NAMES, mask) if on)
        self.beta, self.b, self.a = beta, b, a
        self.time, self.downwash, self.w_N, self.s = time, downwash, w_N, s
        self.stroke, self.reversal = stroke, reversal
        self._total = array[mask].sum(axis=0) if total is None else total

    @property
    def components(self) -> dict:
        return {n: StripLoads(*self.array[i], b=self.b, a=self.a) for i, n in enumerate(COMPONENT_NAMES)}

    def _select(self, name, names) -> np.ndarray:
        if name is not None:
            return self.array[COMPONENT_NAMES.index(name)]
        if names is None:
            return self._total
        idx = [COMPONENT_NAMES.index(n) for n in names]
        return self.array[idx].sum(axis=0) if idx else np.zeros_like(self._total)

    def total(self, names=None) -> StripLoads:
        """Sum of the enabled components (or of ``names``)."""
        return StripLoads(*self._select(None, names), b=self.b, a=self.a)

    def _resolved(self, name, names):
        FN, FP, _ = self._select(name, names)
        sb, cb = np.sin(self.beta), np.cos(self.beta)
        return FN * cb + FP * sb, -FN * sb + FP * cb

    def vertical(self, name: str | None = None, names=None) -> float:
        """Vertical force (paper's F_V, upwards in the stroke frame, eq. 130), N."""
        return float(np.sum(self._resolved(name, names)[0]))

    def horizontal(self, name: str | None = None, names=None) -> float:
        """Horizontal force (paper's F_H, towards -theta, eq. 131), N."""
        return float(np.sum(self._resolved(name, names)[1]))

    def hinge_moment(self, name: str | None = None, names=None) -> float:
        """Pitching moment about the pitch axis, N m (positive pitching up)."""
        return float(np.sum(self._select(name, names)[2]))


#: Scalars of a WakeState, in the order of its ``sc`` array (shared with flapsim.aero.compiled).
_SCALARS = ("steps", "time", "direction", "x_ref_prev", "t_reversal", "strokes", "downwash",
            "lift_impulse", "theta_min", "theta_max", "hist_n", "wakeless_impulse", "dx_prev")
_HIST_N = _SCALARS.index("hist_n")
_INT_SCALARS = {"steps", "direction", "strokes"}


def _scalar(i: int, name: str):
    if name in _INT_SCALARS:
        return property(lambda self: int(self.sc[i]), lambda self, v: self.sc.__setitem__(i, v))
    return property(lambda self: float(self.sc[i]), lambda self, v: self.sc.__setitem__(i, v))


class WakeState:
    """The memory of one wing's aerodynamics: everything that carries from step to step.

    Advance it with :meth:`WingAero.step`.  It can be copied
    (:meth:`copy`), compared (``==``) and reset (:meth:`reset`).  Its memory
    is fixed at construction.
    """

    def __init__(self, n: int, config: AeroConfig):
        self.wagner = IndicialState(_coeffs(config.wagner, WAGNER, "wagner"), n)
        self.kussner = IndicialState(_coeffs(config.kussner, KUSSNER, "kussner"), n)
        # the same indicial functions on the bound circulation, for the shedding (Shedding.BOUND)
        self.wagner_circ = IndicialState(self.wagner.coeffs, n)
        self.kussner_circ = IndicialState(self.kussner.coeffs, n)
        self.wake = SecondaryWake(n, config.remembered_strokes, config.filament_bins, config.shedding_buffer)
        self.s = np.zeros(n)
        self.speed_prev = np.zeros(n)
        self.gamma_prev = np.zeros(n)
        self.sc = np.zeros(len(_SCALARS))  # the scalars below, in one array shared with the compiled step
        # (lift impulse N s, duration s, min and max stroke angle rad, wakeless lift impulse N s) of the last
        # two finished strokes, oldest first; the first 2 - len(history) rows are unused
        self.hist = np.zeros((2, 5))
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first step (the next step starts impulsively)."""
        self.wagner.reset()
        self.kussner.reset()
        self.wagner_circ.reset()
        self.kussner_circ.reset()
        self.wake.reset()
        self.s[:] = 0.0
        self.speed_prev[:] = 0.0
        self.gamma_prev[:] = 0.0
        self.sc[:] = 0.0  # in place: the compiled step may hold these arrays
        self.theta_min = math.inf
        self.theta_max = -math.inf
        self.hist[:] = 0.0

    @property
    def history(self) -> list[tuple[float, float, float, float, float]]:
        """(lift impulse N s, duration s, min and max stroke angle rad, wakeless lift impulse N s) of the last
        finished strokes (<= 2)."""
        n = int(self.sc[_HIST_N])
        return [tuple(float(v) for v in row) for row in self.hist[2 - n:]]

    def _push_history(self, row) -> None:
        self.hist[0] = self.hist[1]
        self.hist[1] = row
        self.sc[_HIST_N] = min(self.sc[_HIST_N] + 1, 2)

    steps = _scalar(0, "steps")  # accepted steps since the reset
    time = _scalar(1, "time")  # s
    direction = _scalar(2, "direction")  # sign of the reference TE's motion along the stroke
    x_ref_prev = _scalar(3, "x_ref_prev")  # m
    t_reversal = _scalar(4, "t_reversal")  # time of the last reversal, s
    strokes = _scalar(5, "strokes")  # reversals so far
    downwash = _scalar(6, "downwash")  # u_i, m/s
    lift_impulse = _scalar(7, "lift_impulse")  # of the current stroke, N s
    theta_min = _scalar(8, "theta_min")  # of the current stroke, rad
    theta_max = _scalar(9, "theta_max")
    wakeless_impulse = _scalar(11, "wakeless_impulse")  # of the current stroke, N s (quasi-steady + Polhamus)
    dx_prev = _scalar(12, "dx_prev")  # the reference TE's last non-zero displacement over a step, m

    def copy(self) -> "WakeState":
        new = WakeState.__new__(WakeState)
        for k, v in self.__dict__.items():
            if k == "_kernel_args":  # bound to this state's arrays
                continue
            if isinstance(v, np.ndarray):
                v = v.copy()
            elif isinstance(v, (IndicialState, SecondaryWake)):
                v = v.copy()
            new.__dict__[k] = v
        return new

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, WakeState):
            return NotImplemented
        for k, v in self.__dict__.items():
            if k == "_kernel_args":
                continue
            w = other.__dict__.get(k)
            if isinstance(v, np.ndarray):
                if not np.array_equal(v, w):
                    return False
            elif v != w:
                return False
        return True

    @property
    def nbytes(self) -> int:
        """Bytes held by the state arrays (bounded: fixed at construction)."""
        arrays = [self.s, self.speed_prev, self.gamma_prev, self.wagner.x, self.wagner.u_prev,
                  self.kussner.x, self.kussner.u_prev, self.wagner_circ.x, self.wagner_circ.u_prev,
                  self.kussner_circ.x, self.kussner_circ.u_prev]
        return self.wake.nbytes + sum(a.nbytes for a in arrays)


class WingAero:
    """The indicial-Polhamus aerodynamics of one wing.

    Parameters
    ----------
    wing : Wing
        Geometry and strips.
    rho : float
        Fluid density, kg/m^3 (>= 0; 0 gives zero force).
    config : AeroConfig
        Model options.
    backend : {"auto", "compiled", "reference"}
        ``"reference"``: the numpy code of this module, the definition of the
        model.  ``"compiled"``: the same step as one numba kernel
        (:mod:`flapsim.aero.compiled`), ~50x faster, equal to round-off.
        ``"auto"`` (default): compiled if numba can be imported.
    """

    def __init__(self, wing: Wing, *, rho: float, config: AeroConfig | None = None, backend: str = "auto"):
        if not isinstance(wing, Wing):
            raise TypeError(f"wing must be a flapsim.Wing, got {type(wing).__name__}")
        rho = float(rho)
        if not (math.isfinite(rho) and rho >= 0.0):
            raise ValueError(f"fluid density rho must be a finite number >= 0 kg/m^3, got {rho!r}")
        self.wing = wing
        self.rho = rho
        self.config = AeroConfig() if config is None else config
        if not isinstance(self.config, AeroConfig):
            raise TypeError(f"config must be an AeroConfig, got {type(self.config).__name__}")
        self._b = wing.b
        self._a = wing.a
        self._ref = int(np.argmax(wing.b))  # max-chord strip: reversal detection (Section 5.5)
        self._delta = self.config.vortex_core * wing.b
        self._te_arm = wing.b * (1.0 - wing.a)  # hinge to TE along the chord, m
        self._le_arm = wing.b * (1.0 + wing.a)  # hinge to LE, m
        self._zeros = np.zeros(wing.n_strips)
        self._zeros.setflags(write=False)
        self._mask = np.array([getattr(self.config.components, n) for n in COMPONENT_NAMES])
        self._out = np.zeros((len(COMPONENT_NAMES), 3, wing.n_strips))  # scratch, per unit span
        self.backend = resolve_backend(backend)
        if self.backend == "compiled":
            from . import compiled

            self._kernel = compiled.aero_step
            self._cfg = compiled.pack_config(self)
            self._geo = compiled.pack_geometry(self)

    def initial_state(self) -> WakeState:
        return WakeState(self.wing.n_strips, self.config)

    # -- the wakeless force that the wake models work on --------------------
    def _wake_input(self, u_P, u_N, beta_dot, sb, cb, pol=None):
        """Force per unit span seen by the wake models, N/m: the quasi-steady normal force,
        plus the Polhamus one when Polhamus is on (paper Section 6.8), or their
        vertical resultant with ``WagnerDirection.VERTICAL`` (eq. 130).
        ``pol`` is the Polhamus ``(F_N, F_P, M)`` at these kinematics if already known.
        """
        b, a, rho, cfg = self._b, self._a, self.rho, self.config
        F = 2.0 * math.pi * rho * b * u_P * (u_N + b * beta_dot * (0.5 - a))  # eq. (23)
        if cfg.components.polhamus:
            if pol is None:
                pol = S.polhamus(u_N=u_N, beta_dot=beta_dot, b=b, a=a, phi=self.wing.phi, rho=rho,
                                 suction=cfg.suction, turn=cfg.turn_direction, zeta=cfg.polhamus_point)
            F = F + pol[0]
        if cfg.wagner_direction is WagnerDirection.VERTICAL:
            par = S.leading_edge_suction(u_N=u_N, beta_dot=beta_dot, b=b, a=a, rho=rho, suction=cfg.suction)
            if cfg.components.polhamus:
                par = par + pol[1]
            return F * cb + par * sb
        return F

    def step(self, state: WakeState, kin: StripKinematics, dt: float) -> WingLoads:
        """Loads at the end of a step of ``dt`` seconds with kinematics ``kin``; advances ``state``.

        The first step after :meth:`WakeState.reset` starts impulsively (its
        ``dt`` only sets the time).  Bad input raises ``ValueError`` before the
        state changes.
        """
        n = self.wing.n_strips
        kin = kin.validated(n)
        dt = float(dt)
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"time step dt must be a finite number >= 0 s, got {dt!r}")
        if self.backend == "compiled":
            return self._step_compiled(state, kin, dt)
        return self._step_reference(state, kin, dt)

    def kernel_arguments(self, state: WakeState) -> tuple:
        """The compiled kernel's leading arguments for ``state`` (see :func:`flapsim.aero.compiled.aero_step`).

        The arrays of a state never change identity (reset works in place), so the tuple is made once.
        """
        cached = state.__dict__.get("_kernel_args")
        if cached is not None and cached[0] is self:
            return cached[1]
        wk = state.wake
        args = (self._cfg, self._geo, state.wagner._A, state.wagner._b, state.kussner._A, state.kussner._b,
                state.sc, state.hist, state.wagner.x, state.wagner.u_prev, state.kussner.x, state.kussner.u_prev,
                state.wagner_circ.x, state.wagner_circ.u_prev, state.kussner_circ.x, state.kussner_circ.u_prev,
                state.s, state.speed_prev, state.gamma_prev, wk.gamma, wk.x, wk.z, wk.gamma_t, wk.x_t, wk.meta, wk._bx,
                wk._bg, wk._bz)
        state.__dict__["_kernel_args"] = (self, args)
        return args

    def _step_compiled(self, state: WakeState, kin: StripKinematics, dt: float) -> WingLoads:
        n = self.wing.n_strips
        out = np.empty((len(COMPONENT_NAMES), 3, n))
        total = np.empty((3, n))
        w_N = np.empty(n)
        reversal = self._kernel(*self.kernel_arguments(state), kin.u_P, kin.u_N, kin.beta_dot, kin.u_N_dot,
                                kin.beta_ddot, kin.beta, kin.theta, kin.psi, dt, out, total, w_N)
        return WingLoads(out, self._mask, beta=kin.beta, b=self._b, a=self._a, time=state.time,
                         downwash=state.downwash, w_N=w_N, s=state.s.copy(), stroke=state.strokes,
                         reversal=bool(reversal), total=total)

    def _step_reference(self, state: WakeState, kin: StripKinematics, dt: float) -> WingLoads:
        n = self.wing.n_strips
        cfg, rho = self.config, self.rho
        b, a, r = self._b, self._a, self.wing.r
        u_P, u_N, bd, beta = kin.u_P, kin.u_N, kin.beta_dot, kin.beta
        first = state.steps == 0
        time = state.time + (0.0 if first else dt)

        # ---- geometry in the unrolled stroke plane (see flapsim.aero.wake) --
        cb, sb = np.cos(beta), np.sin(beta)
        x_h = r * kin.theta
        z_h = r * -math.sin(kin.psi)
        x_te = x_h + self._te_arm * cb
        z_te = z_h - self._te_arm * sb

        x_le = x_h - self._le_arm * cb
        z_le = z_h + self._le_arm * sb

        # ---- stroke reversal: the TE of the max-chord strip changes direction (errata A6), within the step
        reversal, frac = False, 0.0
        if not first:
            dx = x_te[self._ref] - state.x_ref_prev
            d = 0 if abs(dx) <= 1e-12 * self.wing.R else (1 if dx > 0.0 else -1)
            if d and state.direction and d != state.direction:
                reversal = True
                frac = self._reversal(state.dx_prev, dx)
                w_x, w_z = state.wake.velocity_at(x_le, z_le, self._delta)  # the wake before the close
                w_N_pre = w_x * sb + w_z * cb
                self._finish_stroke(state, time - (1.0 - frac) * dt)
            if d:
                state.direction = d
                state.dx_prev = dx
        state.x_ref_prev = float(x_te[self._ref])

        # ---- wakeless components, per unit span: rows of (F_N, F_P, M) ------
        out = self._out
        out[0] = S.quasi_steady(u_P=u_P, u_N=u_N, beta_dot=bd, b=b, a=a, rho=rho, suction=cfg.suction)
        pol = S.polhamus(u_N=u_N, beta_dot=bd, b=b, a=a, phi=self.wing.phi, rho=rho, suction=cfg.suction,
                         turn=cfg.turn_direction, zeta=cfg.polhamus_point)
        out[1] = pol
        out[4] = S.added_mass_dirichlet(u_N=u_N, u_N_dot=kin.u_N_dot, beta_dot=bd, beta_ddot=kin.beta_ddot,
                                        b=b, a=a, rho=rho, suction=cfg.suction)
        out[5] = S.added_mass_kutta(u_N=u_N, u_N_dot=kin.u_N_dot, beta_dot=bd, beta_ddot=kin.beta_ddot,
                                    b=b, a=a, rho=rho)
        out[5] *= cfg.kutta_fraction

        # ---- distance travelled in semichords (errata A5), trapezoidal --------
        speed = np.hypot(u_P, u_N)
        if first:
            ds = np.zeros(n)
        else:
            ds = (speed + state.speed_prev) * (0.5 * dt) / b
        state.speed_prev[:] = speed
        ds_after = (1.0 - frac) * ds  # after the restart (a reversal: frac of the step before it) or the whole step
        if reversal:
            state.s[:] = 0.0
        state.s += ds_after

        # ---- the inputs of the indicial states -----------------------------------------------
        base = self._wake_input(u_P, u_N, bd, sb, cb, pol)
        gamma = (2.0 * math.pi) * b * (u_N + b * bd * (0.5 - a))  # quasi-steady bound circulation, eqs. (19)-(20)
        if state.wake.count:  # (a reversal closes a stroke that shed: count >= 1 after it)
            w_x, w_z = state.wake.velocity_at(x_le, z_le, self._delta)
            w_N = w_x * sb + w_z * cb  # eq. (121) for the induced velocity
            if reversal:  # the part of the step before the reversal sees the wake before the stroke closed
                w_N = w_N + frac * (w_N_pre - w_N)
            dF_K = self._wake_input(u_P, u_N + w_N, bd, sb, cb) - base
        else:
            w_N = dF_K = self._zeros
        dg_k = (2.0 * math.pi) * b * w_N  # the secondary wake's change of the circulation (u_N -> u_N + w_N)
        kept_w = kept_k = 0.0
        if reversal:  # the indicial states restart at the reversal's instant (Section 6.6)
            kept_w, kept_k = self._restart_within(state, frac, ds, base, gamma, dF_K, dg_k)

        # ---- primary wake: Wagner, Duhamel recursively (Sections 6.2, 6.6) ---
        y_w = state.wagner.advance(base, ds_after) + kept_w

        # ---- secondary wakes: Loewy sum at the LE, through Küssner (A7, A8) ---
        y_k = dF_K + state.kussner.advance(dF_K, ds_after) + kept_k  # the full psi'_K (errata A7)

        # ---- shed vorticity of this step into the stroke's filament (Kelvin, Section 6.1) ------
        g_w = state.wagner_circ.advance(gamma, ds_after)  # its Wagner lag, as for the force (eq. 112)
        g_k = dg_k + state.kussner_circ.advance(dg_k, ds_after)  # through psi'_K, as for the force (A7)
        if cfg.shedding is Shedding.BOUND:
            comps = cfg.components
            gamma = gamma + (g_w if comps.wagner else 0.0) + (g_k if comps.kussner else 0.0)
        state.wake.shed(x_te, z_te, gamma - state.gamma_prev)
        state.gamma_prev[:] = gamma

        # ---- wake corrections, acting at wake_point ----------------------------
        arm = b * (a - cfg.wake_point)
        if cfg.wagner_direction is WagnerDirection.VERTICAL:
            out[2] = (y_w * cb, y_w * sb, y_w * cb * arm)  # eqs. (132)-(133) with F_H = 0
            out[3] = (y_k * cb, y_k * sb, y_k * cb * arm)
        else:
            out[2, 0], out[2, 1], out[2, 2] = y_w, 0.0, y_w * arm
            out[3, 0], out[3, 1], out[3, 2] = y_k, 0.0, y_k * arm

        loads = WingLoads(
            out * self.wing.dr, self._mask, beta=beta, b=b, a=a, time=time, downwash=state.downwash,
            w_N=w_N, s=state.s.copy(), stroke=state.strokes, reversal=reversal,
        )

        # ---- bookkeeping for the momentum downwash ----------------------------
        if not first:
            FN, FP, _ = loads._total
            state.lift_impulse += float(np.dot(FN, cb) + np.dot(FP, sb)) * dt  # F_V, eq. (130)
            wl = loads.array[0] + (loads.array[1] if cfg.components.polhamus else 0.0)  # wakeless (Section 6.8)
            state.wakeless_impulse += float(np.dot(wl[0], cb) + np.dot(wl[1], sb)) * dt
        state.theta_min = min(state.theta_min, kin.theta)
        state.theta_max = max(state.theta_max, kin.theta)
        state.steps += 1
        state.time = time
        return loads

    @staticmethod
    def _reversal(dx_prev: float, dx: float) -> float:
        """Where in this step the stroke reversed: the fraction of the step before it, in [0, 1].

        The reference TE's velocity is known as its displacement over each step, ``dx_prev`` over the last
        step and ``dx`` over this one (opposite signs), each read at its step's middle; it crosses zero
        where the line through the two does, and the reversal is placed half a step after that, so that it
        lies within this step.  The reversal's instant, and with it the indicial restart, the stroke's
        duration and the wake that the step sees, then move continuously with the wing's motion: placed
        at the step that detects it, they jumped by a whole step as the motion moved across a step's end
        (the robot held at its trim pose, at the 1e-4 s step: per-wingbeat lift varying by 0.52 %, then 0.33 %;
        at its whole number of steps per wingbeat, robot.xml, its wingbeats repeat).  Still booked
        per step: which filament the reversal step's shed vorticity joins, and to which stroke its lift
        impulse and stroke angle count (Descent.MOMENTUM and WAKELESS_MOMENTUM read those).
        """
        return min(max(dx_prev / (dx_prev - dx), 0.0), 1.0)

    def _restart_within(self, state: WakeState, frac: float, ds: np.ndarray, base, gamma, dF_K,
                        dg_k) -> tuple[np.ndarray, np.ndarray]:
        """The indicial restart of a stroke reversal (Section 6.6) at ``frac`` of the step: the states advance to
        the reversal (their inputs interpolated linearly in the step, ``frac ds`` semichords), the
        circulation's lag there is kept out of the shedding (Shedding.BOUND: the restart's jump is not shed),
        and the states restart keeping their input; the rest of the step follows as usual.

        The load of this step is sampled after the restart; the fraction ``frac`` of the step before the
        reversal keeps the response the restart forgot (each state's part at the reversal, decayed over the
        rest of the step).  Returns that part of the Wagner and Küssner outputs (per strip, their units),
        added to the restarted outputs: as ``frac`` goes to 1 the step's load is the
        unrestarted one, that of the step before a reversal at the start of the next, so the load too
        moves continuously with the reversal."""
        comps = self.config.components
        bound = self.config.shedding is Shedding.BOUND
        kept = []
        for ind, circ, u, uc, on in ((state.wagner, state.wagner_circ, base, gamma, comps.wagner),
                                     (state.kussner, state.kussner_circ, dF_K, dg_k, comps.kussner)):
            ind.advance(ind.u_prev + frac * (u - ind.u_prev), frac * ds)
            lag = circ.advance(circ.u_prev + frac * (uc - circ.u_prev), frac * ds)
            if bound and on:
                state.gamma_prev -= lag
            decay = np.exp(-np.multiply.outer((1.0 - frac) * ds, ind._b))
            kept.append(-frac * (ind.x * decay).sum(axis=1))  # (y = -sum x) the output the restart forgets
            ind.restart()
            circ.restart()
        return kept[0], kept[1]

    def _finish_stroke(self, state: WakeState, time: float) -> None:
        """Stroke reversal at ``time``: the stroke's filament closed, the filaments moved down (the indicial
        states restart in the step, :meth:`_restart_within`)."""
        cfg = self.config
        duration = time - state.t_reversal
        state._push_history((state.lift_impulse, duration, state.theta_min, state.theta_max, state.wakeless_impulse))
        wake = state.wake
        wake.close_stroke()
        if cfg.descent is Descent.SELF_INDUCED:
            w = wake.self_induced_velocity(self._delta)
            wake.descend(w * duration)
            state.downwash = _mean_descent(w, wake.gamma[: wake.count])
        else:
            if cfg.descent is Descent.FIXED:
                state.downwash = float(cfg.downwash)
            else:
                column = 0 if cfg.descent is Descent.MOMENTUM else 4
                impulse = sum(h[column] for h in state.history)
                span = sum(h[1] for h in state.history)
                amplitude = max(h[3] for h in state.history) - min(h[2] for h in state.history)
                R = self.wing.R
                r_in = self.wing.r_active if cfg.swept_area_excludes_root else 0.0
                area = 0.5 * amplitude * (R * R - r_in * r_in)
                state.downwash = momentum_downwash(impulse / span if span > 0 else 0.0, self.rho, area)
            wake.descend(-state.downwash * duration)  # drop u_i T/2 (A8)
        state.strokes += 1
        state.t_reversal = time
        state.lift_impulse = 0.0
        state.wakeless_impulse = 0.0
        state.theta_min = math.inf
        state.theta_max = -math.inf


def _mean_descent(w: np.ndarray, gamma: np.ndarray) -> float:
    """Downward speed (m/s) of the filaments, their (count, 1, n) velocities ``w`` averaged with weights |Gamma|."""
    weight = np.abs(gamma).sum(axis=1, keepdims=True)  # (count, 1, n)
    total = float(weight.sum())
    return -float((w * weight).sum()) / total if total > 0.0 else 0.0
