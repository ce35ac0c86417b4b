"""Generic constrained dynamics of closed-loop Pinocchio models.

One concept a module, each using only those above it:

* ``rank``: the tolerances (``Tolerances``, constructor options), the SVD test and a
  cheaper certificate;
* ``constraints``: the rows of one constraint (3-D contact, 6-D weld, plane) in any frame;
* ``points``: positions and accelerations of many frame origins (the batch's bulk reads);
* ``rows``: all rows of a model stacked (``ConstraintStack``: residual, ``J_c``, drift, names);
* ``results``: what the layer returns;
* ``projection``: closing the loops and completing ``v``, ``a`` from the task rates;
* ``inverse``: minimum-norm inverse dynamics, infeasibility (``STATE_TOL``,
  ``FEASIBILITY_RTOL``);
* ``batch``: completion and inverse dynamics of many task samples at once;
* ``forward``: forward dynamics, singular mass on the motions (``MASS_RTOL``);
* ``model``: ``ConstrainedModel``, the rows with the actuated and task joints, the algorithms
  bound as its methods;
* ``mjcf``: MJCF files compiled by MuJoCo, the tree and rows built from the compiled model and
  checked against it;
* ``loaders`` (URDF + YAML closures, MJCF through ``mjcf``), ``four_bar``, ``visuals``,
  ``benchmark``: built on the model.
"""

from .constraints import JointCoupling, PlaneContact
from .forward import MASS_RTOL
from .inverse import FEASIBILITY_RTOL, STATE_TOL
from .loaders import load_closed_loop
from .model import ConstrainedModel
from .rank import RANK_RTOL, Tolerances
from .results import CompletedState, InverseDynamicsResult, InverseDynamicsSamples
from .rows import ConstraintStack

__all__ = [
    "FEASIBILITY_RTOL",
    "MASS_RTOL",
    "RANK_RTOL",
    "STATE_TOL",
    "CompletedState",
    "ConstrainedModel",
    "ConstraintStack",
    "InverseDynamicsResult",
    "InverseDynamicsSamples",
    "JointCoupling",
    "PlaneContact",
    "Tolerances",
    "load_closed_loop",
]
