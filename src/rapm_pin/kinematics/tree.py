"""Joint values of the URDF tree (``rapm_pin.urdf``) that close every loop at a pose.

The tree cuts each loop at ``M_i``: six joints ``PX ... RZ`` carry the end effector, and each
chain has a crank joint at ``G_i`` and a universal joint (two revolute joints) at ``S_i``. The
closed-form chain kinematics give every value, so the loops close by construction.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..kernels import batch
from ..kernels.params import pack
from .chains import ChainKinematics, chain_kinematics
from .samples import as_batch
from .task import ee_motion

if TYPE_CHECKING:  # the type only: mechanism imports nothing from here, and no cycle forms
    from ..mechanism import Mechanism


def coupler_directions(ck: ChainKinematics) -> np.ndarray:
    """Unit vectors ``X_Ni`` from ``S_i`` to ``M_i``.

    Args:
        ck: chain kinematics.

    Returns:
        ``(N, 6, 3)``: ``S_iM_i / L_i`` in {S}.
    """
    return ck.SM / ck.L[:, None]


def coupler_angles(ck: ChainKinematics) -> np.ndarray:
    """The angles ``beta_i, gamma_i`` of the coupler frames ``{N_i}`` (Eq. 14).

    About ``Y`` then ``Z``, no spin: ``X_Ni = Ry(beta_i) Rz(gamma_i) X_S``.

    Args:
        ck: chain kinematics.

    Returns:
        ``(N, 6, 2)``: ``[beta_i, gamma_i]`` (rad).
    """
    x = coupler_directions(ck)
    return np.stack(
        [np.arctan2(-x[..., 2], x[..., 0]), np.arcsin(np.clip(x[..., 1], -1.0, 1.0))], -1
    )


def universal_angles(mech: Mechanism, ck: ChainKinematics) -> np.ndarray:
    """The universal-joint angles at ``S_i`` of the URDF tree.

    First about ``Y_Ni``, then about the rotated ``Z_Ni``: they point the coupler along
    ``S_iM_i`` (kernel ``kernels.chains.universal_angles``).

    Args:
        mech: the mechanism (crank frames ``R_C0``, coupler frames ``R_N0`` at home).
        ck: chain kinematics.

    Returns:
        ``(N, 6, 2)``: the two joint angles (rad) of each chain.
    """
    theta, SM = (np.ascontiguousarray(a, dtype=float) for a in (ck.theta, ck.SM))
    out = np.empty(theta.shape + (2,))
    batch.universal_angles(pack(mech).C, theta, SM, out)
    return out


def tree_joint_values(
    mech: Mechanism,
    q: ArrayLike,
    *,
    check: bool = True,
    counterpart: bool = False,
    allow_near_singular: bool = False,
) -> dict[str, np.ndarray]:
    """Joint values of the URDF tree that close every loop at the task pose(s) ``q``.

    Args:
        mech: the mechanism.
        q: task poses ``(N, 4)`` or ``(4,)`` (m, rad), or with ``counterpart`` 6-D poses ``x6``.
        check: run the workspace checks of ``chain_kinematics`` on the way.
        counterpart: ``q`` is ``x6`` (the 6RSS counterpart).
        allow_near_singular: warn instead of raising for near-singular Jacobians.

    Returns:
        joint name -> ``(N,)`` values (m or rad): ``PX, PY, PZ, RX, RY, RZ`` (the end effector),
        ``<chain>_crank``, ``<chain>_u1``, ``<chain>_u2`` (the universal joint).

    Raises:
        ValueError: ``q`` has the wrong shape.
        WorkspaceError: with ``check``, the first pose (local index) outside the workspace.

    Warns:
        NearSingularWarning: with ``allow_near_singular``, the near-singular samples.
    """
    qb, _ = as_batch(q, 6 if counterpart else 4, "x6" if counterpart else "q")
    motion = ee_motion(mech, qb, counterpart=counterpart)
    ck = chain_kinematics(mech, motion, check=check, allow_near_singular=allow_near_singular)
    return chain_joint_values(mech, ck)


def chain_joint_values(mech: Mechanism, ck: ChainKinematics) -> dict[str, np.ndarray]:
    """``tree_joint_values`` from chain kinematics already computed.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` poses.

    Returns:
        joint name -> ``(N,)`` values (m or rad), as ``tree_joint_values``.
    """
    ua = universal_angles(mech, ck)
    x6 = ck.motion.x6
    out = {j: x6[:, k] for k, j in enumerate(("PX", "PY", "PZ", "RX", "RY", "RZ"))}
    for k, c in enumerate(mech.chains):
        out[f"{c.name}_crank"] = ck.theta[:, k]
        out[f"{c.name}_u1"] = ua[:, k, 0]
        out[f"{c.name}_u2"] = ua[:, k, 1]
    return out
