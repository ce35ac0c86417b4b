"""Lagrange's equations in the task coordinates (the paper's second method).

``M_q(q) qdd + c(q, qd) - Q_g(q) - Q_f(q) = J_theta^T tau`` with the mass matrix ``M_q = T^T M T``
(``T`` the NOC of Eq. 26, ``M`` the inertia dyads of Eq. 29), the Coriolis/centrifugal vector from
the Christoffel symbols of ``M_q``, ``c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k``, and
the generalised gravity and bite forces. The configuration derivatives ``dM_q/dq_k`` are
analytic: ``dT/dq_k`` is the time derivative of ``T`` along the unit rate ``qd = e_k``, and the
inertia tensors rotate with the bodies (``dI/dq_k = [w_k]x I - I [w_k]x``).
In the 6RSS coordinates ``x6`` the same code gives the counterpart's six equations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import denoc as D
from . import kinematics as K
from .mechanism import Mechanism, skew


@dataclass(frozen=True)
class LagrangeTerms:
    M_q: np.ndarray  # (N, n, n)
    dM_q: np.ndarray  # (N, n, n, n): dM_q/dq_k along the last axis
    c: np.ndarray  # (N, n)
    Q: np.ndarray  # (N, n): gravity plus bite generalised forces
    J_theta: np.ndarray  # (N, 6, n)
    chains: K.ChainKinematics


def lagrange_terms(mech: Mechanism, x, xd, bite_force, *, six_dof: bool = False, check: bool = True,
                   sample_offset: int = 0, allow_near_singular: bool = False) -> LagrangeTerms:
    """Mass matrix, its configuration derivatives, Coriolis/centrifugal and generalised forces."""
    motion = K.ee_motion(mech, x, xd, six_dof=six_dof)
    ck = K.chain_kinematics(mech, motion, check=check, sample_offset=sample_offset,
                            allow_near_singular=allow_near_singular)
    N, n = motion.A.shape[0], motion.A.shape[2]
    T = D.body_jacobians(D.noc_blocks(mech, ck, with_rates=False), ck.J_theta1, motion.A)  # (N,13,6,n)
    I, m = D.body_inertias(mech, ck)
    Mb = D.mass_blocks(I, m)
    MT = np.einsum("nbij,nbjl->nbil", Mb, T)
    M_q = np.einsum("nbik,nbil->nkl", T, MT)

    # dT/dq_k: derivative along qd = e_k, for all k at once (N*n samples)
    xr = np.repeat(motion.x6 if six_dof else np.atleast_2d(np.asarray(x, float)), n, axis=0)
    er = np.tile(np.eye(n), (N, 1))
    mk = K.ee_motion(mech, xr, er, six_dof=six_dof)
    ckk = K.chain_kinematics(mech, mk, check=False)
    bk = D.noc_blocks(mech, ckk)
    dT = D.body_jacobian_rates(bk, ckk.J_theta1, K.J_theta1_dot(mech, ckk), mk.A, mk.A_dot)
    dT = dT.reshape(N, n, D.N_BODIES, 6, n)  # [sample, k, body, row, col]
    # dI/dq_k with the body's angular velocity per unit q_k
    w_k = np.moveaxis(T[:, :, :3, :], -1, 1)  # (N, k, 13, 3)
    Wk = skew(w_k)
    dI = Wk @ I[:, None] - I[:, None] @ Wk  # (N, k, 13, 3, 3)
    Tw = T[:, None, :, :3, :]  # angular rows, (N, 1, 13, 3, n)
    dTMT = (np.swapaxes(dT, -1, -2) @ MT[:, None]).sum(2)  # sum over bodies of dT_k^T M T
    dM = dTMT + np.swapaxes(dTMT, -1, -2) + (np.swapaxes(Tw, -1, -2) @ (dI @ Tw)).sum(2)
    dM_q = np.moveaxis(dM, 1, -1)  # (N, i, j, k)
    qd = motion.qd
    c = np.einsum("nijk,nj,nk->ni", dM_q, qd, qd) - 0.5 * np.einsum("njki,nj,nk->ni", dM_q, qd, qd)
    w = D.working_wrenches(mech, ck, np.asarray(bite_force, float))
    Q = np.einsum("nbik,nbi->nk", T, w)
    return LagrangeTerms(M_q, dM_q, c, Q, ck.J_theta1, ck)


@dataclass(frozen=True)
class LagrangeResult:
    tau: np.ndarray
    R: np.ndarray
    hkp_force: np.ndarray | None
    chains: K.ChainKinematics
    terms: LagrangeTerms


def solve(mech: Mechanism, x, xd, xdd, bite_force, *, counterpart: bool = False, sample_offset: int = 0,
          check: bool = True, allow_near_singular: bool = False) -> LagrangeResult:
    """Torques from Lagrange's equations: minimum norm (Eq. 38) for the RAPM, the square solve
    for the 6RSS. For the RAPM the HKP normal forces come from the 6-coordinate equations."""
    if counterpart:
        L6 = lagrange_terms(mech, x, xd, bite_force, six_dof=True, check=check, sample_offset=sample_offset,
                            allow_near_singular=allow_near_singular)
        R6 = np.einsum("nij,nj->ni", L6.M_q, np.asarray(xdd, float)) + L6.c - L6.Q
        tau = np.linalg.solve(np.swapaxes(L6.J_theta, 1, 2), R6[..., None])[..., 0]
        return LagrangeResult(tau, R6, None, L6.chains, L6)
    L = lagrange_terms(mech, x, xd, bite_force, check=check, sample_offset=sample_offset,
                       allow_near_singular=allow_near_singular)
    R = np.einsum("nij,nj->ni", L.M_q, np.asarray(xdd, float)) + L.c - L.Q
    tau = D.min_norm_torques(L.J_theta, R)
    # HKP forces: the six equations in x6 with the two normal-force generalised forces
    motion = K.ee_motion(mech, x, xd, xdd)
    L6 = lagrange_terms(mech, motion.x6, motion.x6_d, bite_force, six_dof=True, check=False)
    R6 = np.einsum("nij,nj->ni", L6.M_q, motion.x6_dd) + L6.c - L6.Q
    A6 = K.ee_motion(mech, motion.x6, six_dof=True).A
    G = np.swapaxes(A6, 1, 2) @ D.hkp_wrench_basis(mech, motion)  # (N, 6, 2)
    rhs = R6 - np.einsum("nki,nk->ni", L6.J_theta, tau)
    Gt = np.swapaxes(G, 1, 2)
    lam = np.linalg.solve(Gt @ G, np.einsum("nij,nj->ni", Gt, rhs)[..., None])[..., 0]
    return LagrangeResult(tau, R, lam, L.chains, L)
