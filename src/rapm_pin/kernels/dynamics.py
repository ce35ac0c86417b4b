"""DeNOC kernels for one sample: Eqs. (27)-(38), HKP forces, 6RSS torques.

DeNOC kernels for one sample: the body-by-body projection of Eqs. (27)-(37), the minimum-norm
torques of Eq. (38) and the HKP forces, and the 6RSS counterpart's torques.

Every kernel writes into the arrays it is given and allocates nothing.
"""

from __future__ import annotations

import math

from ..friction import (
    min_norm_normal_forces_into,
    motor_friction_torque,
    slip_direction,
    torques_at,
)
from .checks import cholesky_solve
from .jit import kernel
from .layout import (
    B_VISC,
    BITE_POINT,
    C_COUL,
    COUPLER_COM,
    COUPLER_IT,
    COUPLER_MASS,
    CRANK_IZZ,
    CRANK_MCX,
    CRANK_MCY,
    EE_INERTIA,
    EE_MASS,
    GRAVITY,
    MU,
    NORMAL,
    SURFACE,
    T_LEFT,
    T_RIGHT,
    V_SLIP,
    W_COUL,
    Z_C,
)
from .layout import L as L_COL
from .task import surface_terms


@kernel
def coupler_wrench(P, C, k, SM, A_S, A_M):
    """``M t_dot + W M t - w^G`` of coupler ``k``: moment about its mass centre and force (Eq. 14).

    The mass centre ``E = S + d X_N`` (``lam = d / L``, 1/2 for a uniform rod) accelerates at
    ``(1 - lam) A_S + lam A_M``. ``omega_dot = S_iM_i x (A_M - A_S) / L^2`` is perpendicular to
    the rod, so for the inertia ``I (E - x x^T)`` about ``E`` the moment is ``I omega_dot`` and
    the gyroscopic term vanishes. Returns the six components ``(n_c, F_c)``.
    """
    L2 = C[k, L_COL] ** 2
    e0, e1, e2 = A_M[k, 0] - A_S[k, 0], A_M[k, 1] - A_S[k, 1], A_M[k, 2] - A_S[k, 2]
    s0, s1, s2 = SM[k, 0], SM[k, 1], SM[k, 2]
    It, mc = C[k, COUPLER_IT], C[k, COUPLER_MASS]
    lam = C[k, COUPLER_COM]
    lam_S = 1.0 - lam
    return (
        It * (s1 * e2 - s2 * e1) / L2,
        It * (s2 * e0 - s0 * e2) / L2,
        It * (s0 * e1 - s1 * e0) / L2,
        mc * (lam_S * A_S[k, 0] + lam * A_M[k, 0] - P[GRAVITY]),
        mc * (lam_S * A_S[k, 1] + lam * A_M[k, 1] - P[GRAVITY + 1]),
        mc * (lam_S * A_S[k, 2] + lam * A_M[k, 2] - P[GRAVITY + 2]),
    )


@kernel
def joint_and_ee_terms(P, C, R, t_EE, t_EE_dot, GS, r_M, SM, theta_dd, A_S, A_M, bite, c, W):
    """The joint-space and end-effector terms of the DeNOC projection.

    ``T^T (M t_dot + W M t - w^W)`` split along ``t = T_h T_d theta_d`` (Eqs. 21-23):
    ``c (6,)`` carried by each chain's own rate (crank, and coupler through ``D_EE M_1GS``) and
    ``W (6,)`` the wrench reaching the end effector about ``O_M`` (its own, gravity and bite
    included, and the couplers' through ``C_EE``).

    The coupler's wrench ``(n, F)`` about its mass centre ``S + lam S_iM_i`` splits into the
    forces ``lam F + x`` at ``M_i`` and ``(1 - lam) F - x`` at ``S_i``, ``x = n x S_iM_i / L^2``.
    A crank turns about its fixed shaft, so only ``Z_C . (I_G Z_C) theta_dd`` (its gyroscopic
    moment is normal to the shaft) and the gravity moment of its mass centre ``c`` enter:
    ``-m Z_C . (c x g) = -(m / r_c) (c_x g . (Z_C x GS) - c_y g . GS)``.
    """
    gx, gy, gz = P[GRAVITY], P[GRAVITY + 1], P[GRAVITY + 2]
    Wm0 = Wm1 = Wm2 = Wf0 = Wf1 = Wf2 = 0.0
    for k in range(6):
        L2 = C[k, L_COL] ** 2
        s0, s1, s2 = SM[k, 0], SM[k, 1], SM[k, 2]
        n0, n1, n2, F0, F1, F2 = coupler_wrench(P, C, k, SM, A_S, A_M)
        x0, x1, x2 = (n1 * s2 - n2 * s1) / L2, (n2 * s0 - n0 * s2) / L2, (n0 * s1 - n1 * s0) / L2
        lam = C[k, COUPLER_COM]
        lam_S = 1.0 - lam
        gM0, gM1, gM2 = x0 + lam * F0, x1 + lam * F1, x2 + lam * F2  # C_EE^T w_c = A_EE^T g_M
        gS0, gS1, gS2 = lam_S * F0 - x0, lam_S * F1 - x1, lam_S * F2 - x2  # D_EE^T w_c, M_2GS^T
        z0, z1, z2 = C[k, Z_C], C[k, Z_C + 1], C[k, Z_C + 2]
        zg0 = z1 * GS[k, 2] - z2 * GS[k, 1]
        zg1 = z2 * GS[k, 0] - z0 * GS[k, 2]
        zg2 = z0 * GS[k, 1] - z1 * GS[k, 0]
        c[k] = C[k, CRANK_IZZ] * theta_dd[k] + gS0 * zg0 + gS1 * zg1 + gS2 * zg2
        c[k] -= C[k, CRANK_MCX] * (gx * zg0 + gy * zg1 + gz * zg2) - C[k, CRANK_MCY] * (
            gx * GS[k, 0] + gy * GS[k, 1] + gz * GS[k, 2]
        )
        r0, r1, r2 = r_M[k, 0], r_M[k, 1], r_M[k, 2]
        Wm0 += r1 * gM2 - r2 * gM1
        Wm1 += r2 * gM0 - r0 * gM2
        Wm2 += r0 * gM1 - r1 * gM0
        Wf0 += gM0
        Wf1 += gM1
        Wf2 += gM2
    # end effector: I = R I_com R^T, moment I w_dot + w x I w - r_b x f, force m (a - g) - f
    w0, w1, w2 = t_EE[0], t_EE[1], t_EE[2]
    a0, a1, a2 = t_EE_dot[0], t_EE_dot[1], t_EE_dot[2]
    # body-frame vectors: R^T w, R^T w_dot
    bw0 = R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2
    bw1 = R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2
    bw2 = R[0, 2] * w0 + R[1, 2] * w1 + R[2, 2] * w2
    ba0 = R[0, 0] * a0 + R[1, 0] * a1 + R[2, 0] * a2
    ba1 = R[0, 1] * a0 + R[1, 1] * a1 + R[2, 1] * a2
    ba2 = R[0, 2] * a0 + R[1, 2] * a1 + R[2, 2] * a2
    o = EE_INERTIA
    hw0 = P[o] * bw0 + P[o + 1] * bw1 + P[o + 2] * bw2
    hw1 = P[o + 3] * bw0 + P[o + 4] * bw1 + P[o + 5] * bw2
    hw2 = P[o + 6] * bw0 + P[o + 7] * bw1 + P[o + 8] * bw2
    ha0 = P[o] * ba0 + P[o + 1] * ba1 + P[o + 2] * ba2
    ha1 = P[o + 3] * ba0 + P[o + 4] * ba1 + P[o + 5] * ba2
    ha2 = P[o + 6] * ba0 + P[o + 7] * ba1 + P[o + 8] * ba2
    Iw0 = R[0, 0] * hw0 + R[0, 1] * hw1 + R[0, 2] * hw2
    Iw1 = R[1, 0] * hw0 + R[1, 1] * hw1 + R[1, 2] * hw2
    Iw2 = R[2, 0] * hw0 + R[2, 1] * hw1 + R[2, 2] * hw2
    Ia0 = R[0, 0] * ha0 + R[0, 1] * ha1 + R[0, 2] * ha2
    Ia1 = R[1, 0] * ha0 + R[1, 1] * ha1 + R[1, 2] * ha2
    Ia2 = R[2, 0] * ha0 + R[2, 1] * ha1 + R[2, 2] * ha2
    b = BITE_POINT
    rb0 = R[0, 0] * P[b] + R[0, 1] * P[b + 1] + R[0, 2] * P[b + 2]
    rb1 = R[1, 0] * P[b] + R[1, 1] * P[b + 1] + R[1, 2] * P[b + 2]
    rb2 = R[2, 0] * P[b] + R[2, 1] * P[b + 1] + R[2, 2] * P[b + 2]
    f0, f1, f2 = bite[0], bite[1], bite[2]
    W[0] = Ia0 + (w1 * Iw2 - w2 * Iw1) - (rb1 * f2 - rb2 * f1) + Wm0
    W[1] = Ia1 + (w2 * Iw0 - w0 * Iw2) - (rb2 * f0 - rb0 * f2) + Wm1
    W[2] = Ia2 + (w0 * Iw1 - w1 * Iw0) - (rb0 * f1 - rb1 * f0) + Wm2
    m = P[EE_MASS]
    W[3] = m * (t_EE_dot[3] - gx) - f0 + Wf0
    W[4] = m * (t_EE_dot[4] - gy) - f1 + Wf1
    W[5] = m * (t_EE_dot[5] - gz) - f2 + Wf2


@kernel
def contact_normal(P, s, x, y):
    """Unit normal ``(-f_x, -f_y, 1)/|.|`` of surface ``s`` at the condyle centre ``(x, y)``."""
    _, fx, fy = surface_terms(P, s, x, y)
    inv = 1.0 / math.sqrt(1.0 + fx * fx + fy * fy)
    return -fx * inv, -fy * inv, inv


@kernel
def hkp_wrench_basis(P, p, R, B):
    """Wrench of a unit normal force at each condyle.

    ``B (6, 2)``: wrench on the end effector (about ``O_M``) of a unit normal force at each
    condyle, ``[r x n; n]``; ``n`` is the plane's normal, or on second-order surfaces
    (issue 26) the normal at the condyle centre ``p + r`` (``p = O_M``, ``p[:3]`` used).
    """
    n0, n1, n2 = P[NORMAL], P[NORMAL + 1], P[NORMAL + 2]
    for s in range(2):
        o = T_LEFT if s == 0 else T_RIGHT
        r0 = R[0, 0] * P[o] + R[0, 1] * P[o + 1] + R[0, 2] * P[o + 2]
        r1 = R[1, 0] * P[o] + R[1, 1] * P[o + 1] + R[1, 2] * P[o + 2]
        r2 = R[2, 0] * P[o] + R[2, 1] * P[o + 1] + R[2, 2] * P[o + 2]
        if P[SURFACE] != 0.0:
            n0, n1, n2 = contact_normal(P, s, p[0] + r0, p[1] + r1)
        B[0, s], B[1, s], B[2, s] = r1 * n2 - r2 * n1, r2 * n0 - r0 * n2, r0 * n1 - r1 * n0
        B[3, s], B[4, s], B[5, s] = n0, n1, n2


@kernel
def task_forces(J_theta1, A, c, W, R_rhs):
    """Eq. (37): the generalised forces ``R`` that the torques balance.

    Eq. (37): ``R = J_theta1^T c + A^T W (n,)`` into ``R_rhs``, the generalised forces that the
    torques balance (``J_theta1^T tau = R``).
    """
    n = A.shape[1]
    for j in range(n):
        s = 0.0
        for k in range(6):
            s += J_theta1[k, j] * c[k] + A[k, j] * W[k]
        R_rhs[j] = s


@kernel
def min_norm_torques(J_theta1, A, gram_chol, c, W, R_rhs, x, tau):
    """Eq. (38): the minimum-norm torques.

    Eq. (38): ``R`` of ``task_forces`` into ``R_rhs (n,)`` and the minimum-norm
    ``tau = (J_theta1^T)^+ R = J_theta1 (J_theta1^T J_theta1)^-1 R`` into ``tau (6,)``
    (``gram_chol`` is the Cholesky factor of ``J_theta1^T J_theta1``, ``x (n,)`` scratch).
    """
    n = A.shape[1]
    task_forces(J_theta1, A, c, W, R_rhs)
    for j in range(n):
        x[j] = R_rhs[j]
    cholesky_solve(gram_chol, x)
    for k in range(6):
        s = 0.0
        for j in range(n):
            s += J_theta1[k, j] * x[j]
        tau[k] = s


@kernel
def hkp_forces(P, p, R, J_EE, q_GS, c, tau, W, B, lam):
    """HKP normal forces from the 6-D balance of the end effector.

    HKP normal forces ``lam (2,)`` from the 6-D balance of the end effector,
    ``W_hkp lam = W - J_EE^T diag(1/q_GS) (tau - c)``, in the least-squares sense (``B (6, 2)``
    scratch for ``W_hkp``).
    """
    hkp_wrench_basis(P, p, R, B)
    a00 = a01 = a11 = b0 = b1 = 0.0
    for i in range(6):
        rhs = W[i]
        for k in range(6):
            rhs -= J_EE[k, i] * (tau[k] - c[k]) / q_GS[k]
        a00 += B[i, 0] * B[i, 0]
        a01 += B[i, 0] * B[i, 1]
        a11 += B[i, 1] * B[i, 1]
        b0 += B[i, 0] * rhs
        b1 += B[i, 1] * rhs
    det = a00 * a11 - a01 * a01
    lam[0] = (a11 * b0 - a01 * b1) / det
    lam[1] = (a00 * b1 - a01 * b0) / det


@kernel
def lu_factor_transpose(M, LU, piv):
    """Factor ``M^T`` by Gaussian elimination with partial pivoting, for ``lu_solve_factored``.

    ``LU (n, n)`` receives ``U`` on and above the diagonal and, below it, the multiplier of
    each row at its elimination step; ``piv (n,)`` the pivot row of each step (as floats).
    Rows are swapped in the columns not yet eliminated only, so that the solve replays the
    elimination's operations on the right-hand side in their order (the same rounding as
    eliminating with it).
    """
    n = M.shape[0]
    for i in range(n):
        for j in range(n):
            LU[i, j] = M[j, i]
    for j in range(n):
        p = j
        for i in range(j + 1, n):
            if abs(LU[i, j]) > abs(LU[p, j]):
                p = i
        piv[j] = p
        if p != j:
            for k in range(j, n):
                LU[j, k], LU[p, k] = LU[p, k], LU[j, k]
        for i in range(j + 1, n):
            f = LU[i, j] / LU[j, j]
            for k in range(j + 1, n):
                LU[i, k] -= f * LU[j, k]
            LU[i, j] = f


@kernel
def lu_solve_factored(LU, piv, b):
    """Solve ``M^T x = b`` in place (``b (n,)``) with the factors of ``lu_factor_transpose``."""
    n = LU.shape[0]
    for j in range(n):
        p = int(piv[j])
        if p != j:
            b[j], b[p] = b[p], b[j]
        for i in range(j + 1, n):
            b[i] -= LU[i, j] * b[j]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= LU[i, k] * b[k]
        b[i] = s / LU[i, i]


@kernel
def lu_solve_transpose(M, b, LU, piv):
    """Solve ``M^T x = b`` in place by Gaussian elimination with partial pivoting.

    Solve ``M^T x = b`` in place (``b (n,)``): ``lu_factor_transpose`` then
    ``lu_solve_factored`` (``LU (n, n)``, ``piv (n,)`` scratch, left holding the factors).
    """
    lu_factor_transpose(M, LU, piv)
    lu_solve_factored(LU, piv, b)


@kernel
def counterpart_torques(J_EE, q_GS, c, W, LU, piv, tau):
    """6RSS: ``tau = c + K^T W = c + diag(q_GS) J_EE^-T W`` (Eq. 20) into ``tau (6,)``.

    ``LU, piv`` are left holding the factors of ``J_EE^T`` (``lu_factor_transpose``).
    """
    for i in range(6):
        tau[i] = W[i]
    lu_solve_transpose(J_EE, tau, LU, piv)
    for i in range(6):
        tau[i] = c[i] + q_GS[i] * tau[i]


# ---------------------------------------------------------------------------------------
# Friction (issue 16): the 2-D family tau_dyn = a + sum_k (g_k N_k + mu |N_k| h_k)
# ---------------------------------------------------------------------------------------
@kernel
def condyle_slip(P, R, t_EE, k, v, u):
    """Velocity ``v[:3]`` and slip direction ``u (3,)`` of condyle ``k`` (0 left, 1 right).

    ``v_k = v + omega x r_k`` (``t_EE = [omega; v]``, ``r_k = R T_k``) and ``u_k = v_k /
    sqrt(|v_k|^2 + v_s^2)`` (``friction.slip_direction``). Returns ``r_k`` (3 floats).
    """
    o = T_LEFT if k == 0 else T_RIGHT
    r0 = R[0, 0] * P[o] + R[0, 1] * P[o + 1] + R[0, 2] * P[o + 2]
    r1 = R[1, 0] * P[o] + R[1, 1] * P[o + 1] + R[1, 2] * P[o + 2]
    r2 = R[2, 0] * P[o] + R[2, 1] * P[o + 1] + R[2, 2] * P[o + 2]
    w0, w1, w2 = t_EE[0], t_EE[1], t_EE[2]
    v[0] = t_EE[3] + w1 * r2 - w2 * r1
    v[1] = t_EE[4] + w2 * r0 - w0 * r2
    v[2] = t_EE[5] + w0 * r1 - w1 * r0
    slip_direction(v[:3], P[V_SLIP], u)
    return r0, r1, r2


@kernel
def friction_basis(P, p, R, t_EE, q_GS, B, LU, piv, y, u, G, H):
    """Torques per unit normal force ``G (6, 2)`` and per unit friction magnitude ``H (6, 2)``.

    With ``K^T = diag(q_GS) J_EE^-T``: ``g_k = -K^T B_k`` (``B_k = [r_k x n; n]``, the wrench of a
    unit normal force, ``hkp_wrench_basis``) and ``h_k = K^T [r_k x u_k; u_k]``, where
    ``u_k = v_k / sqrt(|v_k|^2 + v_s^2)`` and ``v_k = v + omega x r_k`` is the velocity of the
    condyle point (``t_EE = [omega; v]``): the tangential force ``T_k = -mu |N_k| u_k`` has the
    wrench ``-mu |N_k| [r_k x u_k; u_k]``, which the chains must make up. ``H = 0`` without HKP
    friction. ``LU, piv``: the factors of ``J_EE^T`` (``lu_factor_transpose``, once for the
    four solves). Scratch: ``B (6, 2)``, ``y (6,)``, ``u (3,)``.
    """
    hkp_wrench_basis(P, p, R, B)
    mu = P[MU]
    for s in range(2):
        for i in range(6):
            y[i] = -B[i, s]
        lu_solve_factored(LU, piv, y)
        for i in range(6):
            G[i, s] = q_GS[i] * y[i]
        if mu == 0.0:
            for i in range(6):
                H[i, s] = 0.0
            continue
        r0, r1, r2 = condyle_slip(P, R, t_EE, s, y, u)
        y[0], y[1], y[2] = r1 * u[2] - r2 * u[1], r2 * u[0] - r0 * u[2], r0 * u[1] - r1 * u[0]
        y[3], y[4], y[5] = u[0], u[1], u[2]
        lu_solve_factored(LU, piv, y)
        for i in range(6):
            H[i, s] = q_GS[i] * y[i]


@kernel
def motor_friction(C, theta_d, tau_friction):
    """Motor friction ``b_i theta_d_i + c_i tanh(theta_d_i / w_i)`` of every chain (N*m)."""
    motor_friction_torque(theta_d, C[:, B_VISC], C[:, C_COUL], C[:, W_COUL], tau_friction)


@kernel
def friction_torques(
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
):
    """Torques with friction of one sample (issue 16); returns the winning sign quadrant.

    ``a = c + K^T W (6,)`` (the 6RSS torques on the same 6-D motion, ``counterpart_torques``);
    the RAPM picks the normal forces ``lam (2,)`` of least ``||L_T tau_dyn||`` over the 2-D
    family ``tau_dyn = a + sum_k (g_k N_k + mu |N_k| h_k)`` (``G, H (6, 2)``, written) by the
    exact quadrant search (``friction.min_norm_normal_forces``); the 6RSS has ``tau_dyn = a``
    (``lam = 0``, quadrant -1). Motors deliver ``tau = tau_dyn + tau_friction``. Scratch:
    ``LU (6, 6)``, ``piv (6,)`` (left holding the factors of ``J_EE^T``), ``B, Cq, Cw (6, 2)``,
    ``y, aw (6,)``, ``u (3,)``, ``y2 (2,)``.
    """
    counterpart_torques(J_EE, q_GS, c, W, LU, piv, a)
    quadrant = -1
    if counterpart:
        for i in range(6):
            tau_dyn[i] = a[i]
        lam[0] = lam[1] = 0.0
    else:
        friction_basis(P, p, R, t_EE, q_GS, B, LU, piv, y, u, G, H)
        quadrant = min_norm_normal_forces_into(a, G, H, P[MU], L_T, lam, aw, Cq, Cw, y2)
        torques_at(a, G, H, P[MU], lam, tau_dyn)
    motor_friction(C, theta_d, tau_friction)
    for i in range(6):
        tau[i] = tau_dyn[i] + tau_friction[i]
    return quadrant
