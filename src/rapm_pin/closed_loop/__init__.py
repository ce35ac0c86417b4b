"""Generic constrained dynamics of closed-loop Pinocchio models.

``constraints`` (rows of every constraint kind and frame), ``dynamics`` (completion, inverse and
forward dynamics, infeasibility), ``points`` (positions and accelerations of many frames for the
batch), ``loaders`` (URDF + YAML closures, MJCF equality constraints).
"""

from .constraints import PlaneContact
from .dynamics import (
    CompletedState,
    ConstrainedModel,
    InverseDynamicsResult,
    InverseDynamicsSamples,
)
from .loaders import load_closed_loop

__all__ = [
    "CompletedState",
    "ConstrainedModel",
    "InverseDynamicsResult",
    "InverseDynamicsSamples",
    "PlaneContact",
    "load_closed_loop",
]
