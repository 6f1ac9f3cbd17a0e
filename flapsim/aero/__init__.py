"""The indicial-Polhamus aerodynamic model: pure physics, no MuJoCo.

Modules, in the order information flows (paper Fig. 6):

* :mod:`flapsim.aero.strip` -- per-strip quasi-steady, Polhamus and added-mass loads;
* :mod:`flapsim.aero.indicial` -- Wagner and Küssner functions as recursive states;
* :mod:`flapsim.aero.wake` -- secondary-wake filaments and momentum downwash;
* :mod:`flapsim.aero.model` -- one wing: components, wake state, one step at a time;
* :mod:`flapsim.aero.wing_integrals` -- the shape-parameter (whole-wing) closed forms.
"""

from .indicial import KUSSNER, WAGNER, IndicialCoefficients, IndicialState
from .model import (
    COMPONENT_NAMES,
    AeroConfig,
    Components,
    Descent,
    Shedding,
    StripKinematics,
    StripLoads,
    WagnerDirection,
    WakeState,
    WingAero,
    WingLoads,
)
from .strip import Suction, TurnDirection

__all__ = [
    "AeroConfig",
    "COMPONENT_NAMES",
    "Components",
    "Descent",
    "Shedding",
    "IndicialCoefficients",
    "IndicialState",
    "KUSSNER",
    "StripKinematics",
    "StripLoads",
    "Suction",
    "TurnDirection",
    "WAGNER",
    "WagnerDirection",
    "WakeState",
    "WingAero",
    "WingLoads",
]
