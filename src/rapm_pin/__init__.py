"""rapm-pin: dynamics of redundantly actuated parallel mechanisms held by higher kinematic pairs."""

import importlib
from importlib.metadata import PackageNotFoundError, version

from . import numba_cache
from .errors import (
    ArgumentError,
    ClosureError,
    ConstraintModelError,
    DistributionError,
    FitRejectedError,
    IdentificationError,
    ImplausibleResultError,
    IncisorRollWarning,
    InfeasibleMotionError,
    IrregularSamplingWarning,
    MechanismError,
    NearSingularWarning,
    OptionError,
    OutputDirError,
    RapmError,
    SampleError,
    SingularDynamicsError,
    TrajectoryError,
    WorkspaceError,
)
from .mechanism import Mechanism, load_mechanism, reference_mechanism_path
from .solve import Solution, inverse_dynamics
from .trajectory import (
    Trajectory,
    incisor_to_task,
    read_incisor_csv,
    read_trajectory_csv,
    reference_trajectory,
    trajectory_from_samples,
    write_trajectory_csv,
)

numba_cache.refresh()  # before any kernel runs: no stale machine code from numba's cache


def __getattr__(name: str):
    """Submodules load on first use (``rp.viz``: meshcat, ``rp.simulation``: Pinocchio, ...)."""
    if name in (
        "viz",
        "simulation",
        "distribution",
        "kinematics",
        "denoc",
        "lagrange",
        "identification",
    ):
        return importlib.import_module(f".{name}", __name__)
    if name == "load_closed_loop":  # the generic closed-loop layer; Pinocchio loads on first use
        from .closed_loop import load_closed_loop

        return load_closed_loop
    raise AttributeError(f"module 'rapm_pin' has no attribute {name!r}")


try:
    __version__ = version("rapm-pin")
except PackageNotFoundError:  # source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = [
    "ArgumentError",
    "ClosureError",
    "ConstraintModelError",
    "DistributionError",
    "FitRejectedError",
    "IdentificationError",
    "ImplausibleResultError",
    "IncisorRollWarning",
    "InfeasibleMotionError",
    "IrregularSamplingWarning",
    "Mechanism",
    "MechanismError",
    "NearSingularWarning",
    "OptionError",
    "OutputDirError",
    "RapmError",
    "SampleError",
    "SingularDynamicsError",
    "Solution",
    "Trajectory",
    "TrajectoryError",
    "WorkspaceError",
    "incisor_to_task",
    "inverse_dynamics",
    "load_closed_loop",
    "load_mechanism",
    "read_incisor_csv",
    "read_trajectory_csv",
    "reference_mechanism_path",
    "reference_trajectory",
    "trajectory_from_samples",
    "write_trajectory_csv",
]
