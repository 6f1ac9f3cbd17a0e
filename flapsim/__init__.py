"""flapsim: the indicial-Polhamus aerodynamics of flapping wings, for MuJoCo.

The physics (:mod:`flapsim.aero`, :mod:`flapsim.wing`) imports numpy only;
the MuJoCo coupling lives in its own module and is imported when asked for.
"""

from ._kernel_cache import refresh as _refresh_kernel_cache

_refresh_kernel_cache()  # numba's cache does not see an edit of a kernel's callees (see flapsim._kernel_cache)

from .aero import (
    COMPONENT_NAMES,
    AeroConfig,
    Components,
    Descent,
    Shedding,
    StripKinematics,
    Suction,
    TurnDirection,
    WagnerDirection,
    WakeState,
    WingAero,
    WingLoads,
)
from .wing import GeometryError, Planform, ShapeParameters, Wing

__version__ = "0.1.0"

__all__ = [
    "AeroConfig",
    "COMPONENT_NAMES",
    "Components",
    "Descent",
    "GeometryError",
    "Planform",
    "ShapeParameters",
    "Shedding",
    "StripKinematics",
    "Suction",
    "TurnDirection",
    "WagnerDirection",
    "WakeState",
    "Wing",
    "WingAero",
    "WingLoads",
    "__version__",
]
