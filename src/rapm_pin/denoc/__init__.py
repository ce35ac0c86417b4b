"""DeNOC inverse dynamics in the joint space (section "Dynamics modelling" of the paper).

Thirteen bodies in the paper's order: ``crank_1, coupler_1, ..., crank_6, coupler_6, EE``. The
system twist is ``t = T_h T_d theta_d`` (Eqs. 22-23) and the NOC of the RAPM is
``T = T_h T_d J_theta1`` (Eq. 26); the 6RSS counterpart uses the two-factor ``T_h T_d``.

The dense matrices (``T_h``, ``T_h_dot``, ``T_d``, ``M``, ``W``, ``w_W``) are available for reading
the code next to the paper; the solver uses their block structure (``*_blocks``):
``T_h T_d`` has, per chain ``i``, the crank block ``M_1GS_i e_i^T`` and the coupler block
``C_EE_i K + D_EE_i M_1GS_i e_i^T``, and the end-effector block ``K = J_EE^-1 Q_GS T_d``.

Modules: ``bodies`` (the thirteen bodies, the NOC in blocks, inertias and wrenches),
``dense`` (the solve with the paper's matrices, Eqs. 34-38), ``method`` (the registry's
``prepare``/``solve`` on the compiled kernels, friction, distributions). Every name is
importable from ``rapm_pin.denoc``.
"""

from .bodies import (
    EE,
    N_BODIES,
    NOCBlocks,
    T_h,
    T_h_dot,
    angular_velocity_blocks,
    block_diag_13,
    body_inertias,
    body_jacobian_rates,
    body_jacobians,
    body_masses,
    com_offsets,
    coupler_wrenches,
    crank_axial_inertia,
    crank_gravity_moments,
    inertia_wrenches,
    mass_blocks,
    noc_blocks,
    working_wrenches,
)
from .dense import (
    DeNOCResult,
    hkp_forces,
    hkp_wrench_basis,
    min_norm_torques,
    solve_blocks,
)
from .method import (
    hkp_sensitivity,
    loop_forces,
    prepare,
    solve,
    solve_with_friction,
)

__all__ = [
    "N_BODIES",
    "EE",
    "NOCBlocks",
    "noc_blocks",
    "com_offsets",
    "T_h",
    "T_h_dot",
    "block_diag_13",
    "body_inertias",
    "mass_blocks",
    "angular_velocity_blocks",
    "working_wrenches",
    "body_masses",
    "inertia_wrenches",
    "crank_axial_inertia",
    "crank_gravity_moments",
    "coupler_wrenches",
    "body_jacobians",
    "body_jacobian_rates",
    "DeNOCResult",
    "min_norm_torques",
    "hkp_wrench_basis",
    "hkp_forces",
    "solve_blocks",
    "prepare",
    "solve",
    "solve_with_friction",
    "hkp_sensitivity",
    "loop_forces",
]
