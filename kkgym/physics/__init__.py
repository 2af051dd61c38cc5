"""kkgym's physics layer: the Kelvin–Kirchhoff–Euler model of a falling torus (PHYSICS.md), and
Kirchhoff's equations with the torus's own added mass (``TorusParams(model="kirchhoff")``).

Pure functions over arrays; no Gymnasium here. See ``docs/physics.md``.
"""

from kkgym.physics.kernel import (
    B_P,
    B_STATUS,
    B_T,
    B_U,
    B_WIDTH,
    B_Y,
    FLYING,
    LANDED,
    NUMERICAL_ERROR,
    advance,
    advance_parallel,
    clearance,
    new_buffer,
    rhs,
    rhs_py,
)
from kkgym.physics.params import (
    N_PARAMS,
    PRESETS,
    AddedMassModel,
    CirculationModel,
    InertiaModel,
    MemoryMode,
    Model,
    P,
    TorqueModel,
    TorusParams,
    preset,
)
from kkgym.physics.state import (
    N_STATE,
    S,
    make_state,
    quat_from_axis_angle,
    quat_from_tilt,
    quat_mul,
    rotation_matrix,
    tilt_of,
)

__all__ = [
    "B_P", "B_STATUS", "B_T", "B_U", "B_WIDTH", "B_Y", "FLYING", "LANDED", "NUMERICAL_ERROR",
    "N_PARAMS", "N_STATE", "PRESETS", "AddedMassModel", "CirculationModel", "InertiaModel",
    "MemoryMode", "Model", "P", "S", "TorqueModel",
    "TorusParams", "advance", "advance_parallel", "clearance", "make_state", "new_buffer", "preset",
    "quat_from_axis_angle", "quat_from_tilt", "quat_mul", "rhs", "rhs_py", "rotation_matrix",
    "tilt_of",
]
