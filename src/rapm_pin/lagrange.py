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

from . import denoc, friction, kinematics
from .distribution import STRATEGIES
from .kernels import batch
from .mechanism import Mechanism
from .spatial import skew


@dataclass(frozen=True)
class LagrangeTerms:
    """Terms of Lagrange's equations per sample: ``M_q``, ``dM_q/dq``, ``c``, ``Q``, ``J_theta``."""

    M_q: np.ndarray  # (N, n, n)
    dM_q: np.ndarray  # (N, n, n, n): dM_q/dq_k along the last axis
    c: np.ndarray  # (N, n)
    Q: np.ndarray  # (N, n): gravity plus bite generalised forces
    J_theta: np.ndarray  # (N, 6, n)
    chains: kinematics.ChainKinematics


def lagrange_terms(
    mech: Mechanism,
    x,
    xd,
    bite_force,
    *,
    six_dof: bool = False,
    check: bool = True,
    sample_offset: int = 0,
    allow_near_singular: bool = False,
) -> LagrangeTerms:
    """Mass matrix, its configuration derivatives, Coriolis/centrifugal and generalised forces."""
    motion = kinematics.ee_motion(mech, x, xd, six_dof=six_dof)
    ck = kinematics.chain_kinematics(
        mech,
        motion,
        check=check,
        allow_near_singular=allow_near_singular,
    )
    N, n = motion.A.shape[0], motion.A.shape[2]
    T = denoc.body_jacobians(
        denoc.noc_blocks(mech, ck, with_rates=False), ck.J_theta1, motion.A
    )  # (N,13,6,n)
    I, m = denoc.body_inertias(mech, ck)
    Mb = denoc.mass_blocks(I, m)
    MT = np.einsum("nbij,nbjl->nbil", Mb, T)
    M_q = np.einsum("nbik,nbil->nkl", T, MT)

    # dT/dq_k: derivative along qd = e_k, for all k at once (N*n samples)
    xr = np.repeat(motion.x6 if six_dof else np.atleast_2d(np.asarray(x, float)), n, axis=0)
    er = np.tile(np.eye(n), (N, 1))
    mk = kinematics.ee_motion(mech, xr, er, six_dof=six_dof)
    ckk = kinematics.chain_kinematics(mech, mk, check=False)
    bk = denoc.noc_blocks(mech, ckk)
    dT = denoc.body_jacobian_rates(
        bk, ckk.J_theta1, kinematics.J_theta1_dot(mech, ckk), mk.A, mk.A_dot
    )
    dT = dT.reshape(N, n, denoc.N_BODIES, 6, n)  # [sample, k, body, row, col]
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
    w = denoc.working_wrenches(mech, ck, np.asarray(bite_force, float))
    Q = np.einsum("nbik,nbi->nk", T, w)
    return LagrangeTerms(M_q, dM_q, c, Q, ck.J_theta1, ck)


@dataclass(frozen=True)
class LagrangeResult:
    """Lagrange solve: torques ``tau (N, 6)`` N*m, ``R``, HKP forces ``(N, 2)`` N and the terms."""

    tau: np.ndarray
    R: np.ndarray
    hkp_force: np.ndarray | None
    chains: kinematics.ChainKinematics
    terms: LagrangeTerms
    tau_friction: np.ndarray | None = None  # (N, 6) motor friction part of tau (issue 16)
    infeasible: np.ndarray | None = None  # (N,) samples where the distribution has no solution


def solve(
    mech: Mechanism,
    x,
    xd,
    xdd,
    bite_force,
    *,
    counterpart: bool = False,
    sample_offset: int = 0,
    check: bool = True,
    allow_near_singular: bool = False,
    weights=None,
    distribution: str | None = None,
    torque_limit=None,
    margin: float = 0.0,
) -> LagrangeResult:
    """Torques from Lagrange's equations.

    Minimum norm (Eq. 38) for the RAPM, the square solve for the 6RSS. For the RAPM the HKP
    normal forces come from the 6-coordinate equations.

    With friction (``mech.has_friction``), ``weights`` or ``distribution``:
    ``solve_with_friction``.
    """
    if mech.has_friction or weights is not None or distribution is not None:
        return solve_with_friction(
            mech,
            x,
            xd,
            xdd,
            bite_force,
            counterpart=counterpart,
            sample_offset=sample_offset,
            check=check,
            allow_near_singular=allow_near_singular,
            weights=weights,
            distribution=distribution,
            torque_limit=torque_limit,
            margin=margin,
        )
    if counterpart:
        L6 = lagrange_terms(
            mech,
            x,
            xd,
            bite_force,
            six_dof=True,
            check=check,
            sample_offset=sample_offset,
            allow_near_singular=allow_near_singular,
        )
        R6 = np.einsum("nij,nj->ni", L6.M_q, np.asarray(xdd, float)) + L6.c - L6.Q
        tau = np.linalg.solve(np.swapaxes(L6.J_theta, 1, 2), R6[..., None])[..., 0]
        return LagrangeResult(tau, R6, None, L6.chains, L6)
    L = lagrange_terms(
        mech,
        x,
        xd,
        bite_force,
        check=check,
        sample_offset=sample_offset,
        allow_near_singular=allow_near_singular,
    )
    R = np.einsum("nij,nj->ni", L.M_q, np.asarray(xdd, float)) + L.c - L.Q
    tau = denoc.min_norm_torques(L.J_theta, R)
    # HKP forces: the six equations in x6 with the two normal-force generalised forces
    motion = kinematics.ee_motion(mech, x, xd, xdd)
    L6 = lagrange_terms(mech, motion.x6, motion.x6_d, bite_force, six_dof=True, check=False)
    R6 = np.einsum("nij,nj->ni", L6.M_q, motion.x6_dd) + L6.c - L6.Q
    A6 = kinematics.ee_motion(mech, motion.x6, six_dof=True).A
    G = np.swapaxes(A6, 1, 2) @ denoc.hkp_wrench_basis(mech, motion)  # (N, 6, 2)
    rhs = R6 - np.einsum("nki,nk->ni", L6.J_theta, tau)
    Gt = np.swapaxes(G, 1, 2)
    lam = np.linalg.solve(Gt @ G, np.einsum("nij,nj->ni", Gt, rhs)[..., None])[..., 0]
    return LagrangeResult(tau, R, lam, L.chains, L)


def condyle_jacobians(mech: Mechanism, x6) -> np.ndarray:
    """``(N, 2, 3, 6)``: velocity of each condyle point of the mandible per unit ``x6_d``.

    ``v_k = v_O + omega x r_k = [-[r_k]x  E_3] t_EE`` with ``t_EE = A6 x6_d`` and ``r_k = R T_k``.
    """
    m6 = kinematics.ee_motion(mech, x6, six_dof=True)
    r = np.einsum("nij,kj->nki", m6.R, mech.hkp.condyles)  # (N, 2, 3)
    P = np.concatenate([-skew(r), np.broadcast_to(np.eye(3), r.shape[:2] + (3, 3))], -1)
    return P @ m6.A[:, None]


def motor_friction(mech: Mechanism, theta_d: np.ndarray) -> np.ndarray:
    """``(N, 6)``: ``b_i theta_d_i + c_i tanh(theta_d_i / w_i)`` (N*m), vectorised."""
    c, w = mech.coulomb_friction, mech.coulomb_velocity
    safe_w = np.where(c != 0.0, w, 1.0)
    return mech.viscous_friction * theta_d + c * np.tanh(theta_d / safe_w)


def solve_with_friction(
    mech: Mechanism,
    x,
    xd,
    xdd,
    bite_force,
    *,
    counterpart: bool = False,
    sample_offset: int = 0,
    check: bool = True,
    allow_near_singular: bool = False,
    weights=None,
    distribution: str | None = None,
    torque_limit=None,
    margin: float = 0.0,
) -> LagrangeResult:
    """Lagrange's equations with HKP and motor friction (issue 16), in the 6RSS coordinates ``x6``.

    ``M6 x6_dd + c6 - Q6 = J6^T tau_dyn + sum_k J_k^T (N_k n + T_k)`` with the condyle point
    Jacobians ``J_k`` (``condyle_jacobians``), ``T_k = -mu |N_k| u_k``,
    ``u_k = v_k / sqrt(|v_k|^2 + v_s^2)`` and ``v_k = J_k x6_d``; so
    ``tau_dyn = a + sum_k (g_k N_k + mu |N_k| h_k)`` with ``a = J6^-T (M6 x6_dd + c6 - Q6)``,
    ``g_k = -J6^-T J_k^T n`` and ``h_k = J6^-T J_k^T u_k``; the RAPM's normal forces are the
    exact minimum of ``tau_dyn^T W tau_dyn`` (``friction.min_norm``), the 6RSS has
    ``tau_dyn = a``. ``tau = tau_dyn + b theta_d + c tanh(theta_d / w)``.

    Args:
        mech: the mechanism.
        x: ``(N, 4)`` task poses, or ``(N, 6)`` ``x6`` for the counterpart.
        xd: their rates.
        xdd: their accelerations.
        bite_force: ``(N, 3)`` (N).
        counterpart: the 6RSS (no HKPs).
        sample_offset: index of the first sample (for the messages).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        weights: ``(6, 6)`` SPD weight of the objective (None: the minimum norm).
        distribution: ``min-max``, ``bounded``, ``compressive-hkp`` or ``min-hkp-load`` (with
            ``torque_limit``, ``margin``): that strategy over the sign quadrants
            (``kernels.distribution.distribute_friction``) from the minimum norm.
        torque_limit: ``(6,)`` or one number (N*m).
        margin: HKP margin (N) of ``compressive-hkp``.

    Returns:
        ``LagrangeResult`` with ``tau`` (delivered), ``hkp_force`` and ``tau_friction``.
    """
    motion = kinematics.ee_motion(mech, x, xd, xdd, six_dof=counterpart)
    ck = kinematics.chain_kinematics(
        mech,
        motion,
        check=check,
        allow_near_singular=allow_near_singular,
    )
    fam = friction_family(mech, motion, bite_force)
    if counterpart:
        return LagrangeResult(
            fam.a + fam.tau_friction, fam.R6, None, ck, fam.terms, fam.tau_friction
        )
    mu = mech.hkp.friction
    tau_dyn, N, quadrant = friction.min_norm(fam.a, fam.G, fam.H, mu, weights)
    tau = tau_dyn + fam.tau_friction
    infeasible = np.zeros(tau.shape[0], dtype=np.bool_)
    if distribution not in (None, "min-norm", "weighted"):
        limit = (
            np.zeros(6)
            if torque_limit is None
            else np.broadcast_to(np.asarray(torque_limit, dtype=float), (6,)).copy()
        )
        a, f, G, H = (np.ascontiguousarray(v) for v in (fam.a, fam.tau_friction, fam.G, fam.H))
        batch.distribute_friction(
            STRATEGIES.index(distribution),
            limit,
            float(margin),
            a,
            f,
            G,
            H,
            mu,
            tau,
            tau_dyn,
            N,
            quadrant,
            infeasible,
        )
    return LagrangeResult(tau, fam.R6, N, ck, fam.terms, fam.tau_friction, infeasible)


@dataclass(frozen=True)
class FrictionFamily:
    """The torques satisfying the dynamics with friction: ``a + sum_k (G_k N_k + mu |N_k| H_k)``."""

    a: np.ndarray  # (N, 6): the 6RSS torques on the same 6-D motion (N*m)
    G: np.ndarray  # (N, 6, 2): per unit normal force
    H: np.ndarray  # (N, 6, 2): per unit friction magnitude mu |N_k|
    R6: np.ndarray  # (N, 6): M6 x6_dd + c6 - Q6
    tau_friction: np.ndarray  # (N, 6): motor friction
    terms: LagrangeTerms  # in x6

    def torques(self, N: np.ndarray, mu: float) -> np.ndarray:
        """``tau_dyn (S, 6)`` at normal forces ``N (S, 2)``."""
        return (
            self.a
            + np.einsum("nik,nk->ni", self.G, N)
            + mu * np.einsum("nik,nk->ni", self.H, np.abs(N))
        )


def friction_family(mech: Mechanism, motion: kinematics.EEMotion, bite_force) -> FrictionFamily:
    """``a, G, H`` of ``solve_with_friction`` from the Lagrange equations in ``x6``."""
    L6 = lagrange_terms(mech, motion.x6, motion.x6_d, bite_force, six_dof=True, check=False)
    R6 = np.einsum("nij,nj->ni", L6.M_q, motion.x6_dd) + L6.c - L6.Q
    J6_T = np.swapaxes(L6.J_theta, 1, 2)
    a = np.linalg.solve(J6_T, R6[..., None])[..., 0]
    tau_friction = motor_friction(mech, L6.chains.theta_d)
    Jc = condyle_jacobians(mech, motion.x6)  # (N, 2, 3, 6)
    v = np.einsum("nkij,nj->nki", Jc, motion.x6_d)
    mu, v_s = mech.hkp.friction, mech.hkp.friction_velocity
    u = v / np.sqrt(np.sum(v * v, -1, keepdims=True) + v_s**2) if mu != 0.0 else np.zeros_like(v)
    JcT = np.swapaxes(Jc, -1, -2)  # (N, 2, 6, 3)
    gen_n = JcT @ mech.hkp.normal  # (N, 2, 6): generalised force of a unit normal force
    gen_u = np.einsum("nkij,nkj->nki", JcT, u)
    G = -np.linalg.solve(J6_T[:, None], gen_n[..., None])[..., 0]
    H = np.linalg.solve(J6_T[:, None], gen_u[..., None])[..., 0]
    return FrictionFamily(a, np.swapaxes(G, 1, 2), np.swapaxes(H, 1, 2), R6, tau_friction, L6)
