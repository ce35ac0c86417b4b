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

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import denoc, friction, kinematics
from .distribution import (
    distribute,
    distribute_with_friction,
    null_space_basis,
)
from .mechanism import Mechanism
from .methods import ChunkSolver, MethodResult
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
    x: ArrayLike,
    xd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
    allow_near_singular: bool = False,
) -> LagrangeTerms:
    """Mass matrix, its configuration derivatives, Coriolis/centrifugal and generalised forces.

    ``M_q = T^T M T`` (Eqs. 26, 29) with ``dM_q/dq_k`` analytic (module docstring), ``c`` from
    its Christoffel symbols and ``Q = T^T w^W`` (gravity and bite, Eqs. 31-33).

    Args:
        mech: the mechanism.
        x: ``(N, n)`` generalised coordinates: task poses ``q_EE`` (``n = 4``, m, rad; Eq. 6)
            or, with ``counterpart``, ``x6`` (``n = 6``; Eq. 5).
        xd: ``(N, n)`` their rates.
        bite_force: ``(N, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: use the 6RSS coordinates ``x6``.
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.

    Returns:
        ``LagrangeTerms``: ``M_q (N, n, n)``, ``dM_q (N, n, n, n)``, ``c (N, n)``, ``Q (N, n)``,
        ``J_theta (N, 6, n)`` and the chain kinematics (velocity level).

    Raises:
        WorkspaceError: a pose outside the workspace.
    """
    motion = kinematics.ee_motion(mech, x, xd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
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
    xr = np.repeat(motion.x6 if counterpart else np.atleast_2d(np.asarray(x, float)), n, axis=0)
    er = np.tile(np.eye(n), (N, 1))
    mk = kinematics.ee_motion(mech, xr, er, counterpart=counterpart)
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


def prepare(mech: Mechanism) -> ChunkSolver:
    """The chunk solver of the method contract (``rapm_pin.methods``): ``solve`` on ``mech``.

    Args:
        mech: the mechanism.

    Returns:
        ``solve`` with ``mech`` bound (Lagrange builds nothing per mechanism).
    """
    return functools.partial(solve, mech)


def solve(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
    allow_near_singular: bool = False,
    distribution: str = "min-norm",
    weights: ArrayLike | None = None,
    torque_limit: ArrayLike | None = None,
    margin: float = 0.0,
    solver: str = "exact",
) -> MethodResult:
    """Torques from Lagrange's equations (the method contract, ``rapm_pin.methods``).

    Minimum norm (Eq. 38) for the RAPM, the square solve for the 6RSS. For the RAPM the HKP
    normal forces come from the 6-coordinate equations ``M6 x6_dd + c6 - Q6 = J6^T tau +
    A6^T W_hkp lambda`` (``hkp_forces``); a ``distribution`` other than ``min-norm`` moves the
    torques in the null space with the HKP sensitivity of these equations
    (``hkp_sensitivity``, ``rapm_pin.distribution.distribute``). The crank accelerations are
    ``J_theta1 xdd + J_theta1_dot xd`` (Eq. 25 differentiated). With friction:
    ``solve_with_friction``.

    Args:
        mech: the mechanism.
        x: ``(n, 4)`` task poses ``q_EE = [X, Y, alpha, beta]`` (m, rad; Eq. 6), or ``(n, 6)``
            ``x6`` (Eq. 5) for the counterpart.
        xd: their rates (m/s, rad/s), same shape.
        xdd: their accelerations (m/s^2, rad/s^2), same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
        weights: ``weighted``: 6 positive numbers or an SPD ``(6, 6)`` matrix.
        torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
        margin: HKP margin (N) of ``compressive-hkp``.
        solver: ``"exact"`` or ``"library"`` (``distribution.distribute``).

    Returns:
        ``MethodResult`` (with ``chains`` and ``R``).

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).

    Warns:
        NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
    """
    if mech.has_friction:
        return solve_with_friction(
            mech,
            x,
            xd,
            xdd,
            bite_force,
            counterpart=counterpart,
            check=check,
            allow_near_singular=allow_near_singular,
            weights=weights if distribution == "weighted" else None,
            distribution=distribution,
            torque_limit=torque_limit,
            margin=margin,
        )
    xdd = np.atleast_2d(np.asarray(xdd, float))
    if counterpart:
        terms6 = lagrange_terms(
            mech,
            x,
            xd,
            bite_force,
            counterpart=True,
            check=check,
            allow_near_singular=allow_near_singular,
        )
        R6 = np.einsum("nij,nj->ni", terms6.M_q, xdd) + terms6.c - terms6.Q
        tau = np.linalg.solve(np.swapaxes(terms6.J_theta, 1, 2), R6[..., None])[..., 0]
        return _result(mech, terms6.chains, xdd, xdd, tau, None, np.zeros_like(tau), R=R6)
    terms = lagrange_terms(
        mech, x, xd, bite_force, check=check, allow_near_singular=allow_near_singular
    )
    R = np.einsum("nij,nj->ni", terms.M_q, xdd) + terms.c - terms.Q
    tau = denoc.min_norm_torques(terms.J_theta, R)
    motion = kinematics.ee_motion(mech, x, xd, xdd)
    six = hkp_equations(mech, motion, bite_force)
    lam = six.hkp_forces(tau)
    z = infeasible = None
    if distribution != "min-norm":
        N2 = null_space_basis(terms.J_theta)
        d = distribute(
            distribution,
            tau,
            lam,
            N2,
            six.hkp_sensitivity(N2),
            weights=weights,
            torque_limit=torque_limit,
            margin=margin,
            fallback=True,
            solver=solver,
        )
        tau, lam, z, infeasible = d.tau, d.hkp_force, d.z, d.infeasible
    zeros = np.zeros_like(tau)
    extra = dict(R=R, z=z, infeasible=infeasible)
    return _result(mech, terms.chains, xdd, motion.x6_dd, tau, lam, zeros, **extra)


@dataclass(frozen=True)
class HKPEquations:
    """Lagrange's six equations in ``x6`` closed by the two HKP normal forces.

    ``M6 x6_dd + c6 - Q6 = J6^T tau + G lambda`` with ``G = A6^T W_hkp (n, 6, 2)``, the
    generalised forces of unit normal forces (``denoc.hkp_wrench_basis``).
    """

    R6: np.ndarray  # (n, 6): M6 x6_dd + c6 - Q6
    J6: np.ndarray  # (n, 6, 6): J_theta of the 6RSS coordinates
    G: np.ndarray  # (n, 6, 2)

    def hkp_forces(self, tau: np.ndarray) -> np.ndarray:
        """``lambda (n, 2)`` (N) balancing the torques ``tau (n, 6)`` (least squares).

        Args:
            tau: ``(n, 6)`` motor torques (N*m).

        Returns:
            ``(n, 2)`` HKP normal forces (N), left/right, positive along ``+n``.
        """
        rhs = self.R6 - np.einsum("nki,nk->ni", self.J6, tau)
        Gt = np.swapaxes(self.G, 1, 2)
        return np.linalg.solve(Gt @ self.G, np.einsum("nij,nj->ni", Gt, rhs)[..., None])[..., 0]

    def hkp_sensitivity(self, N2: np.ndarray) -> np.ndarray:
        """``(n, 2, 2)``: change of ``lambda`` per unit null-space coordinate (``tau += N2 z``).

        Args:
            N2: ``(n, 6, 2)`` null-space basis of ``J_theta1^T``
                (``distribution.null_space_basis``).

        Returns:
            ``(n, 2, 2)`` ``Lambda = d lambda / d z`` (N per unit ``z``).
        """
        Gt = np.swapaxes(self.G, 1, 2)
        return -np.linalg.solve(Gt @ self.G, Gt @ np.swapaxes(self.J6, 1, 2) @ N2)


def hkp_equations(
    mech: Mechanism, motion: kinematics.EEMotion, bite_force: ArrayLike
) -> HKPEquations:
    """``HKPEquations`` along the RAPM's motion (its 6-D motion ``x6``, the same bite force).

    Args:
        mech: the mechanism.
        motion: the RAPM's end-effector motion of ``n`` samples (with accelerations).
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).

    Returns:
        The ``HKPEquations`` ``R6 (n, 6)``, ``J6 (n, 6, 6)`` and ``G (n, 6, 2)``.
    """
    terms6 = lagrange_terms(mech, motion.x6, motion.x6_d, bite_force, counterpart=True, check=False)
    R6 = np.einsum("nij,nj->ni", terms6.M_q, motion.x6_dd) + terms6.c - terms6.Q
    A6 = kinematics.ee_motion(mech, motion.x6, counterpart=True).A
    if mech.hkp.curved:
        # issue 26: the generalised force of a unit force along each condyle's surface normal,
        # through the condyle point Jacobians (independent of the DeNOC wrench kernel)
        G = np.swapaxes(_normal_generalised_forces(mech, motion.x6), 1, 2)
    else:
        G = np.swapaxes(A6, 1, 2) @ denoc.hkp_wrench_basis(mech, motion)
    return HKPEquations(R6, terms6.J_theta, G)


def condyle_positions(mech: Mechanism, x6: ArrayLike) -> np.ndarray:
    """``(N, 2, 3)``: the condyle centres ``p + R T_k`` in ``{S}`` (m), left then right.

    Args:
        mech: the mechanism (condyle points ``hkp.condyles``).
        x6: ``(N, 6)`` 6-D poses (m, rad; Eq. 5).

    Returns:
        ``(N, 2, 3)`` condyle centres (m).
    """
    x6 = np.atleast_2d(np.asarray(x6, float))
    R = kinematics.ee_motion(mech, x6, counterpart=True).R
    return x6[:, None, :3] + np.einsum("nij,kj->nki", R, mech.hkp.condyles)


def _normal_generalised_forces(mech: Mechanism, x6: np.ndarray) -> np.ndarray:
    """``(N, 2, 6)``: ``J_k^T n_k``, the ``x6`` generalised force of a unit normal force."""
    n = mech.hkp.normals_at(condyle_positions(mech, x6))
    return np.einsum("nkji,nkj->nki", condyle_jacobians(mech, x6), n)


def crank_accelerations(
    mech: Mechanism, ck: kinematics.ChainKinematics, xd: np.ndarray, xdd: np.ndarray
) -> np.ndarray:
    """``(n, 6)``: ``theta_dd = J_theta1 xdd + J_theta1_dot xd`` (Eq. 25 differentiated).

    The Lagrangian model works with velocities only (``ck`` from a motion without
    accelerations), so the crank accelerations come from the Jacobian and its rate.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``n`` samples.
        xd: ``(n, k)`` generalised rates (``q_EE_dot`` or ``x6_d``).
        xdd: ``(n, k)`` generalised accelerations.

    Returns:
        ``(n, 6)`` crank accelerations (rad/s^2).
    """
    xd = np.atleast_2d(np.asarray(xd, float))
    return np.einsum("nkj,nj->nk", ck.J_theta1, xdd) + np.einsum(
        "nkj,nj->nk", kinematics.J_theta1_dot(mech, ck), xd
    )


def _result(mech, ck, xdd, x6_dd, tau, hkp, tau_friction, **extra) -> MethodResult:
    """The ``MethodResult`` of a Lagrange solve on the chain kinematics ``ck`` (no ``xdd``)."""
    m = ck.motion
    return MethodResult(
        tau=tau,
        hkp_force=hkp,
        theta=ck.theta,
        theta_d=ck.theta_d,
        theta_dd=crank_accelerations(mech, ck, m.qd, xdd),
        x6=m.x6,
        x6_d=m.x6_d,
        x6_dd=x6_dd,
        tau_friction=tau_friction,
        chains=ck,
        **extra,
    )


def condyle_jacobians(mech: Mechanism, x6: ArrayLike) -> np.ndarray:
    """``(N, 2, 3, 6)``: velocity of each condyle point of the mandible per unit ``x6_d``.

    ``v_k = v_O + omega x r_k = [-[r_k]x  E_3] t_EE`` with ``t_EE = A6 x6_d`` and ``r_k = R T_k``.

    Args:
        mech: the mechanism (condyle points ``hkp.condyles``).
        x6: ``(N, 6)`` 6-D poses ``[X, Y, Z, alpha, beta, gamma]`` (m, rad; Eq. 5).

    Returns:
        ``(N, 2, 3, 6)`` point Jacobians, left then right (m/s per unit rate).
    """
    m6 = kinematics.ee_motion(mech, x6, counterpart=True)
    r = np.einsum("nij,kj->nki", m6.R, mech.hkp.condyles)  # (N, 2, 3)
    P = np.concatenate([-skew(r), np.broadcast_to(np.eye(3), r.shape[:2] + (3, 3))], -1)
    return P @ m6.A[:, None]


def motor_friction(mech: Mechanism, theta_d: np.ndarray) -> np.ndarray:
    """``(N, 6)``: ``b_i theta_d_i + c_i tanh(theta_d_i / w_i)`` (N*m), vectorised.

    Args:
        mech: the mechanism (the chains' ``viscous_friction``, ``coulomb_friction`` and
            ``coulomb_velocity``).
        theta_d: ``(N, 6)`` crank rates (rad/s).

    Returns:
        ``(N, 6)`` motor friction torques (N*m).
    """
    return friction.motor_friction(
        theta_d, mech.viscous_friction, mech.coulomb_friction, mech.coulomb_velocity
    )


def solve_with_friction(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
    allow_near_singular: bool = False,
    weights: ArrayLike | None = None,
    distribution: str = "min-norm",
    torque_limit: ArrayLike | None = None,
    margin: float = 0.0,
) -> MethodResult:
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
        x: ``(N, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(N, 6)`` ``x6`` (Eq. 5) for the
            counterpart.
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(N, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS (no HKPs).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        weights: 6 positive numbers or a ``(6, 6)`` SPD weight of the objective (None: the
            minimum norm).
        distribution: ``min-max``, ``bounded``, ``compressive-hkp`` or ``min-hkp-load`` (with
            ``torque_limit``, ``margin``): that strategy over the sign quadrants
            (``kernels.distribution.distribute_friction``) from the minimum norm; ``min-norm``
            and ``weighted``: the (weighted) minimum norm alone. Works at ``mu = 0`` as well
            (``solve`` takes this route only for a mechanism with friction).
        torque_limit: ``(6,)`` or one number (N*m).
        margin: HKP margin (N) of ``compressive-hkp``.

    Returns:
        ``MethodResult`` with ``tau`` (delivered), ``hkp_force``, ``tau_friction`` and
        ``quadrant``.

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).

    Warns:
        NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
    """
    xdd = np.atleast_2d(np.asarray(xdd, float))
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
    )
    fam = friction_family(mech, motion, bite_force)
    if counterpart:
        tau = fam.a + fam.tau_friction
        return _result(mech, ck, xdd, motion.x6_dd, tau, None, fam.tau_friction, R=fam.R6)
    tau, N, quadrant, infeasible = distribute_with_friction(
        fam.a,
        fam.G,
        fam.H,
        fam.tau_friction,
        mech.hkp.friction,
        distribution,
        weights=weights,
        torque_limit=torque_limit,
        margin=margin,
    )
    extra = dict(R=fam.R6, quadrant=quadrant)
    if distribution != "min-norm":
        extra["infeasible"] = infeasible
    return _result(mech, ck, xdd, motion.x6_dd, tau, N, fam.tau_friction, **extra)


@dataclass(frozen=True)
class FrictionFamily:
    """The torques satisfying the dynamics with friction: ``a + sum_k (G_k N_k + mu |N_k| H_k)``."""

    a: np.ndarray  # (N, 6): the 6RSS torques on the same 6-D motion (N*m)
    G: np.ndarray  # (N, 6, 2): per unit normal force
    H: np.ndarray  # (N, 6, 2): per unit friction magnitude mu |N_k|
    R6: np.ndarray  # (N, 6): M6 x6_dd + c6 - Q6
    tau_friction: np.ndarray  # (N, 6): motor friction


def friction_family(
    mech: Mechanism, motion: kinematics.EEMotion, bite_force: ArrayLike
) -> FrictionFamily:
    """``a, G, H`` of ``solve_with_friction`` from the Lagrange equations in ``x6``.

    Args:
        mech: the mechanism (HKP friction ``mu``, ``friction_velocity`` and motor friction).
        motion: the end-effector motion of ``N`` samples (its 6-D motion is used).
        bite_force: ``(N, 3)`` bite force on the end effector in ``{S}`` (N).

    Returns:
        The ``FrictionFamily``: ``a (N, 6)``, ``G, H (N, 6, 2)``, ``R6 (N, 6)``, the motor
        friction ``(N, 6)`` and the Lagrange terms in ``x6``.
    """
    terms6 = lagrange_terms(mech, motion.x6, motion.x6_d, bite_force, counterpart=True, check=False)
    R6 = np.einsum("nij,nj->ni", terms6.M_q, motion.x6_dd) + terms6.c - terms6.Q
    J6_T = np.swapaxes(terms6.J_theta, 1, 2)
    a = np.linalg.solve(J6_T, R6[..., None])[..., 0]
    tau_friction = motor_friction(mech, terms6.chains.theta_d)
    Jc = condyle_jacobians(mech, motion.x6)  # (N, 2, 3, 6)
    v = np.einsum("nkij,nj->nki", Jc, motion.x6_d)
    mu, v_s = mech.hkp.friction, mech.hkp.friction_velocity
    u = v / np.sqrt(np.sum(v * v, -1, keepdims=True) + v_s**2) if mu != 0.0 else np.zeros_like(v)
    JcT = np.swapaxes(Jc, -1, -2)  # (N, 2, 6, 3)
    if mech.hkp.curved:  # issue 26: the normal at each contact point
        gen_n = _normal_generalised_forces(mech, motion.x6)
    else:
        gen_n = JcT @ mech.hkp.normal  # (N, 2, 6): generalised force of a unit normal force
    gen_u = np.einsum("nkij,nkj->nki", JcT, u)
    G = -np.linalg.solve(J6_T[:, None], gen_n[..., None])[..., 0]
    H = np.linalg.solve(J6_T[:, None], gen_u[..., None])[..., 0]
    return FrictionFamily(a, np.swapaxes(G, 1, 2), np.swapaxes(H, 1, 2), R6, tau_friction)
