"""Chain kernels for one sample: closed-form crank inverse kinematics and Eqs. (9)-(25).

Chain kernels for one sample: closed-form crank inverse kinematics on the home branch and the
chain quantities of Eqs. (9)-(25) (paper names). Vectors are rows of ``(6, 3)`` arrays, one per
chain; every kernel writes into the arrays it is given and allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel, runtime_kernel
from .layout import BRANCH, M_LOCAL, RC, U_MAP, X_C, Y_C, Z_C, G, L
from .task import parasitic, rotation

TWO_PI = 2.0 * math.pi


@kernel
def wrap(x):
    """``x`` wrapped to ``[-pi, pi]``."""
    return x - TWO_PI * np.rint(x / TWO_PI)


@kernel
def attachment_vectors(C, R, r_M):
    """``r_M (6, 3)``: ``O_M M_i`` in ``{S}`` for the end-effector orientation ``R``."""
    for k in range(6):
        for i in range(3):
            r_M[k, i] = (
                R[i, 0] * C[k, M_LOCAL] + R[i, 1] * C[k, M_LOCAL + 1] + R[i, 2] * C[k, M_LOCAL + 2]
            )


@kernel
def crank_equation(C, k, p, r_M):
    """The crank equation ``a cos(theta) + b sin(theta) = c`` of chain ``k``.

    ``a cos(theta) + b sin(theta) = c`` of chain ``k``: returns ``phi = atan2(b, a)``,
    ``delta = acos(c / rho)`` (NaN where there is no real solution) and ``c / rho``.
    """
    d0 = p[0] + r_M[k, 0] - C[k, G]
    d1 = p[1] + r_M[k, 1] - C[k, G + 1]
    d2 = p[2] + r_M[k, 2] - C[k, G + 2]
    a = d0 * C[k, X_C] + d1 * C[k, X_C + 1] + d2 * C[k, X_C + 2]
    b = d0 * C[k, Y_C] + d1 * C[k, Y_C + 1] + d2 * C[k, Y_C + 2]
    rc, Lk = C[k, RC], C[k, L]
    c = (d0 * d0 + d1 * d1 + d2 * d2 + rc * rc - Lk * Lk) / (2 * rc)
    ratio = c / math.hypot(a, b)
    delta = math.acos(ratio) if abs(ratio) <= 1.0 else np.nan
    return math.atan2(b, a), delta, ratio


@kernel
def crank_vector(C, k, theta, GS):
    """``G_i S_i`` of chain ``k`` at crank angle ``theta`` into ``GS[k]`` (Eq. 9)."""
    c, s = math.cos(theta), math.sin(theta)
    rc = C[k, RC]
    for i in range(3):
        GS[k, i] = rc * (c * C[k, X_C + i] + s * C[k, Y_C + i])


@runtime_kernel
def home_branch(P, C):
    """``(6,)``: the sign of ``acos`` in the crank solution that gives ``theta = 0`` at home."""
    q = np.zeros(4)
    grad, hess, trig = np.empty(4), np.empty((4, 4)), np.empty(6)
    Z, _ = parasitic(P, q, 1, grad, grad, hess, hess, trig, np.full(6, np.nan))
    R = np.empty((3, 3))
    rotation(trig, R)
    p = np.array([0.0, 0.0, Z])
    r_M = np.empty((6, 3))
    attachment_vectors(C, R, r_M)
    out = np.empty(6)
    for k in range(6):
        phi, delta, _ = crank_equation(C, k, p, r_M)
        out[k] = 1.0 if abs(wrap(phi + delta)) <= abs(wrap(phi - delta)) else -1.0
    return out


@kernel
def crank_vectors(C, theta, GS):
    """``GS (6, 3)``: ``G_i S_i`` of every chain at the crank angles ``theta (6,)`` (Eq. 9)."""
    for k in range(6):
        crank_vector(C, k, theta[k], GS)


@kernel
def coupler_vectors(C, p, R, GS, r_M, SM):
    """``r_M = O_M M_i`` and ``SM = S_iM_i (6, 3)`` for the pose ``p, R`` and the crank vectors."""
    attachment_vectors(C, R, r_M)
    for k in range(6):
        for i in range(3):
            SM[k, i] = p[i] + r_M[k, i] - C[k, G + i] - GS[k, i]


@kernel
def jacobians(C, A, r_M, SM, q_GS, J_EE, J_theta1):
    """``J_EE`` (Eq. 19) and ``J_theta1`` (Eq. 25) of one sample.

    ``J_EE (6, 6)`` rows ``[r_M x SM, SM]`` (Eq. 19) and ``J_theta1 = diag(1/q_GS) J_EE A``
    ``(6, n)`` (Eq. 25).
    """
    n = A.shape[1]
    for k in range(6):
        J_EE[k, 0] = r_M[k, 1] * SM[k, 2] - r_M[k, 2] * SM[k, 1]
        J_EE[k, 1] = r_M[k, 2] * SM[k, 0] - r_M[k, 0] * SM[k, 2]
        J_EE[k, 2] = r_M[k, 0] * SM[k, 1] - r_M[k, 1] * SM[k, 0]
        J_EE[k, 3], J_EE[k, 4], J_EE[k, 5] = SM[k, 0], SM[k, 1], SM[k, 2]
        for j in range(n):
            s = 0.0
            for i in range(6):
                s += J_EE[k, i] * A[i, j]
            J_theta1[k, j] = s / q_GS[k]


@kernel
def chain_pose(C, p, R, A, use_hint, theta_hint, theta, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1):
    """Crank angles and the chain quantities of one sample's pose (Eqs. 9-19, 25).

    Crank angles (closed form, home branch; ``theta_hint`` unwraps them when ``use_hint``), the
    crank ratio ``c / rho``, ``GS, r_M, SM``, ``q_GS`` (the diagonal of ``Q_GS T_d``,
    ``S_iM_i . (Z_Ci x G_iS_i)``, Eq. 19), ``J_EE`` and ``J_theta1`` (Eq. 25) at the pose
    ``p, R`` (``A`` its twist Jacobian).
    """
    attachment_vectors(C, R, r_M)
    for k in range(6):
        phi, delta, ratio[k] = crank_equation(C, k, p, r_M)
        th = wrap(phi + C[k, BRANCH] * delta)
        if use_hint:
            th = theta_hint[k] + wrap(th - theta_hint[k])
        theta[k] = th
    crank_vectors(C, theta, GS)
    coupler_vectors(C, p, R, GS, r_M, SM)
    for k in range(6):
        zx, zy, zz = _z_x_gs(C, k, GS)
        q_GS[k] = SM[k, 0] * zx + SM[k, 1] * zy + SM[k, 2] * zz
    jacobians(C, A, r_M, SM, q_GS, J_EE, J_theta1)


@kernel
def _z_x_gs(C, k, GS):
    """``Z_C x G_iS_i``: the velocity of ``S_i`` per unit ``theta_d``."""
    return (
        C[k, Z_C + 1] * GS[k, 2] - C[k, Z_C + 2] * GS[k, 1],
        C[k, Z_C + 2] * GS[k, 0] - C[k, Z_C] * GS[k, 2],
        C[k, Z_C] * GS[k, 1] - C[k, Z_C + 1] * GS[k, 0],
    )


@kernel
def chain_rates(
    C, level, qd, t_EE, t_EE_dot, GS, r_M, SM, q_GS, J_theta1, theta_d, theta_dd, V_S, V_M, A_S, A_M
):
    """Crank rates and accelerations, joint velocities and accelerations of one sample.

    At the configuration of ``chain_pose``: with ``level >= 1`` ``theta_d`` (Eq. 25), ``V_S``,
    ``V_M``; with ``level >= 2`` ``theta_dd``, ``A_S``, ``A_M`` from ``d/dt [S_iM_i . (V_M -
    V_S)] = 0`` with ``A_S = Z_C x GS theta_dd - GS theta_d^2`` (``GS`` is normal to ``Z_C``).
    """
    if level < 1:
        return
    n = J_theta1.shape[1]
    wx, wy, wz = t_EE[0], t_EE[1], t_EE[2]
    for k in range(6):
        s = 0.0
        for j in range(n):
            s += J_theta1[k, j] * qd[j]
        theta_d[k] = s
        zx, zy, zz = _z_x_gs(C, k, GS)
        V_S[k, 0], V_S[k, 1], V_S[k, 2] = zx * s, zy * s, zz * s
        rx, ry, rz = r_M[k, 0], r_M[k, 1], r_M[k, 2]
        wrx, wry, wrz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # omega x r_M
        V_M[k, 0], V_M[k, 1], V_M[k, 2] = t_EE[3] + wrx, t_EE[4] + wry, t_EE[5] + wrz
        if level < 2:
            continue
        ax, ay, az = t_EE_dot[0], t_EE_dot[1], t_EE_dot[2]
        A_M[k, 0] = t_EE_dot[3] + (ay * rz - az * ry) + (wy * wrz - wz * wry)
        A_M[k, 1] = t_EE_dot[4] + (az * rx - ax * rz) + (wz * wrx - wx * wrz)
        A_M[k, 2] = t_EE_dot[5] + (ax * ry - ay * rx) + (wx * wry - wy * wrx)
        dV0, dV1, dV2 = V_M[k, 0] - V_S[k, 0], V_M[k, 1] - V_S[k, 1], V_M[k, 2] - V_S[k, 2]
        s2 = s * s
        tdd = (
            dV0 * dV0
            + dV1 * dV1
            + dV2 * dV2
            + SM[k, 0] * A_M[k, 0]
            + SM[k, 1] * A_M[k, 1]
            + SM[k, 2] * A_M[k, 2]
            + (SM[k, 0] * GS[k, 0] + SM[k, 1] * GS[k, 1] + SM[k, 2] * GS[k, 2]) * s2
        ) / q_GS[k]
        theta_dd[k] = tdd
        A_S[k, 0] = zx * tdd - GS[k, 0] * s2
        A_S[k, 1] = zy * tdd - GS[k, 1] * s2
        A_S[k, 2] = zz * tdd - GS[k, 2] * s2


@kernel
def chain_kinematics(
    C,
    p,
    R,
    A,
    qd,
    t_EE,
    t_EE_dot,
    level,
    use_hint,
    theta_hint,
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
):
    """``chain_pose`` then ``chain_rates`` (Eqs. 9-25) of one sample."""
    chain_pose(C, p, R, A, use_hint, theta_hint, theta, ratio, GS, r_M, SM, q_GS, J_EE, J_theta1)
    chain_rates(
        C,
        level,
        qd,
        t_EE,
        t_EE_dot,
        GS,
        r_M,
        SM,
        q_GS,
        J_theta1,
        theta_d,
        theta_dd,
        V_S,
        V_M,
        A_S,
        A_M,
    )


@kernel
def universal_angles(C, k, theta, SM):
    """The universal-joint angles at ``S_i`` of the URDF tree, chain ``k`` (``kinematics.tree``).

    First about ``Y_Ni``, then about the rotated ``Z_Ni``: they point the coupler along
    ``S_iM_i``. With ``x = R_C0^T S_iM_i / L_i``, ``w = Rz(theta)^T x`` and ``u = R_N0^T R_C0 w``
    (``C[k, U_MAP:]``; the crank rotation about ``Z_C`` in {S} is ``R_C0 Rz(theta) R_C0^T``):
    returns ``(atan2(-u_z, u_x), asin(u_y))`` (rad), ``SM (6, 3)``.
    """
    Lk = C[k, L]
    s0, s1, s2 = SM[k, 0] / Lk, SM[k, 1] / Lk, SM[k, 2] / Lk
    x0 = C[k, X_C] * s0 + C[k, X_C + 1] * s1 + C[k, X_C + 2] * s2
    x1 = C[k, Y_C] * s0 + C[k, Y_C + 1] * s1 + C[k, Y_C + 2] * s2
    x2 = C[k, Z_C] * s0 + C[k, Z_C + 1] * s1 + C[k, Z_C + 2] * s2
    c, s = math.cos(theta), math.sin(theta)
    w0, w1 = c * x0 + s * x1, c * x1 - s * x0
    u = C[k, U_MAP : U_MAP + 9]
    u0 = u[0] * w0 + u[1] * w1 + u[2] * x2
    u1 = u[3] * w0 + u[4] * w1 + u[5] * x2
    u2 = u[6] * w0 + u[7] * w1 + u[8] * x2
    return math.atan2(-u2, u0), math.asin(min(1.0, max(-1.0, u1)))
