"""Robot dynamics as CasADi functions (RNEA, ABA, CRBA, regressor, frame placements).

See :mod:`chaosplan.dynamics.casadi_model` for the transcription and its conventions;
:mod:`chaosplan.dynamics.numeric` holds Pinocchio's numeric algorithms along a trajectory.
"""

from chaosplan.dynamics.casadi_model import (
    N_PARAMS_PER_BODY,
    SUPPORTED_JOINTS,
    CasadiDynamics,
    dynamic_parameters,
    inertias_from_parameters,
    model_with_parameters,
)

__all__ = [
    "N_PARAMS_PER_BODY",
    "SUPPORTED_JOINTS",
    "CasadiDynamics",
    "dynamic_parameters",
    "inertias_from_parameters",
    "model_with_parameters",
]
