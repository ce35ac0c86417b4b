"""The DeNOC solve with the paper's matrices (Eqs. 34-38): the readable reference path.

The method (``rapm_pin.denoc.method``) runs the compiled kernels; this module solves the same
equations on the dense blocks of ``rapm_pin.denoc.bodies``, which the tests compare with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import kinematics
from ..kernels import batch
from ..kernels.params import pack
from ..mechanism import Mechanism
from .bodies import (
    NOCBlocks,
    body_inertias,
    inertia_wrenches,
    noc_blocks,
    working_wrenches,
)


# ---------------------------------------------------------------------------------------
# The solve with the paper's matrices (Eqs. 34-38)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DeNOCResult:
    """DeNOC solve with the paper's matrices: torques ``tau (N, 6)`` N*m, HKP forces, blocks."""

    tau: np.ndarray  # (N, 6)
    tau_6rss: np.ndarray  # (N, 6): the counterpart's torques on the same 6-D motion
    R: np.ndarray | None  # (N, 4): right-hand side of Eq. (37) (RAPM only)
    hkp_force: np.ndarray | None  # (N, 2)
    chains: kinematics.ChainKinematics
    twists: np.ndarray  # (N, 13, 6)
    twist_rates: np.ndarray  # (N, 13, 6)
    blocks: NOCBlocks


def min_norm_torques(J_theta1: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Eq. (38), ``tau = (J_theta1^T)^+ R`` (the paper writes ``J_theta``; it is ``J_theta1``).

    ``J_theta1`` has full column rank (the conditioning check of ``chain_kinematics``), so
    ``(J^T)^+ = J (J^T J)^-1``.

    Args:
        J_theta1: ``(N, 6, n)`` crank-rate Jacobian ``theta_d = J_theta1 q_EE_dot`` (Eq. 25;
            ``n = 4`` for the RAPM).
        R: ``(N, n)`` right-hand side of Eq. (37).

    Returns:
        ``(N, 6)`` minimum-norm torques (N*m).
    """
    JtJ = np.swapaxes(J_theta1, 1, 2) @ J_theta1
    return np.einsum("nij,nj->ni", J_theta1, np.linalg.solve(JtJ, R[..., None])[..., 0])


def hkp_wrench_basis(mech: Mechanism, motion: kinematics.EEMotion) -> np.ndarray:
    """``(N, 6, 2)``: wrench on the end effector of a unit normal force at each condyle.

    The wrench is taken about ``O_M`` (kernel ``kernels.dynamics.hkp_wrench_basis``).

    Args:
        mech: the mechanism (HKP plane and condyle points).
        motion: the end-effector motion of ``N`` samples (its orientation ``R``).

    Returns:
        ``(N, 6, 2)`` wrenches ``[moment; force]`` per unit normal force (m, 1), columns left
        and right.
    """
    B = np.empty((motion.R.shape[0], 6, 2))
    batch.hkp_wrench_basis(
        pack(mech).P, np.ascontiguousarray(motion.p), np.ascontiguousarray(motion.R), B
    )
    return B


def hkp_forces(
    mech: Mechanism,
    blocks: NOCBlocks,
    motion: kinematics.EEMotion,
    tau_6rss: np.ndarray,
    tau: np.ndarray,
) -> np.ndarray:
    """Normal forces ``lambda (N, 2)`` with ``K^T W_hkp lambda = tau_6rss - tau``.

    These are the 6-D joint-space equations of the free end effector, closed by the two HKP
    reactions.

    Args:
        mech: the mechanism.
        blocks: the ``NOCBlocks`` of the samples (their ``K``).
        motion: the end-effector motion of ``N`` samples.
        tau_6rss: ``(N, 6)`` torques of the 6RSS counterpart on the same 6-D motion (N*m).
        tau: ``(N, 6)`` RAPM torques (N*m).

    Returns:
        ``(N, 2)`` HKP normal forces (N), left/right, positive along ``+n`` (least squares).
    """
    G = np.swapaxes(blocks.K, 1, 2) @ hkp_wrench_basis(mech, motion)  # (N, 6, 2)
    Gt = np.swapaxes(G, 1, 2)
    return np.linalg.solve(Gt @ G, np.einsum("nij,nj->ni", Gt, tau_6rss - tau)[..., None])[..., 0]


def solve_blocks(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
) -> DeNOCResult:
    """DeNOC inverse dynamics with the paper's matrices (the straightforward form).

    ``T_h T_d`` by blocks, the system twist and its rate (Eqs. 23-24), ``M t_dot + W M t - w^W``
    per body and the projection by ``T^T`` (Eqs. 36-38). Samples of the task motion
    (``x = q_EE``) or, with ``counterpart=True``, of the 6RSS on the 6-D motion
    (``x = [X, Y, Z, alpha, beta, gamma]``).

    Args:
        mech: the mechanism.
        x: ``(n, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(n, 6)`` ``x6`` (Eq. 5).
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs).
        check: run the workspace checks.

    Returns:
        ``DeNOCResult``: torques, the 6RSS torques, ``R`` and HKP forces (RAPM), the chain
        kinematics, body twists and rates, and the ``NOCBlocks``.

    Raises:
        WorkspaceError: a pose outside the workspace.
    """
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(mech, motion, check=check)
    blocks = noc_blocks(mech, ck)
    # Eqs. (23)-(24); t_EE and t_EE_dot from the task motion equal K theta_d and the EE rows of
    # Eq. (24) (a test checks that), and are cheaper.
    t = blocks.body_twists(ck.theta_d, motion.t_EE)
    t_dot = blocks.body_twist_rates(ck.theta_d, ck.theta_dd, motion.t_EE, motion.t_EE_dot)
    I, m = body_inertias(mech, ck)
    # Eq. (36): T^T (M t_dot + W M t - w^W) = 0 with the actuator wrenches moved to the left.
    # As T^T = J_theta1^T T_d^T T_h^T, the joint-space forces (T_h T_d)^T(...) are the 6RSS
    # torques, and the RAPM's R of Eq. (37) is J_theta1^T times them. (Eq. (37) as printed
    # groups the velocity terms as (M + W M) T_h_dot T_d theta_d; the physics is
    # M (T_h_dot T_d theta_d + T_h T_d theta_dd) + W M T_h T_d theta_d, which is what is used.)
    w_hat = inertia_wrenches(I, m, t, t_dot) - working_wrenches(
        mech, ck, np.asarray(bite_force, float)
    )
    tau_6rss = blocks.project(w_hat)
    if counterpart:
        return DeNOCResult(tau_6rss, tau_6rss, None, None, ck, t, t_dot, blocks)
    R = np.einsum("nki,nk->ni", ck.J_theta1, tau_6rss)
    tau = min_norm_torques(ck.J_theta1, R)
    lam = hkp_forces(mech, blocks, motion, tau_6rss, tau)
    return DeNOCResult(tau, tau_6rss, R, lam, ck, t, t_dot, blocks)
