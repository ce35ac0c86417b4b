"""Kinematics of the RAPM over arrays of samples: the numpy interface every method calls.

The numbers come from the compiled per-sample kernels of ``rapm_pin.kernels`` run over the
samples (``kernels.batch``); this package allocates the arrays, wraps them in ``EEMotion`` and
``ChainKinematics`` and turns the kernels' workspace flags into ``WorkspaceError``. One module
per concept, named after the kernel module it wraps where there is one:

================  ==========================================================================
module            concept
================  ==========================================================================
``task``          end-effector motion: parasitic motions (Eq. 5), ``x6``, ``A``, ``EEMotion``,
                  points fixed on the end effector (``kernels.task``)
``chains``        closed-form inverse kinematics and the chain matrices of Eqs. (9)-(25),
                  ``ChainKinematics``, their time derivatives (``kernels.chains``)
``workspace``     the limits (``COND_LIMIT``, ...) and the checks' flags as ``WorkspaceError``
                  (``kernels.checks``)
``fk``            forward kinematics from crank angles (``kernels.fk``)
``tree``          joint values of the URDF tree that close the loops (``rapm_pin.urdf``)
``samples``       one sample ``(w,)`` or a batch ``(N, w)``: the input convention
================  ==========================================================================

Every public name is importable from here (``kinematics.ee_motion``, ``kinematics.COND_LIMIT``,
and the spatial helpers ``kinematics.cross`` etc. of ``rapm_pin.spatial``); the limits are
read where they are defined, so a test that lowers one patches ``kinematics.workspace``
(``kinematics.COND_LIMIT`` is the same number, for reading). Errors carry the
local index of the sample (0 = the first row given); a caller that works on a slice shifts it
once with ``WorkspaceError.shifted``.

Coordinates
    ``q = [X, Y, alpha, beta]`` (task, Eq. 6); ``x6 = [X, Y, Z, alpha, beta, gamma]`` (full pose,
    the coordinates of the 6RSS counterpart). ``R = Rx(alpha) Ry(beta) Rz(gamma)``.
Twists ``[omega; v]`` and wrenches ``[moment; force]`` are in ``{S}``; the end-effector twist is
the one of its mass centre ``O_M``.

Arrays carry a leading sample axis ``N``; chain quantities a second axis of length 6.

Notation (the paper's symbols; ``n`` = 4 task coordinates, or 6 for the 6RSS):

================  =========  ===================================  ==============
symbol            equation   attribute                            shape
================  =========  ===================================  ==============
Z, gamma          (5)        ``EEMotion.x6[:, 2]``, ``x6[:, 5]``  (N,)
R                 (5)        ``EEMotion.R``                       (N, 3, 3)
t_EE              (20)       ``EEMotion.t_EE`` = ``A q_d``        (N, 6)
A                 (20, 25)   ``EEMotion.A`` (``t_EE = A q_d``)    (N, 6, n)
theta_i           (7-9)      ``ChainKinematics.theta``            (N, 6)
G_iS_i            (9)        ``ChainKinematics.GS``               (N, 6, 3)
O_M M_i           (12)       ``ChainKinematics.r_M``              (N, 6, 3)
S_iM_i            (13)       ``ChainKinematics.SM``               (N, 6, 3)
M_1GS             (10)       ``ChainKinematics.M_1GS``            (6, 6)
M_2GS             (11)       ``ChainKinematics.M_2GS``            (N, 6, 3, 6)
A_EE              (12)       ``ChainKinematics.A_EE``             (N, 6, 3, 6)
B_SM              (14)       ``ChainKinematics.B_SM``             (N, 6, 3, 3)
C_EE, D_EE        (16)       ``ChainKinematics.C_EE``, ``D_EE``   (N, 6, 6, 6)
Q_GS              (19)       ``ChainKinematics.Q_GS``; diagonal   (N, 6, 36);
                             of ``Q_GS T_d``: ``q_GS``            (N, 6)
T_d               (19)       ``ChainKinematics.T_d``              (36, 6)
J_EE              (19)       ``ChainKinematics.J_EE``             (N, 6, 6)
K = J_EE^-1 Q_GS  (20)       ``ChainKinematics.K``                (N, 6, 6)
T_d
J_theta1          (25)       ``ChainKinematics.J_theta1``         (N, 6, n)
theta_d,          (25)       ``ChainKinematics.theta_d``,         (N, 6)
theta_dd                     ``theta_dd``
================  =========  ===================================  ==============
"""

from ..spatial import (
    angular_velocity_map,
    cross,
    dot,
    point_velocity_operator,
    rotation_xyz,
    skew,
)
from .chains import (
    ChainKinematics,
    J_theta1_dot,
    block_diag_rows,
    chain_kinematics,
    chain_rates_dot,
    inverse_kinematics,
)
from .fk import FK_RESIDUAL_LIMIT, forward_kinematics
from .samples import as_batch, unbatch
from .task import (
    EEMotion,
    Parasitic,
    ee_motion,
    full_pose,
    incisor_position,
    parasitic,
    parasitic_derivatives,
    point_jacobian,
    point_position,
)
from .tree import (
    chain_joint_values,
    coupler_angles,
    coupler_directions,
    tree_joint_values,
    universal_angles,
)
from .workspace import (
    COND_HARD_LIMIT,
    COND_LIMIT,
    DEAD_POINT_COS,
    UJOINT_MIN_SIN,
    check_condition_numbers,
    check_conditioning,
    raise_workspace_flags,
)

__all__ = [
    "chain_joint_values",
    "COND_HARD_LIMIT",
    "COND_LIMIT",
    "DEAD_POINT_COS",
    "FK_RESIDUAL_LIMIT",
    "UJOINT_MIN_SIN",
    "ChainKinematics",
    "EEMotion",
    "J_theta1_dot",
    "Parasitic",
    "angular_velocity_map",
    "as_batch",
    "block_diag_rows",
    "chain_kinematics",
    "chain_rates_dot",
    "check_condition_numbers",
    "check_conditioning",
    "coupler_angles",
    "coupler_directions",
    "cross",
    "dot",
    "ee_motion",
    "forward_kinematics",
    "full_pose",
    "incisor_position",
    "inverse_kinematics",
    "parasitic",
    "parasitic_derivatives",
    "point_jacobian",
    "point_position",
    "point_velocity_operator",
    "raise_workspace_flags",
    "rotation_xyz",
    "skew",
    "tree_joint_values",
    "universal_angles",
    "unbatch",
]
