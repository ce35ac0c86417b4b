"""One compiled call for a controller: encoder state in, torques and HKP forces out.

One compiled call for a controller: crank angles, rates and accelerations in, the six torques
and both HKP forces out, with every check, writing into preallocated arrays (never raising).

The call is the same kernels as the batch path: warm-started forward kinematics (``fk``), the
task rates from ``theta_d = J_theta1 qd`` and ``theta_dd = J_theta1 qdd + J_theta1_dot qd``
(Eq. 25 and its derivative, least squares through the Cholesky factor of ``J_theta1^T J_theta1``;
the velocity-product term is ``chains.chain_kinematics``'s ``theta_dd`` at ``qdd = 0``), the
workspace checks (``checks``) and the DeNOC (``dynamics``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..sanity import sample_scales
from . import chains, checks, distribution, dynamics, fk, task
from .layout import CRANK_RADIUS_MAX, MU, SURFACE, WEIGHT, L

# status codes (documented in rapm_pin.online.Status)
OK = 0
NO_CRANK_SOLUTION = 1
CONDYLE_OUT_OF_RANGE = 2
DEAD_POINT = 3
UJOINT_LOCK = 4
NEAR_SINGULAR = 5
FK_NOT_CONVERGED = 6
BEYOND_SANITY_BOUND = 7
INFEASIBLE_DISTRIBUTION = 8
NON_FINITE_INPUT = 9  # a NaN or an infinity in the inputs or the warm start
INVALID_INPUT = 10  # an input of the wrong shape or not numbers (refused before the kernel)
INVALID_OUTPUT = 11  # an output that is not a writable float64 array of its shape
PARASITIC_SOLVE_FAILED = 12  # no regular solution Z, gamma of the HKP surface equations

# options vector
OPT_STEP_TOL, OPT_MAX_ITER, OPT_RESIDUAL_LIMIT, OPT_COND_LIMIT, OPT_SANITY_FACTOR = 0, 1, 2, 3, 4
OPT_STRATEGY, OPT_MARGIN, OPT_LIMIT = 5, 6, 7  # distribution (kernels.distribution); limits: 6
OPT_FALLBACK = 13  # nonzero: an infeasible distribution keeps the minimum-norm torques
OPT_FRICTION = 14  # nonzero: the mechanism has friction (issue 16; dynamics.friction_torques)
N_OPT = 15
#: where the warm start ``(Z, gamma, q)`` of the parasitic solve on second-order surfaces starts
#: in the 1-D workspace (6 floats; issue 26: the last pose's; NaN: none yet)
WARM_START = 198
#: where the last two poses of ``inverse_dynamics`` are kept (8 floats; NaN: none yet; then 4
#: for the start), and the largest step between them (m, rad per coordinate) that is
#: extrapolated for the next start
HISTORY = 210
EXTRAPOLATION_STEP = 1e-2


@njit(cache=True, inline="always", error_model="numpy")
def _views(ws, w22, w33, w44, w63, w64, w66, wd):
    """The intermediates of one call as views of the workspace.

    The intermediates of one call as views of the workspace (slices only: no reshape, which
    would cost ~60 ns a view). ``condyles (2, 3)`` and ``B (6, 2)`` use the leading part of a
    ``(6, 3)`` and a ``(6, 4)`` slot. Inlined into each kernel (numba's ``inline="always"``):
    called as a function, the tuple of 62 views cost ~1.5 us a call in reference counts (issue
    25), inlined the views the kernel does not use vanish and the others cost nothing.
    """
    x6 = ws[0:6]
    x6_d = ws[6:12]
    x6_dd = ws[12:18]
    t_EE = ws[18:24]
    t_EE_dot = ws[24:30]
    trig = ws[30:36]
    th = ws[36:42]
    ratio = ws[42:48]
    q_GS = ws[48:54]
    th_d = ws[54:60]
    th_dd = ws[60:66]
    hi = ws[66:70]
    lo = ws[70:74]
    w = ws[74:78]
    ujs = ws[78:84]
    lengths = ws[84:90]
    res = ws[90:96]
    q_ws = ws[96:100]
    x = ws[100:104]
    c = ws[104:110]
    W = ws[110:116]
    Rr = ws[116:120]
    zero = ws[120:124]
    v6 = ws[124:130]
    g2 = ws[130:132]
    u12 = ws[132:144]
    z2 = ws[144:146]
    rhs3 = ws[146:149]
    warm = ws[WARM_START : WARM_START + 6]
    R = w33[0]
    E = w33[1]
    E_dot = w33[2]
    H1 = w44[0]
    H2 = w44[1]
    G = w44[2]
    Lf = w44[3]
    GS = w63[0]
    r_M = w63[1]
    SM = w63[2]
    V_S = w63[3]
    V_M = w63[4]
    A_S = w63[5]
    A_M = w63[6]
    condyles = w63[7]
    A = w64[0]
    Phi_q = w64[1]
    Phi_q_dot = w64[2]
    J_theta1 = w64[3]
    J = w64[4]
    B = w64[5]
    M = w44[4]
    M3 = w33[3]
    A_scratch = w64[6]
    Q = w66[1]
    W_weights = w66[2]
    H22, Lh, Lam = w22[0], w22[1], w22[2]
    C_d, D_d, N2 = wd[0][:12], wd[1][:12], wd[2][:12]
    J_EE = w66[0]
    return (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _friction_views(ws, w64, w66, wd):
    """Return the friction scratch (issue 16) as views of the workspace.

    Vectors of ``ws``, ``(6, 2)`` parts of ``w64`` slots 7-10, the weight factor ``L_T``
    (``w66[3]``, set at construction), ``LU`` (``w66[4]``), the ``(14, 2)`` constraint rows
    of ``distribution.distribute_friction`` (``wd[3]``, ``wd[4]``) and the pivots of ``LU``.
    """
    return (
        ws[149:155],
        ws[155:161],
        ws[161:164],
        ws[164:166],
        ws[166:172],
        ws[172:178],
        w64[7][:, 0:2],
        w64[8][:, 0:2],
        w64[9][:, 0:2],
        w64[10][:, 0:2],
        w66[3],
        w66[4],
        ws[178:184],
        ws[184:198],
        wd[3],
        wd[4],
        ws[204:210],
    )


#: floats of the 1-D workspace
WORK_SIZE = 222
#: where ``tau_friction (6,)`` of the last call starts in the 1-D workspace
TAU_FRICTION_START = 172


def new_workspace():
    """The preallocated workspace ``(ws, w22, w33, w44, w63, w64, w66, wd)`` of these kernels."""
    w66 = np.zeros((5, 6, 6))
    w66[3] = np.eye(6)  # L_T of the friction search: the minimum norm
    ws = np.zeros(WORK_SIZE)
    ws[WARM_START : WARM_START + 6] = np.nan
    ws[HISTORY : HISTORY + 8] = np.nan
    return (
        ws,
        np.zeros((3, 2, 2)),
        np.zeros((4, 3, 3)),
        np.zeros((5, 4, 4)),
        np.zeros((8, 6, 3)),
        np.zeros((11, 6, 4)),
        w66,
        np.zeros((5, 14, 2)),
    )


@njit(cache=True, error_model="numpy")
def inverse_dynamics(
    P,
    C,
    opts,
    ws,
    w22,
    w33,
    w44,
    w63,
    w64,
    w66,
    wd,
    flags,
    theta,
    theta_d,
    theta_dd,
    bite,
    state,
    tau,
    hkp,
):
    """Minimum-norm torques ``tau (6,)`` and HKP forces ``hkp (2,)`` for one joint-space state.

    ``state (3, 4)``: row 0 holds the warm start of the forward kinematics on entry and ``q`` on
    return (left unchanged when the forward kinematics fails); rows 1-2 receive ``qd, qdd``.
    ``ws (WORK_SIZE,)`` and ``flags (6,)`` (int64) are the preallocated workspace.
    Returns a status code (``OK`` = 0; see ``rapm_pin.online.Status``).
    """
    (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    ) = _views(ws, w22, w33, w44, w63, w64, w66, wd)
    # entry checks (issue 24): never read or write past an array; a bad reading keeps the warm
    # start, so the next valid sample recovers
    if (
        theta.shape[0] != 6
        or theta_d.shape[0] != 6
        or theta_dd.shape[0] != 6
        or bite.shape[0] != 3
        or state.shape[0] != 3
        or state.shape[1] != 4
    ):
        return INVALID_INPUT
    if tau.shape[0] != 6 or hkp.shape[0] != 2:
        return INVALID_OUTPUT
    for k in range(6):
        if not (
            math.isfinite(theta[k]) and math.isfinite(theta_d[k]) and math.isfinite(theta_dd[k])
        ):
            return NON_FINITE_INPUT
    for k in range(3):
        if not math.isfinite(bite[k]):
            return NON_FINITE_INPUT
    q, qd, qdd = state[0], state[1], state[2]
    # the forward kinematics starts from the last two poses extrapolated (one Gauss-Newton
    # iteration fewer along a trajectory), when the warm start is the last pose and the step
    # between them is small; from the warm start itself otherwise or where that fails
    last, before = ws[HISTORY : HISTORY + 4], ws[HISTORY + 4 : HISTORY + 8]
    start = ws[HISTORY + 8 : HISTORY + 12]
    extrapolate = True
    for j in range(4):
        step = last[j] - before[j]
        extrapolate = extrapolate and q[j] == last[j] and abs(step) <= EXTRAPOLATION_STEP
        start[j] = last[j] + step
    status = -1
    if extrapolate:
        status = forward_kinematics(P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, theta, start)
        if status == OK:
            for j in range(4):
                q[j] = start[j]
    if status != OK:
        status = forward_kinematics(P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, theta, q)
    if status != OK:
        return status
    for j in range(4):
        before[j] = last[j]
        last[j] = q[j]
    # the pose once; task rates qd = J_theta1^+ theta_d, qdd = J_theta1^+ (theta_dd -
    # J_theta1_dot qd)
    task.ee_pose(P, q, True, x6, R, E, A, Phi_q, H1, H2, trig, warm)
    if parasitic_failed(P, x6):
        return PARASITIC_SOLVE_FAILED
    chains.chain_pose(C, x6[:3], R, A, False, th, th, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1)
    checks.gram(J_theta1, G)
    checks.cholesky(G, Lf)
    _least_squares(J_theta1, Lf, theta_d, qd)
    for j in range(4):
        zero[j] = 0.0
    task.ee_rates(qd, zero, 2, E, Phi_q, H1, H2, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot)
    chains.chain_rates(
        C, 2, qd, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_theta1, th_d, th_dd, V_S, V_M, A_S, A_M
    )
    for k in range(6):
        res[k] = theta_dd[k] - th_dd[k]
    _least_squares(J_theta1, Lf, res, qdd)
    return _dynamics_at_pose(
        P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, qd, qdd, bite, tau, hkp
    )


@njit(cache=True, error_model="numpy")
def forward_kinematics(P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, theta, q):
    """Warm-started forward kinematics alone.

    Warm-started forward kinematics alone: ``q (4,)`` holds the warm start and receives the
    pose (left unchanged on failure). Returns ``OK``, ``FK_NOT_CONVERGED``,
    ``PARASITIC_SOLVE_FAILED`` (the iterate left the surfaces' regular solutions) or the status
    of an entry check (``INVALID_INPUT``, ``NON_FINITE_INPUT``).
    """
    (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    ) = _views(ws, w22, w33, w44, w63, w64, w66, wd)
    if theta.shape[0] != 6 or q.shape[0] != 4:
        return INVALID_INPUT
    for k in range(6):
        if not math.isfinite(theta[k]):
            return NON_FINITE_INPUT
    for j in range(4):
        if not math.isfinite(q[j]):
            return NON_FINITE_INPUT
        q_ws[j] = q[j]
    max_iter = int(opts[OPT_MAX_ITER])
    iters, worst = fk.forward_kinematics(
        P,
        C,
        theta,
        q_ws,
        opts[OPT_STEP_TOL],
        max_iter,
        x6,
        R,
        E,
        A,
        Phi_q,
        H1,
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
        x,
        warm,
    )
    if iters >= max_iter or not worst <= opts[OPT_RESIDUAL_LIMIT]:
        return PARASITIC_SOLVE_FAILED if parasitic_failed(P, x6) else FK_NOT_CONVERGED
    for j in range(4):
        if not math.isfinite(q_ws[j]):
            return PARASITIC_SOLVE_FAILED if parasitic_failed(P, x6) else FK_NOT_CONVERGED
    for j in range(4):
        q[j] = q_ws[j]
    return OK


@njit(cache=True, error_model="numpy")
def task_inverse_dynamics(
    P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, q, qd, qdd, bite, tau, hkp
):
    """The checked DeNOC of one task state.

    The checked DeNOC of one task state ``q, qd, qdd (4,)``: minimum-norm torques ``tau (6,)``
    and HKP forces ``hkp (2,)`` (``ws``/``flags`` as in ``inverse_dynamics``). Returns a status.
    """
    (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    ) = _views(ws, w22, w33, w44, w63, w64, w66, wd)
    task.ee_pose(P, q, True, x6, R, E, A, Phi_q, H1, H2, trig, warm)
    if parasitic_failed(P, x6):
        return PARASITIC_SOLVE_FAILED
    chains.chain_pose(C, x6[:3], R, A, False, th, th, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1)
    return _dynamics_at_pose(
        P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, qd, qdd, bite, tau, hkp
    )


@njit(cache=True, error_model="numpy")
def _dynamics_at_pose(
    P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, qd, qdd, bite, tau, hkp
):
    """Rates, checks and DeNOC at the pose in the workspace (``ee_pose``, ``chain_pose``)."""
    (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    ) = _views(ws, w22, w33, w44, w63, w64, w66, wd)
    task.ee_rates(qd, qdd, 2, E, Phi_q, H1, H2, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot)
    chains.chain_rates(
        C, 2, qd, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_theta1, th_d, th_dd, V_S, V_M, A_S, A_M
    )
    status = _check(
        P, C, opts, flags, th, ratio, GS, SM, q_GS, x6, R, condyles, ujs, J_theta1, G, Lf, hi, lo, w
    )
    if status != OK:
        return status
    dynamics.joint_and_ee_terms(P, C, R, t_EE, t_EE_dot, GS, r_M, SM, th_dd, A_S, A_M, bite, c, W)
    strategy = int(opts[OPT_STRATEGY])
    if opts[OPT_FRICTION] != 0.0:
        (
            fy,
            faw,
            fu,
            fy2,
            tau_dyn,
            tau_friction,
            Gf,
            Hf,
            Cq,
            Cw,
            L_T,
            LU,
            fa,
            u14,
            C14,
            D14,
            piv,
        ) = _friction_views(ws, w64, w66, wd)
        dynamics.friction_torques(
            P,
            C,
            False,
            x6,
            R,
            t_EE,
            J_EE,
            q_GS,
            th_d,
            c,
            W,
            L_T,
            LU,
            piv,
            B,
            fy,
            fu,
            Gf,
            Hf,
            fa,
            faw,
            Cq,
            Cw,
            fy2,
            tau_dyn,
            tau_friction,
            tau,
            hkp,
        )
        if strategy != distribution.MIN_NORM and strategy != distribution.WEIGHTED:
            if (
                distribution.distribute_friction(
                    strategy,
                    opts[OPT_LIMIT : OPT_LIMIT + 6],
                    opts[OPT_MARGIN],
                    fa,
                    tau_friction,
                    Gf,
                    Hf,
                    P[MU],
                    tau,
                    tau_dyn,
                    hkp,
                    Cq,
                    fy2,
                    H22,
                    g2,
                    C14,
                    u14,
                    Lh,
                    D14,
                    M3,
                    rhs3,
                )
                < 0
                and opts[OPT_FALLBACK] == 0.0
            ):
                return INFEASIBLE_DISTRIBUTION
        return sanity_status(P, opts[OPT_SANITY_FACTOR], bite, tau, hkp)
    dynamics.min_norm_torques(J_theta1, A, Lf, c, W, Rr, x, tau)
    dynamics.hkp_forces(P, x6, R, J_EE, q_GS, c, tau, W, B, hkp)
    if strategy != distribution.MIN_NORM:
        distribution.null_space(J_theta1, Q, A_scratch, v6)
        for k in range(6):
            N2[k, 0], N2[k, 1] = Q[k, 4], Q[k, 5]
        distribution.hkp_sensitivity(B, J_EE, q_GS, N2, Lam)
        if (
            not distribution.distribute(
                strategy,
                opts[OPT_LIMIT : OPT_LIMIT + 6],
                opts[OPT_MARGIN],
                W_weights,
                tau,
                hkp,
                N2,
                Lam,
                z2,
                H22,
                g2,
                C_d,
                u12,
                Lh,
                D_d,
                M3,
                rhs3,
            )
            and opts[OPT_FALLBACK] == 0.0
        ):
            return INFEASIBLE_DISTRIBUTION
    return sanity_status(P, opts[OPT_SANITY_FACTOR], bite, tau, hkp)


@njit(cache=True, error_model="numpy")
def parasitic_failed(P, x6):
    """Whether the parasitic solve on second-order surfaces failed at the pose ``x6`` (NaN Z)."""
    return P[SURFACE] != 0.0 and not math.isfinite(x6[2])


@njit(cache=True, error_model="numpy")
def _least_squares(J, Lf, b, out):
    """``out = (J^T J)^-1 J^T b`` with ``Lf`` the Cholesky factor of ``J^T J``."""
    n = J.shape[1]
    for j in range(n):
        s = 0.0
        for k in range(J.shape[0]):
            s += J[k, j] * b[k]
        out[j] = s
    checks.cholesky_solve(Lf, out)


@njit(cache=True, error_model="numpy")
def _check(
    P, C, opts, flags, theta, ratio, GS, SM, q_GS, x6, R, condyles, ujs, J_theta1, G, Lf, hi, lo, w
):
    """The workspace checks as one status code.

    The workspace checks of ``rapm_pin.kinematics.chain_kinematics`` as one status code, in the
    same order (crank solution, condyles, dead points, universal joints, conditioning).
    """
    any_chain = checks.chain_flags(C, theta, ratio, GS, SM, q_GS, flags, ujs)
    if any_chain & checks.NO_CRANK_SOLUTION:
        return NO_CRANK_SOLUTION
    if checks.condyle_flags(P, x6[:3], R, condyles):
        return CONDYLE_OUT_OF_RANGE
    if any_chain & checks.DEAD_POINT:
        return DEAD_POINT
    if any_chain & checks.UJOINT_LOCK:
        return UJOINT_LOCK
    checks.gram(J_theta1, G)
    checks.cholesky(G, Lf)
    if not checks.cond_below(G, Lf, opts[OPT_COND_LIMIT], hi, lo, w):  # sqrt(spd_cond) < limit
        return NEAR_SINGULAR
    return OK


@njit(cache=True, error_model="numpy")
def sanity_status(P, factor, bite, tau, hkp):
    """Status of a result against the sanity bound.

    ``BEYOND_SANITY_BOUND`` when a torque or HKP force exceeds ``factor`` times the static
    scale of ``rapm_pin.sanity`` (``F_s = m_total max(|g|, g_0) + |f|``,
    ``tau_s = F_s max |G_iS_i|``); also for a non-finite result, whatever ``factor``.
    """
    tau_s, F_s = sample_scales(P[WEIGHT], P[CRANK_RADIUS_MAX], bite)
    for k in range(6):  # written so that NaN fails; inf fails even with no bound
        if not (math.isfinite(tau[k]) and abs(tau[k]) <= factor * tau_s):
            return BEYOND_SANITY_BOUND
    for k in range(2):
        if not (math.isfinite(hkp[k]) and abs(hkp[k]) <= factor * F_s):
            return BEYOND_SANITY_BOUND
    return OK


#: magnitude of the unit accelerations that probe the mass matrix (large, so that the velocity
#: and gravity terms subtracted from them cost no digits)
PROBE = 1e3


@njit(cache=True, error_model="numpy")
def forward_dynamics(
    P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, q, qd, tau, bite, qdd, hkp
):
    """Task accelerations ``qdd (4,)`` and HKP forces ``hkp (2,)`` under crank torques ``tau``.

    ``J_theta1^T tau = R(q, qd, qdd)`` (Eq. 37) is affine in ``qdd``: ``R = M qdd + b``, with
    ``b = R(q, qd, 0)`` and the columns of the task-space mass matrix ``M`` from ``R`` at probe
    accelerations (the DeNOC of ``dynamics``, no other model). The HKP forces follow from the 6-D
    balance at the solved ``qdd`` with the applied ``tau``. Returns a status of the workspace
    checks at ``q``.
    """
    (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    ) = _views(ws, w22, w33, w44, w63, w64, w66, wd)
    task.ee_pose(P, q, True, x6, R, E, A, Phi_q, H1, H2, trig, warm)
    if parasitic_failed(P, x6):
        return PARASITIC_SOLVE_FAILED
    chains.chain_pose(C, x6[:3], R, A, False, th, th, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1)
    for j in range(4):
        zero[j] = 0.0
    _generalised_forces(
        P,
        C,
        qd,
        zero,
        bite,
        E,
        Phi_q,
        H1,
        H2,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        E_dot,
        Phi_q_dot,
        R,
        GS,
        r_M,
        SM,
        q_GS,
        J_theta1,
        A,
        th_d,
        th_dd,
        V_S,
        V_M,
        A_S,
        A_M,
        c,
        W,
        hi,
    )
    for j in range(4):
        for i in range(4):
            lo[i] = PROBE if i == j else 0.0
        _generalised_forces(
            P,
            C,
            qd,
            lo,
            bite,
            E,
            Phi_q,
            H1,
            H2,
            x6_d,
            x6_dd,
            t_EE,
            t_EE_dot,
            E_dot,
            Phi_q_dot,
            R,
            GS,
            r_M,
            SM,
            q_GS,
            J_theta1,
            A,
            th_d,
            th_dd,
            V_S,
            V_M,
            A_S,
            A_M,
            c,
            W,
            Rr,
        )
        for i in range(4):
            M[i, j] = (Rr[i] - hi[i]) / PROBE
    for i in range(4):  # symmetric in exact arithmetic: use the mean of both triangles
        for j in range(i):
            M[i, j] = M[j, i] = 0.5 * (M[i, j] + M[j, i])
        s = -hi[i]
        for k in range(6):
            s += J_theta1[k, i] * tau[k]
        qdd[i] = s
    checks.cholesky(M, Lf)
    checks.cholesky_solve(Lf, qdd)
    _generalised_forces(
        P,
        C,
        qd,
        qdd,
        bite,
        E,
        Phi_q,
        H1,
        H2,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        E_dot,
        Phi_q_dot,
        R,
        GS,
        r_M,
        SM,
        q_GS,
        J_theta1,
        A,
        th_d,
        th_dd,
        V_S,
        V_M,
        A_S,
        A_M,
        c,
        W,
        Rr,
    )
    dynamics.hkp_forces(P, x6, R, J_EE, q_GS, c, tau, W, B, hkp)
    return _check(
        P, C, opts, flags, th, ratio, GS, SM, q_GS, x6, R, condyles, ujs, J_theta1, G, Lf, hi, lo, w
    )


@njit(cache=True, error_model="numpy")
def _generalised_forces(
    P,
    C,
    qd,
    qdd,
    bite,
    E,
    Phi_q,
    H1,
    H2,
    x6_d,
    x6_dd,
    t_EE,
    t_EE_dot,
    E_dot,
    Phi_q_dot,
    R,
    GS,
    r_M,
    SM,
    q_GS,
    J_theta1,
    A,
    th_d,
    th_dd,
    V_S,
    V_M,
    A_S,
    A_M,
    c,
    W,
    out,
):
    """``R(q, qd, qdd)`` of Eq. (37) into ``out (4,)`` at the pose in the workspace."""
    task.ee_rates(qd, qdd, 2, E, Phi_q, H1, H2, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot)
    chains.chain_rates(
        C, 2, qd, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_theta1, th_d, th_dd, V_S, V_M, A_S, A_M
    )
    dynamics.joint_and_ee_terms(P, C, R, t_EE, t_EE_dot, GS, r_M, SM, th_dd, A_S, A_M, bite, c, W)
    dynamics.task_forces(J_theta1, A, c, W, out)


@njit(cache=True, error_model="numpy")
def crank_state(P, C, ws, w22, w33, w44, w63, w64, w66, wd, q, qd, theta, theta_d):
    """Crank angles and rates at a task state.

    Crank angles and rates ``(6,)`` at the task state ``q, qd``; returns the largest loop
    residual ``| |S_iM_i| - L_i |`` (m) of the closed-form solution (NaN off the workspace).
    """
    (
        x6,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        R,
        E,
        E_dot,
        A,
        Phi_q,
        Phi_q_dot,
        H1,
        H2,
        trig,
        th,
        ratio,
        q_GS,
        th_d,
        th_dd,
        GS,
        r_M,
        SM,
        V_S,
        V_M,
        A_S,
        A_M,
        J_EE,
        J_theta1,
        G,
        Lf,
        hi,
        lo,
        w,
        ujs,
        condyles,
        lengths,
        res,
        J,
        q_ws,
        x,
        c,
        W,
        Rr,
        B,
        zero,
        M,
        M3,
        A_scratch,
        Q,
        W_weights,
        H22,
        Lh,
        Lam,
        C_d,
        D_d,
        N2,
        v6,
        g2,
        u12,
        z2,
        rhs3,
        warm,
    ) = _views(ws, w22, w33, w44, w63, w64, w66, wd)
    task.ee_pose(P, q, True, x6, R, E, A, Phi_q, H1, H2, trig, warm)
    chains.chain_pose(C, x6[:3], R, A, False, th, theta, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1)
    task.ee_rates(qd, qd, 1, E, Phi_q, H1, H2, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot)
    chains.chain_rates(
        C, 1, qd, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_theta1, theta_d, th_dd, V_S, V_M, A_S, A_M
    )
    worst = 0.0
    for k in range(6):
        d = abs(math.sqrt(SM[k, 0] ** 2 + SM[k, 1] ** 2 + SM[k, 2] ** 2) - C[k, L])
        worst = d if not d <= worst else worst
    return worst
