"""Identification of the RAPM's dynamic parameters from its encoders and motor torques.

``parameters`` (the vector ``pi``: Pinocchio's ten per body, the coupler's three, motor
friction), ``regressor_denoc`` and ``regressor_pinocchio`` (two independent constructions of
``J_theta1^T tau = Y pi + known``), ``base_parameters`` (the identifiable combinations, pivoted
QR), ``estimation`` (iteratively reweighted least squares with the nominal prior, standard
deviations, residuals), ``checks`` (the credibility of data and fit),
``excitation`` (Fourier trajectories optimised for the conditioning) and ``run`` (the jobs
``excite`` and ``identify_files`` behind ``rapm excite`` / ``rapm identify``, files in and out).
"""

from .base_parameters import BaseParameters, base_parameters, random_states
from .estimation import (
    Estimate,
    IdentificationError,
    Prior,
    condition_number,
    estimate,
    identify,
    nominal_prior,
    task_states_from_encoders,
    task_states_from_joints,
)
from .parameters import (
    ParameterLayout,
    mechanism_parameters,
    mechanism_with_parameters,
    motor_friction,
    parameter_layout,
)
from .regressor import ProjectedRegressor
from .regressor_denoc import denoc_regressor
from .regressor_pinocchio import pinocchio_regressor

__all__ = [
    "BaseParameters",
    "Estimate",
    "IdentificationError",
    "ParameterLayout",
    "Prior",
    "ProjectedRegressor",
    "base_parameters",
    "condition_number",
    "denoc_regressor",
    "estimate",
    "identify",
    "mechanism_parameters",
    "mechanism_with_parameters",
    "motor_friction",
    "nominal_prior",
    "parameter_layout",
    "pinocchio_regressor",
    "random_states",
    "task_states_from_encoders",
    "task_states_from_joints",
]
