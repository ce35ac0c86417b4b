"""One compiled call for a controller: crank angles, rates and accelerations in, the six torques
and both HKP forces out, with every check, writing into preallocated arrays (never raising).

The call is the same kernels as the batch path: warm-started forward kinematics (``fk``), the
task rates from ``theta_d = J_theta1 qd`` and ``theta_dd = J_theta1 qdd + J_theta1_dot qd``
(Eq. 25 and its derivative, least squares through the Cholesky factor of ``J_theta1^T J_theta1``;
the velocity-product term is ``chains.chain_kinematics``'s ``theta_dd`` at ``qdd = 0``), the
workspace checks (``checks``) and the DeNOC (``dynamics``).
"""

from __future__ import annotations

import math

from numba import njit

from . import chains, checks, dynamics, fk, task
from .params import CRANK_RADIUS_MAX, WEIGHT

# status codes (documented in rapm_pin.online.Status)
OK = 0
NO_CRANK_SOLUTION = 1
CONDYLE_OUT_OF_RANGE = 2
DEAD_POINT = 3
UJOINT_LOCK = 4
NEAR_SINGULAR = 5
FK_NOT_CONVERGED = 6
BEYOND_SANITY_BOUND = 7

# options vector
OPT_STEP_TOL, OPT_MAX_ITER, OPT_RESIDUAL_LIMIT, OPT_COND_LIMIT, OPT_SANITY_FACTOR = 0, 1, 2, 3, 4
N_OPT = 5


@njit(cache=True, error_model="numpy")
def _vec(ws, o, n):
    return ws[o:o + n], o + n


@njit(cache=True, error_model="numpy")
def _mat(ws, o, r, c):
    return ws[o:o + r * c].reshape((r, c)), o + r * c


@njit(cache=True, error_model="numpy")
def _views(ws):
    """The intermediates of one call as views of the workspace ``ws``."""
    o = 0
    x6, o = _vec(ws, o, 6)
    x6_d, o = _vec(ws, o, 6)
    x6_dd, o = _vec(ws, o, 6)
    t_EE, o = _vec(ws, o, 6)
    t_EE_dot, o = _vec(ws, o, 6)
    R, o = _mat(ws, o, 3, 3)
    E, o = _mat(ws, o, 3, 3)
    E_dot, o = _mat(ws, o, 3, 3)
    A, o = _mat(ws, o, 6, 4)
    Phi_q, o = _mat(ws, o, 6, 4)
    Phi_q_dot, o = _mat(ws, o, 6, 4)
    H1, o = _mat(ws, o, 4, 4)
    H2, o = _mat(ws, o, 4, 4)
    th, o = _vec(ws, o, 6)
    ratio, o = _vec(ws, o, 6)
    q_GS, o = _vec(ws, o, 6)
    th_d, o = _vec(ws, o, 6)
    th_dd, o = _vec(ws, o, 6)
    GS, o = _mat(ws, o, 6, 3)
    r_M, o = _mat(ws, o, 6, 3)
    SM, o = _mat(ws, o, 6, 3)
    V_S, o = _mat(ws, o, 6, 3)
    V_M, o = _mat(ws, o, 6, 3)
    A_S, o = _mat(ws, o, 6, 3)
    A_M, o = _mat(ws, o, 6, 3)
    J_EE, o = _mat(ws, o, 6, 6)
    J_theta1, o = _mat(ws, o, 6, 4)
    G, o = _mat(ws, o, 4, 4)
    Lf, o = _mat(ws, o, 4, 4)
    hi, o = _vec(ws, o, 4)
    lo, o = _vec(ws, o, 4)
    w, o = _vec(ws, o, 4)
    ujs, o = _vec(ws, o, 6)
    condyles, o = _mat(ws, o, 2, 3)
    lengths, o = _vec(ws, o, 6)
    res, o = _vec(ws, o, 6)
    J, o = _mat(ws, o, 6, 4)
    q_ws, o = _vec(ws, o, 4)
    x, o = _vec(ws, o, 4)
    c, o = _vec(ws, o, 6)
    W, o = _vec(ws, o, 6)
    Rr, o = _vec(ws, o, 4)
    B, o = _mat(ws, o, 6, 2)
    zero, o = _vec(ws, o, 4)
    return (x6, x6_d, x6_dd, t_EE, t_EE_dot, R, E, E_dot, A, Phi_q, Phi_q_dot, H1, H2, th,
            ratio, q_GS, th_d, th_dd, GS, r_M, SM, V_S, V_M, A_S, A_M, J_EE, J_theta1, G,
            Lf, hi, lo, w, ujs, condyles, lengths, res, J, q_ws, x, c, W, Rr, B, zero)


#: floats of the workspace of ``inverse_dynamics``
WORK_SIZE = 700


@njit(cache=True, error_model="numpy")
def inverse_dynamics(P, C, opts, ws, flags, theta, theta_d, theta_dd, bite, state, tau, hkp):
    """Minimum-norm torques ``tau (6,)`` and HKP forces ``hkp (2,)`` for one joint-space state.

    ``state (3, 4)``: row 0 holds the warm start of the forward kinematics on entry and ``q`` on
    return (left unchanged when the forward kinematics fails); rows 1-2 receive ``qd, qdd``.
    ``ws (WORK_SIZE,)`` and ``flags (6,)`` (int64) are the preallocated workspace.
    Returns a status code (``OK`` = 0; see ``rapm_pin.online.Status``)."""
    (x6, x6_d, x6_dd, t_EE, t_EE_dot, R, E, E_dot, A, Phi_q, Phi_q_dot, H1, H2, th, ratio, q_GS,
     th_d, th_dd, GS, r_M, SM, V_S, V_M, A_S, A_M, J_EE, J_theta1, G, Lf, hi, lo, w, ujs,
     condyles, lengths, res, J, q_ws, x, c, W, Rr, B, zero) = _views(ws)
    qd = state[1]
    qdd = state[2]

    # forward kinematics, warm-started from the last pose
    for j in range(4):
        q_ws[j] = state[0, j]
        zero[j] = 0.0
    max_iter = int(opts[OPT_MAX_ITER])
    iters, worst = fk.forward_kinematics(P, C, theta, q_ws, opts[OPT_STEP_TOL], max_iter, x6, R, E, A,
                                         Phi_q, H1, H2, r_M, GS, SM, lengths, res, J_EE, J, G, Lf, x)
    if iters >= max_iter or not worst <= opts[OPT_RESIDUAL_LIMIT]:
        return FK_NOT_CONVERGED
    for j in range(4):
        state[0, j] = q_ws[j]

    # task rates: qd = J_theta1^+ theta_d, qdd = J_theta1^+ (theta_dd - J_theta1_dot qd)
    task.ee_motion(P, q_ws, zero, zero, 0, x6, R, E, A, Phi_q, x6_d, x6_dd, t_EE, t_EE_dot, E_dot,
                   Phi_q_dot, H1, H2)
    chains.chain_kinematics(C, x6[:3], R, A, zero, t_EE, t_EE_dot, 0, False, th, th, ratio, GS, r_M,
                            SM, q_GS, J_EE, J_theta1, th_d, th_dd, V_S, V_M, A_S, A_M)
    checks.gram(J_theta1, G)
    checks.cholesky(G, Lf)
    _least_squares(J_theta1, Lf, theta_d, qd)
    task.ee_motion(P, q_ws, qd, zero, 2, x6, R, E, A, Phi_q, x6_d, x6_dd, t_EE, t_EE_dot, E_dot,
                   Phi_q_dot, H1, H2)
    chains.chain_kinematics(C, x6[:3], R, A, qd, t_EE, t_EE_dot, 2, False, th, th, ratio, GS, r_M,
                            SM, q_GS, J_EE, J_theta1, th_d, th_dd, V_S, V_M, A_S, A_M)
    for k in range(6):
        res[k] = theta_dd[k] - th_dd[k]
    _least_squares(J_theta1, Lf, res, qdd)

    return task_inverse_dynamics(P, C, opts, ws, flags, state[0], qd, qdd, bite, tau, hkp)


@njit(cache=True, error_model="numpy")
def forward_kinematics(P, C, opts, ws, theta, q):
    """Warm-started forward kinematics alone: ``q (4,)`` holds the warm start and receives the
    pose (left unchanged on failure). Returns ``OK`` or ``FK_NOT_CONVERGED``."""
    (x6, x6_d, x6_dd, t_EE, t_EE_dot, R, E, E_dot, A, Phi_q, Phi_q_dot, H1, H2, th, ratio, q_GS,
     th_d, th_dd, GS, r_M, SM, V_S, V_M, A_S, A_M, J_EE, J_theta1, G, Lf, hi, lo, w, ujs,
     condyles, lengths, res, J, q_ws, x, c, W, Rr, B, zero) = _views(ws)
    for j in range(4):
        q_ws[j] = q[j]
    max_iter = int(opts[OPT_MAX_ITER])
    iters, worst = fk.forward_kinematics(P, C, theta, q_ws, opts[OPT_STEP_TOL], max_iter, x6, R, E,
                                         A, Phi_q, H1, H2, r_M, GS, SM, lengths, res, J_EE, J, G, Lf,
                                         x)
    if iters >= max_iter or not worst <= opts[OPT_RESIDUAL_LIMIT]:
        return FK_NOT_CONVERGED
    for j in range(4):
        q[j] = q_ws[j]
    return OK


@njit(cache=True, error_model="numpy")
def task_inverse_dynamics(P, C, opts, ws, flags, q, qd, qdd, bite, tau, hkp):
    """The checked DeNOC of one task state ``q, qd, qdd (4,)``: minimum-norm torques ``tau (6,)``
    and HKP forces ``hkp (2,)`` (``ws``/``flags`` as in ``inverse_dynamics``). Returns a status."""
    (x6, x6_d, x6_dd, t_EE, t_EE_dot, R, E, E_dot, A, Phi_q, Phi_q_dot, H1, H2, th, ratio, q_GS,
     th_d, th_dd, GS, r_M, SM, V_S, V_M, A_S, A_M, J_EE, J_theta1, G, Lf, hi, lo, w, ujs,
     condyles, lengths, res, J, q_ws, x, c, W, Rr, B, zero) = _views(ws)
    task.ee_motion(P, q, qd, qdd, 2, x6, R, E, A, Phi_q, x6_d, x6_dd, t_EE, t_EE_dot, E_dot,
                   Phi_q_dot, H1, H2)
    chains.chain_kinematics(C, x6[:3], R, A, qd, t_EE, t_EE_dot, 2, False, th, th, ratio, GS, r_M,
                            SM, q_GS, J_EE, J_theta1, th_d, th_dd, V_S, V_M, A_S, A_M)
    status = _check(P, C, opts, flags, th, ratio, GS, SM, q_GS, x6, R, condyles, ujs, J_theta1, G,
                    Lf, hi, lo, w)
    if status != OK:
        return status
    dynamics.joint_and_ee_terms(P, C, R, t_EE, t_EE_dot, GS, r_M, SM, th_dd, A_S, A_M, bite, c, W)
    dynamics.min_norm_torques(J_theta1, A, Lf, c, W, Rr, x, tau)
    dynamics.hkp_forces(P, R, J_EE, q_GS, c, tau, W, B, hkp)
    return sanity_status(P, opts[OPT_SANITY_FACTOR], bite, tau, hkp)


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
def _check(P, C, opts, flags, theta, ratio, GS, SM, q_GS, x6, R, condyles, ujs, J_theta1, G, Lf,
           hi, lo, w):
    """The workspace checks of ``rapm_pin.kinematics.chain_kinematics`` as one status code, in the
    same order (crank solution, condyles, dead points, universal joints, conditioning)."""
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
    if not math.sqrt(checks.spd_cond(G, Lf, hi, lo, w)) < opts[OPT_COND_LIMIT]:
        return NEAR_SINGULAR
    return OK


@njit(cache=True, error_model="numpy")
def sanity_status(P, factor, bite, tau, hkp):
    """``BEYOND_SANITY_BOUND`` when a torque or HKP force exceeds ``factor`` times the static
    scale of ``rapm_pin.sanity`` (``F_s = m_total |g| + |f|``, ``tau_s = F_s max |G_iS_i|``);
    also for a non-finite result."""
    F_s = P[WEIGHT] + math.sqrt(bite[0] ** 2 + bite[1] ** 2 + bite[2] ** 2)
    tau_s = F_s * P[CRANK_RADIUS_MAX]
    for k in range(6):
        if not abs(tau[k]) <= factor * tau_s:
            return BEYOND_SANITY_BOUND
    for k in range(2):
        if not abs(hkp[k]) <= factor * F_s:
            return BEYOND_SANITY_BOUND
    return OK
