"""The DeNOC as an inverse-dynamics method of the registry (``rapm_pin.methods``).

``prepare``/``solve`` run the compiled per-sample kernels (Eqs. 21-38); with friction the
exact quadrant search (``rapm_pin.friction``); distributions re-solve the HKP forces with the
DeNOC's own sensitivity (``hkp_sensitivity``) and the loop forces with ``loop_forces``.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

from .. import kinematics
from ..distribution import (
    STRATEGIES,
    distribute,
    null_space_basis,
    strategy_limits,
    weight_matrix,
)
from ..kernels import batch
from ..kernels.params import pack
from ..kinematics import workspace
from ..mechanism import Mechanism
from ..methods import ChunkSolver, MethodResult
from .bodies import coupler_wrenches, crank_axial_inertia, crank_gravity_moments
from .dense import hkp_wrench_basis


def prepare(mech: Mechanism) -> ChunkSolver:
    """The chunk solver of the method contract (``rapm_pin.methods``): ``solve`` on ``mech``.

    The chunk solver gives the numbers of ``solve`` in one compiled pass per sample
    (``kernels.batch.denoc_fused``) that keeps only what a ``MethodResult`` holds: ``chains``
    and ``R`` are None. A distribution without friction (its HKP sensitivity needs the chain
    kinematics) and a sample that needs a message take ``solve`` itself.

    Args:
        mech: the mechanism.

    Returns:
        The chunk solver, ``solve``'s keywords, with ``mech`` bound (DeNOC builds nothing per
        mechanism).
    """
    return functools.partial(solve_lean, mech)


def solve_lean(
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
    """``solve`` without the intermediates: the same numbers, ``chains`` and ``R`` left None.

    One pass of ``kernels.batch.denoc_fused`` over the samples writes the torques, the HKP
    forces and the crank and 6-D motion, nothing else (issue 25: the intermediates of the
    unfused path, ~2 kB a sample, cost as much as the arithmetic). Where the kernel flags a
    sample (a workspace check, a condition number at the limit, a failed parasitic solve) the
    chunk is solved again by ``solve``, which raises or warns with its message.

    Args:
        mech: the mechanism.
        x: ``(n, 4)`` task poses (or ``(n, 6)`` ``x6`` for the counterpart), as in ``solve``.
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(n, 3)`` bite force (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
        weights: ``weighted``: 6 positive numbers or an SPD ``(6, 6)`` matrix.
        torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
        margin: HKP margin (N) of ``compressive-hkp``.
        solver: ``"exact"`` or ``"library"`` (``distribution.distribute``).

    Returns:
        ``MethodResult`` as ``solve``'s, with ``chains`` and ``R`` None.

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).

    Warns:
        NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
    """
    keywords = dict(
        counterpart=counterpart,
        check=check,
        allow_near_singular=allow_near_singular,
        distribution=distribution,
        weights=weights,
        torque_limit=torque_limit,
        margin=margin,
        solver=solver,
    )
    friction = mech.has_friction
    if distribution != "min-norm" and not friction:
        return solve(mech, x, xd, xdd, bite_force, **keywords)
    n = 6 if counterpart else 4
    name = "x6" if counterpart else "q"
    q = np.ascontiguousarray(kinematics.as_batch(x, n, name)[0])
    qd = np.ascontiguousarray(kinematics.as_batch(xd, n, "qd")[0])
    qdd = np.ascontiguousarray(kinematics.as_batch(xdd, n, "qdd")[0])
    f = np.ascontiguousarray(np.atleast_2d(np.asarray(bite_force, dtype=float)))
    N = q.shape[0]
    if qd.shape[0] != N or qdd.shape[0] != N:
        return solve(mech, x, xd, xdd, bite_force, **keywords)
    out = np.empty((7, N, 6))  # x6, x6_d, x6_dd, theta, theta_d, theta_dd, tau
    lam = np.empty((N, 2))
    N_f = N if friction else 1
    tau_friction = np.zeros((N, 6)) if not friction else np.empty((N, 6))
    quadrant, infeasible = np.empty(N_f, np.int64), np.zeros(N_f, dtype=np.bool_)
    if friction:
        L_T = (
            np.eye(6)
            if weights is None or distribution != "weighted"
            else np.ascontiguousarray(np.linalg.cholesky(weight_matrix(weights)).T)
        )
        strategy = STRATEGIES.index(distribution)
        limit = strategy_limits(torque_limit, distribution)
    else:
        L_T, strategy, limit = np.eye(6), 0, np.zeros(6)
    pk = pack(mech)
    first = batch.denoc_fused(
        pk.P,
        pk.C,
        counterpart,
        check,
        float(workspace.COND_LIMIT),
        friction,
        q,
        qd,
        qdd,
        f,
        L_T,
        strategy,
        limit,
        float(margin),
        *out,
        lam,
        tau_friction,
        quadrant,
        infeasible,
    )
    if first >= 0:  # the unfused path names the sample (the same numbers where it does not)
        return solve(mech, x, xd, xdd, bite_force, **keywords)
    x6, x6_d, x6_dd, theta, theta_d, theta_dd, tau = out
    extra = {}
    if friction and not counterpart:
        extra["quadrant"] = quadrant
        if distribution != "min-norm":
            extra["infeasible"] = infeasible
    return MethodResult(
        tau=tau,
        hkp_force=None if counterpart else lam,
        theta=theta,
        theta_d=theta_d,
        theta_dd=theta_dd,
        x6=x6,
        x6_d=x6_d,
        x6_dd=x6_dd,
        tau_friction=tau_friction,
        **extra,
    )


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
    """DeNOC inverse dynamics, projecting body by body (the method contract, ``rapm_pin.methods``).

    Same equations as ``solve_blocks``; kernels ``kernels.dynamics``.

    RAPM: ``R = J_theta1^T c + A^T W`` (Eq. 37 with ``T = T_h T_d J_theta1`` and
    ``t_EE = A q_EE_dot``), ``tau = (J_theta1^T)^+ R`` (Eq. 38), and the HKP forces from the 6-D
    balance ``J_EE^T diag(1/q_GS) (tau - c) = W - W_hkp lambda``. 6RSS: ``tau = c + K^T W``.
    A ``distribution`` other than ``min-norm`` moves the torques in the null space with the HKP
    sensitivity of that balance (``hkp_sensitivity``, ``rapm_pin.distribution.distribute``).
    With friction: ``solve_with_friction``.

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
        ``MethodResult`` (with ``chains`` and, without friction, ``R``).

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
    f = np.ascontiguousarray(np.atleast_2d(np.asarray(bite_force, dtype=float)))
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
    )
    N, n = ck.theta.shape[0], motion.n
    if ck.gram_chol is not None:
        gram_chol = ck.gram_chol
    else:
        gram_chol = np.empty((N, n, n))
        batch.conditioning(ck.J_theta1, np.empty((N, n, n)), gram_chol, np.empty(N))
    c, W, tau = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6))
    R, lam = np.empty((N, n)), np.empty((N, 2))
    pk = pack(mech)
    batch.denoc(
        pk.P,
        pk.C,
        counterpart,
        motion.p,
        motion.R,
        motion.A,
        motion.t_EE,
        motion.t_EE_dot,
        ck.GS,
        ck.r_M,
        ck.SM,
        ck.q_GS,
        ck.J_EE,
        ck.J_theta1,
        ck.theta_dd,
        ck.A_S,
        ck.A_M,
        gram_chol,
        f,
        c,
        W,
        R,
        tau,
        lam,
    )
    z = infeasible = None
    if not counterpart and distribution != "min-norm":
        N2 = null_space_basis(ck.J_theta1)
        d = distribute(
            distribution,
            tau,
            lam,
            N2,
            hkp_sensitivity(mech, ck, N2),
            weights=weights,
            torque_limit=torque_limit,
            margin=margin,
            fallback=True,
            solver=solver,
        )
        tau, lam, z, infeasible = d.tau, d.hkp_force, d.z, d.infeasible
    return _result(
        ck,
        tau,
        None if counterpart else lam,
        np.zeros_like(tau),
        R=R,
        z=z,
        infeasible=infeasible,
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
    """DeNOC with HKP and motor friction (issue 16), in one compiled kernel per sample.

    ``tau_dyn = a + sum_k (g_k N_k + mu |N_k| h_k)`` with ``a = c + K^T W``; the normal forces of
    least ``tau_dyn^T W_w tau_dyn`` (``weights`` ``W_w``, default the identity: the minimum
    norm) by the exact quadrant search of ``rapm_pin.friction``, and the motors deliver
    ``tau = tau_dyn + b theta_d + c tanh(theta_d / w)``. The 6RSS gets only the motor friction.
    ``distribution`` (``min-max``, ``bounded``, ``compressive-hkp``, ``min-hkp-load``, with
    ``torque_limit (6,)`` and ``margin``) solves that strategy exactly over the sign quadrants
    instead (``kernels.distribution.distribute_friction``; ``infeasible`` flags the samples
    without a solution, which keep the minimum-norm torques). Works at ``mu = 0`` as well (the
    quadrant route without friction; ``solve`` takes it only for a mechanism with friction).

    Args:
        mech: the mechanism (its ``hkp.friction`` ``mu`` and the chains' motor friction).
        x: ``(n, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(n, 6)`` ``x6`` (Eq. 5) for the
            counterpart.
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs, motor friction only).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        weights: ``W_w``, 6 positive numbers or an SPD ``(6, 6)`` matrix (None: the identity).
        distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
        torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
        margin: HKP margin (N) of ``compressive-hkp``.

    Returns:
        ``MethodResult`` with ``tau_friction`` and, for the RAPM, ``quadrant`` (and
        ``infeasible`` unless ``min-norm``).

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).

    Warns:
        NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
    """
    f = np.ascontiguousarray(np.atleast_2d(np.asarray(bite_force, dtype=float)))
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
    )
    N = ck.theta.shape[0]
    c, W, tau = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6))
    lam = np.empty((N, 2))
    pk = pack(mech)
    L_T = (
        np.eye(6)
        if weights is None
        else np.ascontiguousarray(np.linalg.cholesky(weight_matrix(weights)).T)
    )
    strategy = STRATEGIES.index(distribution)
    limit = strategy_limits(torque_limit, distribution)
    tau_dyn, tau_friction, quadrant = np.empty((N, 6)), np.empty((N, 6)), np.empty(N, np.int64)
    infeasible = np.zeros(N, dtype=np.bool_)
    batch.denoc_friction(
        pk.P,
        pk.C,
        counterpart,
        motion.p,
        motion.R,
        motion.t_EE,
        motion.t_EE_dot,
        ck.GS,
        ck.r_M,
        ck.SM,
        ck.q_GS,
        ck.J_EE,
        ck.theta_d,
        ck.theta_dd,
        ck.A_S,
        ck.A_M,
        f,
        L_T,
        strategy,
        limit,
        float(margin),
        c,
        W,
        tau_dyn,
        tau_friction,
        tau,
        lam,
        quadrant,
        infeasible,
    )
    if counterpart:
        return _result(ck, tau, None, tau_friction)
    return _result(
        ck,
        tau,
        lam,
        tau_friction,
        quadrant=quadrant,
        infeasible=infeasible if distribution != "min-norm" else None,
    )


def _result(ck, tau, hkp, tau_friction, **extra) -> MethodResult:
    """The ``MethodResult`` of a DeNOC solve on the chain kinematics ``ck``."""
    m = ck.motion
    return MethodResult(
        tau=tau,
        hkp_force=hkp,
        theta=ck.theta,
        theta_d=ck.theta_d,
        theta_dd=ck.theta_dd,
        x6=m.x6,
        x6_d=m.x6_d,
        x6_dd=m.x6_dd,
        tau_friction=tau_friction,
        chains=ck,
        **extra,
    )


def hkp_sensitivity(mech: Mechanism, ck: kinematics.ChainKinematics, N2: np.ndarray) -> np.ndarray:
    """``(N, 2, 2)``: change of the HKP forces per unit null-space torque coordinate ``z``.

    With ``tau = tau_min + N2 z``, from ``W_hkp lambda = W - J_EE^T diag(1/q_GS) (tau - c)``.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` RAPM samples.
        N2: ``(N, 6, 2)`` null-space basis of ``J_theta1^T`` (``distribution.null_space_basis``).

    Returns:
        ``(N, 2, 2)`` ``Lambda = d lambda / d z`` (N per unit ``z``).
    """
    B = hkp_wrench_basis(mech, ck.motion)
    Bt = np.swapaxes(B, 1, 2)
    rhs = -(np.swapaxes(ck.J_EE, 1, 2) @ (N2 / ck.q_GS[..., None]))  # (N, 6, 2)
    return np.linalg.solve(Bt @ B, Bt @ rhs)


# ---------------------------------------------------------------------------------------
# Joint reactions: loop forces at M_i from the chains' Newton-Euler equations
# ---------------------------------------------------------------------------------------
def loop_forces(mech: Mechanism, ck: kinematics.ChainKinematics, tau: np.ndarray) -> np.ndarray:
    """``(N, 6, 3)``: force of coupler ``i`` on the end effector at ``M_i`` (in ``{S}``).

    Per chain, the coupler's Newton-Euler equations give its end forces up to their axial
    difference (no axial inertia, Eq. 14), which the crank's shaft equation with ``tau_i`` fixes.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples.
        tau: ``(N, 6)`` torques the chains receive (N*m; motor friction removed).

    Returns:
        ``(N, 6, 3)`` loop forces (N).
    """
    # F_c = f_S + f_M and, about the mass centre S + lam S_iM_i, n_c = L X x u with
    # u = (1 - lam) f_M - lam f_S: f_M = lam F_c + u, f_S = (1 - lam) F_c - u
    n_c, F_c = coupler_wrenches(mech, ck)
    L = mech.coupler_length[:, None]
    lam = mech.coupler_com_distance[:, None] / L
    x = ck.SM / L
    u_perp = (1.0 / L) * kinematics.cross(n_c, x)  # u perpendicular to the rod (today's rounding)
    # crank about its shaft: Izz theta_dd = tau - (Z_C x GS) . f_S + Z_C . (r_c x m g)
    zc_gs = kinematics.cross(mech.Z_C, ck.GS)
    h_ax = crank_axial_inertia(mech) * ck.theta_dd
    if mech.general_bodies:
        h_ax = h_ax - crank_gravity_moments(mech, ck)
    mu = (kinematics.dot(zc_gs, (1.0 - lam) * F_c - u_perp) - (tau - h_ax)) / kinematics.dot(
        zc_gs, x
    )
    f_M = lam * F_c + u_perp + mu[..., None] * x  # force of the end effector on the coupler
    return -f_M
