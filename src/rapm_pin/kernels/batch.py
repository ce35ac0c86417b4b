"""The batch path: the per-sample kernels looped over samples.

The batch path: compiled loops over samples that call the per-sample kernels, writing into
``(N, ...)`` arrays (``rapm_pin.kinematics`` and ``rapm_pin.denoc`` allocate and wrap them).
"""

from __future__ import annotations

import numpy as np

from . import chains, checks, distribution, dynamics, fk, task
from .jit import kernel, runtime_kernel
from .layout import MU, SURFACE


@runtime_kernel
def parasitic(P, q, order, Z, gamma, Z_q, gamma_q, Z_qq, gamma_qq):
    """Eq. (5) and its derivatives for ``q (N, 4)`` (warm-started along the samples)."""
    trig, warm = np.empty(6), np.full(6, np.nan)
    for i in range(q.shape[0]):
        Z[i], gamma[i] = task.parasitic(
            P, q[i], order, Z_q[i], gamma_q[i], Z_qq[i], gamma_qq[i], trig, warm
        )


@runtime_kernel
def rotation_xyz(alpha, beta, gamma, R):
    """``Rx Ry Rz`` for flat angle arrays ``(M,)`` into ``R (M, 3, 3)``."""
    trig = np.empty(6)
    for i in range(alpha.shape[0]):
        task.rotation_xyz(alpha[i], beta[i], gamma[i], R[i], trig)


@runtime_kernel
def angular_velocity_map(alpha, beta, E):
    """``E`` for flat angle arrays ``(M,)`` into ``E (M, 3, 3)``."""
    trig = np.empty(6)
    for i in range(alpha.shape[0]):
        task.angular_velocity_map(alpha[i], beta[i], E[i], trig)


@runtime_kernel
def ee_motion(
    P, q, qd, qdd, level, x6, R, E, A, Phi_q, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot
):
    """``task.ee_motion`` for every sample; the rate outputs have one row below their level.

    The parasitic solve on second-order surfaces starts from the previous sample's solution.
    """
    H1 = np.empty((4, 4))
    H2 = np.empty((4, 4))
    trig, warm = np.empty(6), np.full(6, np.nan)
    for i in range(q.shape[0]):
        j1 = i if level >= 1 else 0
        j2 = i if level >= 2 else 0
        task.ee_motion(
            P,
            q[i],
            qd[j1],
            qdd[j2],
            level,
            x6[i],
            R[i],
            E[i],
            A[i],
            Phi_q[i],
            x6_d[j1],
            x6_dd[j2],
            t_EE[j1],
            t_EE_dot[j2],
            E_dot[j1],
            Phi_q_dot[j1],
            H1,
            H2,
            trig,
            warm,
        )


@runtime_kernel
def chain_kinematics(
    P,
    C,
    x6,
    R,
    A,
    qd,
    t_EE,
    t_EE_dot,
    level,
    use_hint,
    theta_hint,
    check,
    check_J_EE,
    theta,
    ratio,
    GS,
    r_M,
    SM,
    q_GS,
    J_EE,
    J_theta1,
    theta_d,
    theta_dd,
    V_S,
    V_M,
    A_S,
    A_M,
    gram_chol,
    flags,
    ujoint_sin,
    condyle_flags,
    condyles,
    cond_J_theta1,
    cond_J_EE,
):
    """Chain kinematics, Gram factors and (with ``check``) workspace flags of every sample.

    ``chains.chain_kinematics``, the Cholesky factor of ``J_theta1^T J_theta1`` and, with
    ``check``, the workspace flags and condition numbers of every sample.
    """
    n = A.shape[2]
    G = np.empty((n, n))
    G6 = np.empty((6, 6))
    L6 = np.empty((6, 6))
    hi, lo, w = np.empty(6), np.empty(6), np.empty(6)
    for i in range(x6.shape[0]):
        j1 = i if level >= 1 else 0
        j2 = i if level >= 2 else 0
        h = i if use_hint else 0
        c = i if check else 0
        cond_J_theta1[c], cond_J_EE[c] = _chain_sample(
            P, C, x6[i], R[i], A[i], qd[j1], t_EE[j1], t_EE_dot[j2], level, use_hint,
            theta_hint[h], check, check_J_EE, theta[i], ratio[i], GS[i], r_M[i], SM[i],
            q_GS[i], J_EE[i], J_theta1[i], theta_d[j1], theta_dd[j2], V_S[j1], V_M[j1],
            A_S[j2], A_M[j2], gram_chol[i], flags[c], ujoint_sin[c], condyle_flags[c:c + 1],
            condyles[c], G, G6, L6, hi, lo, w,
        )  # fmt: skip


@kernel
def _chain_sample(
    P, C, x6, R, A, qd, t_EE, t_EE_dot, level, use_hint, theta_hint, check, check_J_EE, theta,
    ratio, GS, r_M, SM, q_GS, J_EE, J_theta1, theta_d, theta_dd, V_S, V_M, A_S, A_M, gram_chol,
    flags, ujoint_sin, condyle_flag, condyles, G, G6, L6, hi, lo, w,
):  # fmt: skip
    """``chains.chain_kinematics``, the Gram factor and (with ``check``) the flags of one sample.

    Writes ``condyle_flag[0]``; returns ``(cond(J_theta1), cond(J_EE))`` (only with ``check``,
    the latter only with ``check_J_EE``; else the inputs' placeholders 0).
    """
    n = A.shape[1]
    chains.chain_kinematics(
        C, x6[:3], R, A, qd, t_EE, t_EE_dot, level, use_hint, theta_hint, theta, ratio, GS,
        r_M, SM, q_GS, J_EE, J_theta1, theta_d, theta_dd, V_S, V_M, A_S, A_M,
    )  # fmt: skip
    checks.gram(J_theta1, G)
    checks.cholesky(G, gram_chol)
    cond_theta1 = cond_EE = 0.0
    if check:
        checks.chain_flags(C, theta, ratio, GS, SM, q_GS, flags, ujoint_sin)
        condyle_flag[0] = checks.condyle_flags(P, x6[:3], R, condyles)
        cond_theta1 = np.sqrt(checks.spd_cond(G, gram_chol, hi[:n], lo[:n], w[:n]))
        if check_J_EE:
            cond_EE = checks.conditioning(J_EE, G6, L6, hi, lo, w)
    return cond_theta1, cond_EE


@runtime_kernel
def conditioning(J, G, Lf, cond):
    """``cond(J[i])`` estimates and the Cholesky factors of ``J[i]^T J[i]`` for ``J (N, m, n)``."""
    n = J.shape[2]
    hi, lo, w = np.empty(n), np.empty(n), np.empty(n)
    for i in range(J.shape[0]):
        cond[i] = checks.conditioning(J[i], G[i], Lf[i], hi, lo, w)


@runtime_kernel
def denoc(
    P,
    C,
    counterpart,
    p,
    R,
    A,
    t_EE,
    t_EE_dot,
    GS,
    r_M,
    SM,
    q_GS,
    J_EE,
    J_theta1,
    theta_dd,
    A_S,
    A_M,
    gram_chol,
    bite,
    c,
    W,
    R_rhs,
    tau,
    lam,
):
    """DeNOC torques (and HKP forces) of every sample.

    DeNOC of every sample (``dynamics``): the RAPM's minimum-norm torques and HKP forces, or
    with ``counterpart`` the 6RSS's torques (``p (N, 3)``: ``O_M``, where the surface normals are
    taken on second-order surfaces).
    """
    n = A.shape[2]
    x = np.empty(n)
    B = np.empty((6, 2))
    LU, piv = np.empty((6, 6)), np.empty(6)
    for i in range(R.shape[0]):
        b = bite[i if bite.shape[0] > 1 else 0]
        _denoc_sample(
            P, C, counterpart, p[i], R[i], A[i], t_EE[i], t_EE_dot[i], GS[i], r_M[i], SM[i],
            q_GS[i], J_EE[i], J_theta1[i], theta_dd[i], A_S[i], A_M[i], gram_chol[i], b, c[i],
            W[i], R_rhs[i], tau[i], lam[i], x, B, LU, piv,
        )  # fmt: skip


@kernel
def _denoc_sample(
    P, C, counterpart, p, R, A, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_EE, J_theta1, theta_dd, A_S,
    A_M, gram_chol, bite, c, W, R_rhs, tau, lam, x, B, LU, piv,
):  # fmt: skip
    """The DeNOC of one sample: ``c, W``, then the 6RSS's or the RAPM's torques and HKP forces."""
    dynamics.joint_and_ee_terms(
        P, C, R, t_EE, t_EE_dot, GS, r_M, SM, theta_dd, A_S, A_M, bite, c, W
    )  # fmt: skip
    if counterpart:
        dynamics.counterpart_torques(J_EE, q_GS, c, W, LU, piv, tau)
    else:
        dynamics.min_norm_torques(J_theta1, A, gram_chol, c, W, R_rhs, x, tau)
        dynamics.hkp_forces(P, p, R, J_EE, q_GS, c, tau, W, B, lam)


@runtime_kernel
def denoc_friction(
    P,
    C,
    counterpart,
    p,
    R,
    t_EE,
    t_EE_dot,
    GS,
    r_M,
    SM,
    q_GS,
    J_EE,
    theta_d,
    theta_dd,
    A_S,
    A_M,
    bite,
    L_T,
    strategy,
    limit,
    margin,
    c,
    W,
    tau_dyn,
    tau_friction,
    tau,
    lam,
    quadrant,
    infeasible,
):
    """DeNOC torques with friction of every sample (issue 16).

    ``dynamics.friction_torques`` (minimum ``||L_T tau_dyn||``) and, for the other strategies,
    ``distribution.distribute_friction`` from there (an infeasible sample keeps the former and
    is flagged).
    """
    scratch = _friction_scratch()
    other = strategy != distribution.MIN_NORM and strategy != distribution.WEIGHTED
    for i in range(R.shape[0]):
        b = bite[i if bite.shape[0] > 1 else 0]
        dynamics.joint_and_ee_terms(
            P,
            C,
            R[i],
            t_EE[i],
            t_EE_dot[i],
            GS[i],
            r_M[i],
            SM[i],
            theta_dd[i],
            A_S[i],
            A_M[i],
            b,
            c[i],
            W[i],
        )
        quadrant[i], infeasible[i] = _friction_sample(
            P, C, counterpart, other, p[i], R[i], t_EE[i], J_EE[i], q_GS[i], theta_d[i], c[i],
            W[i], L_T, strategy, limit, margin, tau_dyn[i], tau_friction[i], tau[i], lam[i],
            scratch,
        )  # fmt: skip


@runtime_kernel
def _friction_scratch():
    """The scratch arrays of ``_friction_sample`` (allocated once per batch)."""
    return (
        np.empty((6, 6)),
        np.empty((6, 2)),
        np.empty((6, 2)),
        np.empty((6, 2)),
        np.empty((6, 2)),
        np.empty((6, 2)),
        np.empty(6),
        np.empty(6),
        np.empty(6),
        np.empty(3),
        np.empty(2),
        np.empty((2, 2)),
        np.empty((2, 2)),
        np.empty((3, 3)),
        np.empty(2),
        np.empty((14, 2)),
        np.empty((14, 2)),
        np.empty(14),
        np.empty(3),
        np.empty(6),
    )


@kernel
def _friction_sample(
    P, C, counterpart, other, p, R, t_EE, J_EE, q_GS, theta_d, c, W, L_T, strategy, limit,
    margin, tau_dyn, tau_friction, tau, lam, scratch,
):  # fmt: skip
    """Torques with friction of one sample from its ``c, W``: ``(quadrant, infeasible)``.

    ``dynamics.friction_torques`` (minimum ``||L_T tau_dyn||``) and, with ``other`` (a strategy
    other than the minimum norm), ``distribution.distribute_friction`` from there (an
    infeasible sample keeps the former and is flagged).
    """
    LU, B, G, H, Cq, Cw, y, a, aw, u, y2, H2, Lh, M3, g, Cd, D, ud, rhs, piv = scratch
    quadrant = dynamics.friction_torques(
        P,
        C,
        counterpart,
        p,
        R,
        t_EE,
        J_EE,
        q_GS,
        theta_d,
        c,
        W,
        L_T,
        LU,
        piv,
        B,
        y,
        u,
        G,
        H,
        a,
        aw,
        Cq,
        Cw,
        y2,
        tau_dyn,
        tau_friction,
        tau,
        lam,
    )
    if other and not counterpart:
        q = distribution.distribute_friction(
            strategy,
            limit,
            margin,
            a,
            tau_friction,
            G,
            H,
            P[MU],
            tau,
            tau_dyn,
            lam,
            Cq,
            y2,
            H2,
            g,
            Cd,
            ud,
            Lh,
            D,
            M3,
            rhs,
        )
        if q < 0:
            return quadrant, True
        return q, False
    return quadrant, False


@runtime_kernel
def distribute_friction(
    strategy, limit, margin, a, f, G, H, mu, tau, tau_dyn, lam, quadrant, infeasible
):
    """``distribution.distribute_friction`` of every sample.

    ``tau, tau_dyn, lam`` hold the minimum-norm solution on entry, kept where infeasible.
    """
    Cs, Hq, Lh, M3 = np.empty((6, 2)), np.empty((2, 2)), np.empty((2, 2)), np.empty((3, 3))
    y, g, rhs = np.empty(2), np.empty(2), np.empty(3)
    Cd, D, u = np.empty((14, 2)), np.empty((14, 2)), np.empty(14)
    for i in range(a.shape[0]):
        q = distribution.distribute_friction(
            strategy,
            limit,
            margin,
            a[i],
            f[i],
            G[i],
            H[i],
            mu,
            tau[i],
            tau_dyn[i],
            lam[i],
            Cs,
            y,
            Hq,
            g,
            Cd,
            u,
            Lh,
            D,
            M3,
            rhs,
        )
        infeasible[i] = q < 0
        if q >= 0:
            quadrant[i] = q


@runtime_kernel
def forward_kinematics(P, C, theta, q, step_tol, max_iter, iterations, residual):
    """``fk.forward_kinematics`` for every sample (``q (N, 4)`` holds the seeds, updated)."""
    x6 = np.empty(6)
    R, E = np.empty((3, 3)), np.empty((3, 3))
    A, Phi_q = np.empty((6, 4)), np.empty((6, 4))
    H, trig, warm = np.empty((4, 4)), np.empty(6), np.full(6, np.nan)
    r_M, GS, SM = np.empty((6, 3)), np.empty((6, 3)), np.empty((6, 3))
    lengths, res = np.empty(6), np.empty(6)
    J_EE, J = np.empty((6, 6)), np.empty((6, 4))
    G, Lf, step = np.empty((4, 4)), np.empty((4, 4)), np.empty(4)
    for i in range(theta.shape[0]):
        iterations[i], residual[i] = fk.forward_kinematics(
            P,
            C,
            theta[i],
            q[i],
            step_tol,
            max_iter,
            x6,
            R,
            E,
            A,
            Phi_q,
            H,
            trig,
            r_M,
            GS,
            SM,
            lengths,
            res,
            J_EE,
            J,
            G,
            Lf,
            step,
            warm,
        )


@kernel
def universal_angles(C, theta, SM, out):
    """``chains.universal_angles`` of every sample and chain: ``out (N, 6, 2)``."""
    for i in range(theta.shape[0]):
        for k in range(6):
            out[i, k, 0], out[i, k, 1] = chains.universal_angles(C, k, theta[i, k], SM[i])


@runtime_kernel
def tree_seeds(P, C, x6, R, A, check, cond_limit, columns, Q):
    """Tree configurations of the poses in one pass: the closed-form chains, checks, joint values.

    Per sample ``chains.chain_pose`` (home branch), with ``check`` the decisions of
    ``chain_kinematics``' checks (the conditioning by ``checks.cond_below``; ``cond(J_EE)`` too
    for ``x6`` poses), then the rows of ``Q (N, nq)``: ``x6`` at ``columns[0]``, the crank
    angles at ``columns[1]``, the universal-joint angles at ``columns[2]``, ``columns[3]``
    (``columns (4, 6)`` int64; the other entries of ``Q`` are left as they are). ``x6 (N,
    6)``, ``R (N, 3, 3)``, ``A (N, 6, n)`` of ``ee_motion``. Returns the first sample that needs
    a message (a workspace flag, a condition number not below ``cond_limit``), or -1.
    """
    n = A.shape[2]
    theta, ratio, q_GS, ujoint_sin = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    GS, r_M, SM = np.empty((6, 3)), np.empty((6, 3)), np.empty((6, 3))
    J_EE, J_theta1, hint = np.empty((6, 6)), np.empty((6, n)), np.zeros(6)
    G, gram_chol, G6, L6 = np.empty((n, n)), np.empty((n, n)), np.empty((6, 6)), np.empty((6, 6))
    flags, condyles = np.zeros(6, dtype=np.int64), np.empty((2, 3))
    hi, lo, w = np.empty(6), np.empty(6), np.empty(6)
    for i in range(x6.shape[0]):
        chains.chain_pose(
            C, x6[i, :3], R[i], A[i], False, hint, theta, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1
        )
        if check:
            checks.gram(J_theta1, G)
            checks.cholesky(G, gram_chol)
            if checks.flagged(
                P, C, x6[i, :3], R[i], theta, ratio, GS, SM, q_GS, J_EE, G, gram_chol, cond_limit,
                n == 6, flags, ujoint_sin, condyles, G6, L6, hi, lo, w,
            ):  # fmt: skip
                return i
        for k in range(6):
            Q[i, columns[0, k]] = x6[i, k]
            Q[i, columns[1, k]] = theta[k]
            Q[i, columns[2, k]], Q[i, columns[3, k]] = chains.universal_angles(C, k, theta[k], SM)
    return -1


@kernel
def coupler_wrenches(P, C, SM, A_S, A_M, n_c, F_c):
    """``dynamics.coupler_wrench`` of every chain and sample into ``n_c, F_c (N, 6, 3)``."""
    for i in range(SM.shape[0]):
        for k in range(6):
            (n_c[i, k, 0], n_c[i, k, 1], n_c[i, k, 2], F_c[i, k, 0], F_c[i, k, 1], F_c[i, k, 2]) = (
                dynamics.coupler_wrench(P, C, k, SM[i], A_S[i], A_M[i])
            )


@kernel
def hkp_wrench_basis(P, p, R, B):
    """``dynamics.hkp_wrench_basis`` of every sample (``p (N, 3)``: ``O_M``) into ``B``."""
    for i in range(R.shape[0]):
        dynamics.hkp_wrench_basis(P, p[i], R[i], B[i])


@runtime_kernel
def null_space_basis(J, N2):
    """``distribution.null_space`` of every sample: ``N2 (N, m, m - n)``."""
    m, n = J.shape[1], J.shape[2]
    Q, A, v = np.empty((m, m)), np.empty((m, n)), np.empty(m)
    for i in range(J.shape[0]):
        distribution.null_space(J[i], Q, A, v)
        N2[i] = Q[:, n:]


@runtime_kernel
def distribute(strategy, limit, margin, W, tau, hkp, N2, Lam, z, infeasible):
    """``distribution.distribute`` of every sample (``tau (N, 6)``, ``hkp (N, 2)`` in place)."""
    H, Lh, M3 = np.empty((2, 2)), np.empty((2, 2)), np.empty((3, 3))
    g, u, rhs = np.empty(2), np.empty(12), np.empty(3)
    C, D = np.empty((12, 2)), np.empty((12, 2))
    for i in range(tau.shape[0]):
        infeasible[i] = not distribution.distribute(
            strategy,
            limit,
            margin,
            W,
            tau[i],
            hkp[i],
            N2[i],
            Lam[i],
            z[i],
            H,
            g,
            C,
            u,
            Lh,
            D,
            M3,
            rhs,
        )


@runtime_kernel
def denoc_fused(
    P,
    C,
    counterpart,
    check,
    cond_limit,
    friction,
    q,
    qd,
    qdd,
    bite,
    L_T,
    strategy,
    limit,
    margin,
    x6,
    x6_d,
    x6_dd,
    theta,
    theta_d,
    theta_dd,
    tau,
    lam,
    tau_friction,
    quadrant,
    infeasible,
):
    """The DeNOC of every sample in one pass, writing only the outputs of a ``MethodResult``.

    The kernels of ``ee_motion``, ``chain_kinematics`` and ``denoc`` (or ``denoc_friction`` with
    ``friction``) run per sample on scratch, so nothing else reaches memory: ``x6, x6_d, x6_dd,
    theta, theta_d, theta_dd, tau (N, 6)``, ``lam (N, 2)`` and, with ``friction``,
    ``tau_friction (N, 6)``, ``quadrant, infeasible (N,)`` (the other outputs: ``(1, ...)``
    placeholders). ``q, qd, qdd (N, n)``: task coordinates (``n = 4``) or, with
    ``counterpart``, ``x6`` (``n = 6``). Returns the first sample that needs a message (the
    parasitic solve failed; with ``check`` also a workspace flag or a condition number not below
    ``cond_limit``), or -1: the caller then takes the path that names it (the same numbers).
    """
    n = q.shape[1]
    R, E, E_dot = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    A, Phi_q, Phi_q_dot = np.empty((6, n)), np.empty((6, n)), np.empty((6, n))
    H1, H2, trig = np.empty((4, 4)), np.empty((4, 4)), np.empty(6)
    t_EE, t_EE_dot = np.empty(6), np.empty(6)
    ratio, q_GS, ujoint_sin = np.empty(6), np.empty(6), np.empty(6)
    GS, r_M, SM = np.empty((6, 3)), np.empty((6, 3)), np.empty((6, 3))
    V_S, V_M, A_S, A_M = np.empty((6, 3)), np.empty((6, 3)), np.empty((6, 3)), np.empty((6, 3))
    J_EE, J_theta1, gram_chol = np.empty((6, 6)), np.empty((6, n)), np.empty((n, n))
    flags, condyles, hint = np.zeros(6, dtype=np.int64), np.empty((2, 3)), np.zeros(6)
    G, G6, L6 = np.empty((n, n)), np.empty((6, 6)), np.empty((6, 6))
    hi, lo, w = np.empty(6), np.empty(6), np.empty(6)
    c, W, R_rhs, x = np.empty(6), np.empty(6), np.empty(n), np.empty(n)
    B, LU, piv = np.empty((6, 2)), np.empty((6, 6)), np.empty(6)
    tau_dyn = np.empty(6)
    scratch, warm = _friction_scratch(), np.full(6, np.nan)
    other = strategy != distribution.MIN_NORM and strategy != distribution.WEIGHTED
    curved = n == 4 and P[SURFACE] != 0.0
    for i in range(q.shape[0]):
        b = bite[i if bite.shape[0] > 1 else 0]
        task.ee_motion(
            P, q[i], qd[i], qdd[i], 2, x6[i], R, E, A, Phi_q, x6_d[i], x6_dd[i], t_EE, t_EE_dot,
            E_dot, Phi_q_dot, H1, H2, trig, warm,
        )  # fmt: skip
        if curved and not np.isfinite(x6[i, 2]):
            return i
        chains.chain_kinematics(
            C, x6[i, :3], R, A, qd[i], t_EE, t_EE_dot, 2, False, hint, theta[i], ratio, GS, r_M,
            SM, q_GS, J_EE, J_theta1, theta_d[i], theta_dd[i], V_S, V_M, A_S, A_M,
        )  # fmt: skip
        checks.gram(J_theta1, G)
        checks.cholesky(G, gram_chol)
        if check:  # the decisions of chain_kinematics' checks, the conditioning by its bound
            if checks.flagged(
                P, C, x6[i, :3], R, theta[i], ratio, GS, SM, q_GS, J_EE, G, gram_chol, cond_limit,
                n == 6, flags, ujoint_sin, condyles, G6, L6, hi, lo, w,
            ):  # fmt: skip
                return i
        if friction:
            dynamics.joint_and_ee_terms(
                P, C, R, t_EE, t_EE_dot, GS, r_M, SM, theta_dd[i], A_S, A_M, b, c, W
            )
            quadrant[i], infeasible[i] = _friction_sample(
                P, C, counterpart, other, x6[i], R, t_EE, J_EE, q_GS, theta_d[i], c, W, L_T,
                strategy, limit, margin, tau_dyn, tau_friction[i], tau[i], lam[i], scratch,
            )  # fmt: skip
        else:
            _denoc_sample(
                P, C, counterpart, x6[i], R, A, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_EE,
                J_theta1, theta_dd[i], A_S, A_M, gram_chol, b, c, W, R_rhs, tau[i], lam[i], x, B,
                LU, piv,
            )  # fmt: skip
    return -1
