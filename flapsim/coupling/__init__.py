"""The MuJoCo coupling: the only part of flapsim that imports MuJoCo.

* :mod:`flapsim.coupling.declaration` -- wing declarations in MJCF files;
* :mod:`flapsim.coupling.session` -- kinematics out of ``MjData``, wrenches into
  ``xfrc_applied``, the three ways in (explicit step, global callback,
  dm_control hook).
"""

from .declaration import PREFIX, DeclarationError, WingDeclaration, parse_declarations
from .session import (MIN_STEPS_PER_WINGBEAT, Aerodynamics, DmControlHook, NonFiniteForceError, SimulationDivergedError,
                      WingState)

__all__ = [
    "Aerodynamics",
    "DeclarationError",
    "DmControlHook",
    "MIN_STEPS_PER_WINGBEAT",
    "NonFiniteForceError",
    "PREFIX",
    "SimulationDivergedError",
    "WingDeclaration",
    "WingState",
    "parse_declarations",
]
