"""One compiled call for a controller: encoder state in, torques and HKP forces out.

One compiled call for a controller: crank angles, rates and accelerations in, the six torques
and both HKP forces out, with every check, writing into preallocated arrays (never raising).
Every kernel takes the mechanism, the options and its intermediates as one argument, the
``workspace.Workspace`` (``new_workspace``).

The call is the same kernels as the batch path: warm-started forward kinematics (``fk``), the
task rates from ``theta_d = J_theta1 qd`` and ``theta_dd = J_theta1 qdd + J_theta1_dot qd``
(Eq. 25 and its derivative, least squares through the Cholesky factor of ``J_theta1^T J_theta1``;
the velocity-product term is ``chains.chain_kinematics``'s ``theta_dd`` at ``qdd = 0``), the
workspace checks (``checks``) and the DeNOC (``dynamics``).
"""

from __future__ import annotations

import math

from ..sanity import sample_scales
from . import chains, checks, distribution, dynamics, fk, task
from .jit import kernel, runtime_kernel
from .layout import CRANK_RADIUS_MAX, MU, SURFACE, WEIGHT, L
from .workspace import new_workspace  # noqa: F401  (the kernels' one workspace, re-exported)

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
#: the largest step between the last two poses (m, rad per coordinate) that is extrapolated for
#: the next start of the forward kinematics
EXTRAPOLATION_STEP = 1e-2


@runtime_kernel
def inverse_dynamics(work, theta, theta_d, theta_dd, bite, state, tau, hkp):
    """Minimum-norm torques ``tau (6,)`` and HKP forces ``hkp (2,)`` for one joint-space state.

    ``work``: the ``workspace.Workspace`` (mechanism, options and every intermediate).
    ``state (3, 4)``: row 0 holds the warm start of the forward kinematics on entry and ``q`` on
    return (left unchanged when the forward kinematics fails); rows 1-2 receive ``qd, qdd``.
    Returns a status code (``OK`` = 0; see ``rapm_pin.online.Status``).
    """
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
    last, before, start = work.pose_last, work.pose_before, work.fk_start
    extrapolate = True
    for j in range(4):
        step = last[j] - before[j]
        extrapolate = extrapolate and q[j] == last[j] and abs(step) <= EXTRAPOLATION_STEP
        start[j] = last[j] + step
    status = -1
    if extrapolate:
        status = forward_kinematics(work, theta, start)
        if status == OK:
            for j in range(4):
                q[j] = start[j]
    if status != OK:
        status = forward_kinematics(work, theta, q)
    if status != OK:
        return status
    for j in range(4):
        before[j] = last[j]
        last[j] = q[j]
    # the pose once; task rates qd = J_theta1^+ theta_d, qdd = J_theta1^+ (theta_dd -
    # J_theta1_dot qd)
    if not _pose(work, q, work.th):
        return PARASITIC_SOLVE_FAILED
    J_theta1, Lf = work.J_theta1, work.Lf
    checks.gram(J_theta1, work.G)
    checks.cholesky(work.G, Lf)
    _least_squares(J_theta1, Lf, theta_d, qd)
    zero = work.zero
    for j in range(4):
        zero[j] = 0.0
    _rates(work, qd, zero, 2, work.th_d)
    th_dd = work.th_dd
    res = work.res
    for k in range(6):
        res[k] = theta_dd[k] - th_dd[k]
    _least_squares(J_theta1, Lf, res, qdd)
    return _dynamics_at_pose(work, qd, qdd, bite, tau, hkp)


@runtime_kernel
def forward_kinematics(work, theta, q):
    """Warm-started forward kinematics alone.

    Warm-started forward kinematics alone: ``q (4,)`` holds the warm start and receives the
    pose (left unchanged on failure). Returns ``OK``, ``FK_NOT_CONVERGED``,
    ``PARASITIC_SOLVE_FAILED`` (the iterate left the surfaces' regular solutions) or the status
    of an entry check (``INVALID_INPUT``, ``NON_FINITE_INPUT``).
    """
    if theta.shape[0] != 6 or q.shape[0] != 4:
        return INVALID_INPUT
    for k in range(6):
        if not math.isfinite(theta[k]):
            return NON_FINITE_INPUT
    q_ws = work.q_ws
    for j in range(4):
        if not math.isfinite(q[j]):
            return NON_FINITE_INPUT
        q_ws[j] = q[j]
    P, opts, x6 = work.P, work.opts, work.x6
    max_iter = int(opts[OPT_MAX_ITER])
    iters, worst = fk.forward_kinematics(
        P,
        work.C,
        theta,
        q_ws,
        opts[OPT_STEP_TOL],
        max_iter,
        x6,
        work.R,
        work.E,
        work.A,
        work.Phi_q,
        work.H1,
        work.trig,
        work.r_M,
        work.GS,
        work.SM,
        work.lengths,
        work.res,
        work.J_EE,
        work.J,
        work.G,
        work.Lf,
        work.x,
        work.warm,
    )
    if iters >= max_iter or not worst <= opts[OPT_RESIDUAL_LIMIT]:
        return PARASITIC_SOLVE_FAILED if parasitic_failed(P, x6) else FK_NOT_CONVERGED
    for j in range(4):
        if not math.isfinite(q_ws[j]):
            return PARASITIC_SOLVE_FAILED if parasitic_failed(P, x6) else FK_NOT_CONVERGED
    for j in range(4):
        q[j] = q_ws[j]
    return OK


@runtime_kernel
def task_inverse_dynamics(work, q, qd, qdd, bite, tau, hkp):
    """The checked DeNOC of one task state.

    The checked DeNOC of one task state ``q, qd, qdd (4,)``: minimum-norm torques ``tau (6,)``
    and HKP forces ``hkp (2,)`` (``work`` as in ``inverse_dynamics``). Returns a status.
    """
    if not _pose(work, q, work.th):
        return PARASITIC_SOLVE_FAILED
    return _dynamics_at_pose(work, qd, qdd, bite, tau, hkp)


@runtime_kernel
def _pose(work, q, theta, stop_at_parasitic=True):
    """The end-effector pose and the chains at ``q`` into the workspace, crank angles to ``theta``.

    Returns False where the parasitic solve on second-order surfaces failed (with
    ``stop_at_parasitic``, nothing else is set then; without, the chains get the NaN pose).
    """
    P, x6, R, A = work.P, work.x6, work.R, work.A
    task.ee_pose(P, q, True, x6, R, work.E, A, work.Phi_q, work.H1, work.H2, work.trig, work.warm)
    failed = parasitic_failed(P, x6)
    if failed and stop_at_parasitic:
        return False
    chains.chain_pose(
        work.C,
        x6[:3],
        R,
        A,
        False,
        work.th,
        theta,
        work.ratio,
        work.GS,
        work.r_M,
        work.SM,
        work.q_GS,
        work.J_EE,
        work.J_theta1,
    )
    return not failed


@runtime_kernel
def _rates(work, qd, qdd, order, theta_d):
    """Task and chain rates at the pose in the workspace (``task.ee_rates``, ``chain_rates``)."""
    t_EE, t_EE_dot = work.t_EE, work.t_EE_dot
    task.ee_rates(
        qd,
        qdd,
        order,
        work.E,
        work.Phi_q,
        work.H1,
        work.H2,
        work.x6_d,
        work.x6_dd,
        t_EE,
        t_EE_dot,
        work.E_dot,
        work.Phi_q_dot,
    )
    chains.chain_rates(
        work.C,
        order,
        qd,
        t_EE,
        t_EE_dot,
        work.GS,
        work.r_M,
        work.SM,
        work.q_GS,
        work.J_theta1,
        theta_d,
        work.th_dd,
        work.V_S,
        work.V_M,
        work.A_S,
        work.A_M,
    )


@runtime_kernel
def _dynamics_at_pose(work, qd, qdd, bite, tau, hkp):
    """Rates, checks and DeNOC at the pose in the workspace (``ee_pose``, ``chain_pose``)."""
    _rates(work, qd, qdd, 2, work.th_d)
    status = _check(work)
    if status != OK:
        return status
    _joint_and_ee_terms(work, bite)
    P, opts = work.P, work.opts
    x6, R, J_EE, q_GS, c, W, B = work.x6, work.R, work.J_EE, work.q_GS, work.c, work.W, work.B
    strategy = int(opts[OPT_STRATEGY])
    if opts[OPT_FRICTION] != 0.0:
        fa, tau_dyn, tau_friction = work.fa, work.tau_dyn, work.tau_friction
        Gf, Hf, Cq, fy2 = work.Gf, work.Hf, work.Cq, work.fy2
        dynamics.friction_torques(
            P,
            work.C,
            False,
            x6,
            R,
            work.t_EE,
            J_EE,
            q_GS,
            work.th_d,
            c,
            W,
            work.L_T,
            work.LU,
            work.piv,
            B,
            work.fy,
            work.fu,
            Gf,
            Hf,
            fa,
            work.faw,
            Cq,
            work.Cw,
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
                    work.H22,
                    work.g2,
                    work.C14,
                    work.u14,
                    work.Lh,
                    work.D14,
                    work.M3,
                    work.rhs3,
                )
                < 0
                and opts[OPT_FALLBACK] == 0.0
            ):
                return INFEASIBLE_DISTRIBUTION
        return sanity_status(P, opts[OPT_SANITY_FACTOR], bite, tau, hkp)
    J_theta1 = work.J_theta1
    dynamics.min_norm_torques(J_theta1, work.A, work.Lf, c, W, work.Rr, work.x, tau)
    dynamics.hkp_forces(P, x6, R, J_EE, q_GS, c, tau, W, B, hkp)
    if strategy != distribution.MIN_NORM:
        Q, N2, Lam = work.Q, work.N2, work.Lam
        distribution.null_space(J_theta1, Q, work.A_scratch, work.v6)
        for k in range(6):
            N2[k, 0], N2[k, 1] = Q[k, 4], Q[k, 5]
        distribution.hkp_sensitivity(B, J_EE, q_GS, N2, Lam)
        if (
            not distribution.distribute(
                strategy,
                opts[OPT_LIMIT : OPT_LIMIT + 6],
                opts[OPT_MARGIN],
                work.W_weights,
                tau,
                hkp,
                N2,
                Lam,
                work.z2,
                work.H22,
                work.g2,
                work.C_d,
                work.u12,
                work.Lh,
                work.D_d,
                work.M3,
                work.rhs3,
            )
            and opts[OPT_FALLBACK] == 0.0
        ):
            return INFEASIBLE_DISTRIBUTION
    return sanity_status(P, opts[OPT_SANITY_FACTOR], bite, tau, hkp)


@runtime_kernel
def _joint_and_ee_terms(work, bite):
    """The DeNOC's joint and end-effector terms ``c, W`` at the rates in the workspace."""
    dynamics.joint_and_ee_terms(
        work.P,
        work.C,
        work.R,
        work.t_EE,
        work.t_EE_dot,
        work.GS,
        work.r_M,
        work.SM,
        work.th_dd,
        work.A_S,
        work.A_M,
        bite,
        work.c,
        work.W,
    )


@kernel
def parasitic_failed(P, x6):
    """Whether the parasitic solve on second-order surfaces failed at the pose ``x6`` (NaN Z)."""
    return P[SURFACE] != 0.0 and not math.isfinite(x6[2])


@kernel
def _least_squares(J, Lf, b, out):
    """``out = (J^T J)^-1 J^T b`` with ``Lf`` the Cholesky factor of ``J^T J``."""
    n = J.shape[1]
    for j in range(n):
        s = 0.0
        for k in range(J.shape[0]):
            s += J[k, j] * b[k]
        out[j] = s
    checks.cholesky_solve(Lf, out)


@runtime_kernel
def _check(work):
    """The workspace checks as one status code.

    The workspace checks of ``rapm_pin.kinematics.chain_kinematics`` as one status code, in the
    same order (crank solution, condyles, dead points, universal joints, conditioning), at the
    crank angles ``work.th`` of the pose in the workspace.
    """
    any_chain = checks.chain_flags(
        work.C, work.th, work.ratio, work.GS, work.SM, work.q_GS, work.flags, work.ujs
    )
    if any_chain & checks.NO_CRANK_SOLUTION:
        return NO_CRANK_SOLUTION
    if checks.condyle_flags(work.P, work.x6[:3], work.R, work.condyles):
        return CONDYLE_OUT_OF_RANGE
    if any_chain & checks.DEAD_POINT:
        return DEAD_POINT
    if any_chain & checks.UJOINT_LOCK:
        return UJOINT_LOCK
    G, Lf = work.G, work.Lf
    checks.gram(work.J_theta1, G)
    checks.cholesky(G, Lf)
    # sqrt(spd_cond) < limit
    if not checks.cond_below(G, Lf, work.opts[OPT_COND_LIMIT], work.hi, work.lo, work.w):
        return NEAR_SINGULAR
    return OK


@kernel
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


@runtime_kernel
def forward_dynamics(work, q, qd, tau, bite, qdd, hkp):
    """Task accelerations ``qdd (4,)`` and HKP forces ``hkp (2,)`` under crank torques ``tau``.

    ``J_theta1^T tau = R(q, qd, qdd)`` (Eq. 37) is affine in ``qdd``: ``R = M qdd + b``, with
    ``b = R(q, qd, 0)`` and the columns of the task-space mass matrix ``M`` from ``R`` at probe
    accelerations (the DeNOC of ``dynamics``, no other model). The HKP forces follow from the 6-D
    balance at the solved ``qdd`` with the applied ``tau``. Returns a status of the workspace
    checks at ``q``.
    """
    if not _pose(work, q, work.th):
        return PARASITIC_SOLVE_FAILED
    zero, hi, lo, Rr, M, Lf = work.zero, work.hi, work.lo, work.Rr, work.M, work.Lf
    J_theta1 = work.J_theta1
    for j in range(4):
        zero[j] = 0.0
    _generalised_forces(work, qd, zero, bite, hi)
    for j in range(4):
        for i in range(4):
            lo[i] = PROBE if i == j else 0.0
        _generalised_forces(work, qd, lo, bite, Rr)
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
    _generalised_forces(work, qd, qdd, bite, Rr)
    dynamics.hkp_forces(
        work.P, work.x6, work.R, work.J_EE, work.q_GS, work.c, tau, work.W, work.B, hkp
    )
    return _check(work)


@runtime_kernel
def _generalised_forces(work, qd, qdd, bite, out):
    """``R(q, qd, qdd)`` of Eq. (37) into ``out (4,)`` at the pose in the workspace."""
    _rates(work, qd, qdd, 2, work.th_d)
    _joint_and_ee_terms(work, bite)
    dynamics.task_forces(work.J_theta1, work.A, work.c, work.W, out)


@runtime_kernel
def crank_state(work, q, qd, theta, theta_d):
    """Crank angles and rates at a task state.

    Crank angles and rates ``(6,)`` at the task state ``q, qd``; returns the largest loop
    residual ``| |S_iM_i| - L_i |`` (m) of the closed-form solution (NaN off the workspace).
    """
    _pose(work, q, theta, False)  # a failed parasitic solve: NaN angles, a NaN residual
    _rates(work, qd, qd, 1, theta_d)
    SM, C = work.SM, work.C
    worst = 0.0
    for k in range(6):
        d = abs(math.sqrt(SM[k, 0] ** 2 + SM[k, 1] ** 2 + SM[k, 2] ** 2) - C[k, L])
        worst = d if not d <= worst else worst
    return worst
