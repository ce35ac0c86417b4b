"""End-effector kernels for one sample: Eq. (5) with its derivatives and the end-effector motion.

Coordinates ``q = [X, Y, alpha, beta]`` (task, Eq. 6) or ``x6 = [X, Y, Z, alpha, beta, gamma]``
(6RSS); ``R = Rx(alpha) Ry(beta) Rz(gamma)``; twists ``[omega; v]`` of ``O_M`` in ``{S}``.
Every kernel writes into the arrays it is given and allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel, runtime_kernel
from .layout import P1, P2, QUADRIC_LEFT, QUADRIC_RIGHT, SURFACE, T_LEFT, T_RIGHT, TX, TZ

#: Newton iterations of the parasitic motion on second-order surfaces, and the step (m, rad)
#: below which it has converged (one more step is taken there).
NEWTON_MAX_ITER = 30
NEWTON_STEP_TOL = 1e-12
#: Largest residual (m) of the surface equations accepted after the Newton solve.
NEWTON_RESIDUAL_TOL = 1e-11
#: The Newton solve starts from the warm start (the last solution) only for a pose within this
#: distance of the pose it was solved at (m and rad, each coordinate): the next sample of a
#: trajectory, never a pose far away (whose start could lie in another root's basin).
WARM_START_RADIUS = 1e-2


@kernel
def parasitic(P, q, order, Z_q, gamma_q, Z_qq, gamma_qq, trig, warm):
    """Eq. (5), or its Newton solve on second-order surfaces (issue 26), with derivatives.

    ``Z(q), gamma(q)`` with gradients ``Z_q, gamma_q (4,)`` and, for ``order >= 2``, Hessians
    ``Z_qq, gamma_qq (4, 4)`` (written in place); ``trig (6,)`` receives the cosines and sines
    of ``alpha, beta, gamma``. Planes (``P[SURFACE] = 0``) use the closed form
    (``parasitic_plane``; ``warm`` untouched), quadrics ``parasitic_quadric`` from the warm
    start ``warm (6,)`` (``Z, gamma`` of the previous sample and its ``q``; NaN: none), which
    receives the solution. Returns ``(Z, gamma)`` (NaN where the Newton solve fails).
    """
    if P[SURFACE] == 0.0:
        return parasitic_plane(P, q, order, Z_q, gamma_q, Z_qq, gamma_qq, trig)
    return parasitic_quadric(P, q, order, Z_q, gamma_q, Z_qq, gamma_qq, trig, warm)


@kernel
def _derivative_cs(c, s, n):
    """``(C, S, e)`` of the ``n``-th derivative of a rotation by an angle with cosine ``c``."""
    if n == 0:
        return c, s, 1.0
    if n == 1:
        return -s, c, 0.0
    return -c, -s, 0.0


@kernel
def rotated_derivative(trig, i, j, k, tx, ty, tz):
    """``d^(i+j+k) (R t) / d alpha^i d beta^j d gamma^k`` for ``R = Rx Ry Rz`` (3 scalars)."""
    C, S, e = _derivative_cs(trig[4], trig[5], k)
    u0, u1, u2 = C * tx - S * ty, S * tx + C * ty, e * tz
    C, S, e = _derivative_cs(trig[2], trig[3], j)
    w0, w1, w2 = C * u0 + S * u2, e * u1, -S * u0 + C * u2
    C, S, e = _derivative_cs(trig[0], trig[1], i)
    return e * w0, C * w1 - S * w2, S * w1 + C * w2


@kernel
def surface_terms(P, s, x, y):
    """``(f, f_x, f_y)`` of surface ``s`` (0 left, 1 right) at ``(x, y)``."""
    o = QUADRIC_LEFT if s == 0 else QUADRIC_RIGHT
    c0, c1, c2, c3, c4, c5 = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
    f = c0 + c1 * x + c2 * y + c3 * x * x + c4 * x * y + c5 * y * y
    return f, c1 + 2.0 * c3 * x + c4 * y, c2 + c4 * x + 2.0 * c5 * y


@kernel
def _residual(P, s, q, Z, trig):
    """``F_s = Z_s - f_s(X_s, Y_s)`` of condyle ``s`` and ``dF_s/dgamma``."""
    o = T_LEFT if s == 0 else T_RIGHT
    tx, ty, tz = P[o], P[o + 1], P[o + 2]
    vx, vy, vz = rotated_derivative(trig, 0, 0, 0, tx, ty, tz)
    gx, gy, gz = rotated_derivative(trig, 0, 0, 1, tx, ty, tz)
    f, fx, fy = surface_terms(P, s, q[0] + vx, q[1] + vy)
    return Z + vz - f, gz - fx * gx - fy * gy


@kernel
def _newton(P, q, Z, gamma, trig):
    """Newton on ``F_L = F_R = 0`` in ``u = (Z, gamma)`` from ``(Z, gamma)``.

    Returns ``(Z, gamma, ok)``: converged (a step below ``NEWTON_STEP_TOL``, then the residuals
    below ``NEWTON_RESIDUAL_TOL`` and ``F_u`` regular at the last iterate, whose cosine and
    sine of ``gamma`` are left in ``trig[4:6]``).
    """
    ok = False
    for _ in range(NEWTON_MAX_ITER):
        trig[4], trig[5] = math.cos(gamma), math.sin(gamma)
        FL, gL = _residual(P, 0, q, Z, trig)
        FR, gR = _residual(P, 1, q, Z, trig)
        det = gR - gL
        if not abs(det) > 1e-12:
            break
        d_gamma = -(FR - FL) / det
        d_Z = -FL - gL * d_gamma
        Z += d_Z
        gamma += d_gamma
        if abs(d_Z) < NEWTON_STEP_TOL and abs(d_gamma) < NEWTON_STEP_TOL:
            ok = True
            break
    trig[4], trig[5] = math.cos(gamma), math.sin(gamma)
    FL, gL = _residual(P, 0, q, Z, trig)
    FR, gR = _residual(P, 1, q, Z, trig)
    det = gR - gL
    ok = ok and abs(FL) < NEWTON_RESIDUAL_TOL and abs(FR) < NEWTON_RESIDUAL_TOL
    return Z, gamma, ok and abs(det) > 1e-12


@runtime_kernel
def parasitic_quadric(P, q, order, Z_q, gamma_q, Z_qq, gamma_qq, trig, warm):
    """The parasitic motions on second-order surfaces by Newton, derivatives by the IFT.

    The two condyle centres ``p_s = [X, Y, Z] + R t_s`` satisfy ``F_s = p_s,z - f_s(p_s,x,
    p_s,y) = 0`` (s = left, right); Newton on ``u = (Z, gamma)`` starts from the warm start
    ``warm (6,) = [Z, gamma, q]`` (issue 26: the previous sample's solution along a trajectory)
    where ``q`` is within ``WARM_START_RADIUS`` of its pose, else (and again where the warm
    start does not converge) from Eq. (5) on the left surface's tangent plane at home
    (``P[P1], P[P2]``); ``warm`` receives the solution and ``q`` (NaN on failure). With
    ``w = (q, u)``, ``D = dw/dq = [I; u_q]``: ``u_q = -F_u^-1 F_q`` and
    ``u_qq = -F_u^-1 [D^T F_s,ww D]_s`` (exact; no finite differences). Same outputs as
    ``parasitic_plane``; NaN when Newton does not converge or ``F_u`` is singular.
    """
    ok = False
    near = math.isfinite(warm[0]) and math.isfinite(warm[1])
    for j in range(4):
        near = near and abs(q[j] - warm[2 + j]) <= WARM_START_RADIUS  # False for NaN
    if near:
        # the cosines and sines of alpha, beta first (parasitic_plane writes them when cold)
        trig[0], trig[1] = math.cos(q[2]), math.sin(q[2])
        trig[2], trig[3] = math.cos(q[3]), math.sin(q[3])
        Z, gamma, ok = _newton(P, q, warm[0], warm[1], trig)
    if not ok:
        Z, gamma = parasitic_plane(P, q, 1, Z_q, gamma_q, Z_qq, gamma_qq, trig)
        if not (Z == Z and gamma == gamma):
            Z, gamma = 0.0, 0.0
        Z, gamma, ok = _newton(P, q, Z, gamma, trig)
    if not ok:
        warm[0] = warm[1] = np.nan
        Z_q[:] = np.nan
        gamma_q[:] = np.nan
        Z_qq[:] = np.nan
        gamma_qq[:] = np.nan
        return np.nan, np.nan
    warm[0], warm[1] = Z, gamma
    for j in range(4):
        warm[2 + j] = q[j]
    # gradients: w = (X, Y, alpha, beta, Z, gamma); dp/dw columns and d2p/dw2 (angle pairs only)
    Fw = np.empty((2, 6))
    Fww = np.zeros((2, 6, 6))
    dp = np.zeros((6, 3))
    d2p = np.zeros((6, 6, 3))
    ang = (2, 3, 5)
    for s in range(2):
        o = T_LEFT if s == 0 else T_RIGHT
        tx, ty, tz = P[o], P[o + 1], P[o + 2]
        vx, vy, _ = rotated_derivative(trig, 0, 0, 0, tx, ty, tz)
        _, fx, fy = surface_terms(P, s, q[0] + vx, q[1] + vy)
        oq = QUADRIC_LEFT if s == 0 else QUADRIC_RIGHT
        fxx, fxy, fyy = 2.0 * P[oq + 3], P[oq + 4], 2.0 * P[oq + 5]
        dp[:] = 0.0
        dp[0, 0] = dp[1, 1] = dp[4, 2] = 1.0
        for m in range(3):
            e = (1 if m == 0 else 0, 1 if m == 1 else 0, 1 if m == 2 else 0)
            dp[ang[m], 0], dp[ang[m], 1], dp[ang[m], 2] = rotated_derivative(
                trig, e[0], e[1], e[2], tx, ty, tz
            )
            if order >= 2:
                for n in range(m, 3):
                    i = e[0] + (1 if n == 0 else 0)
                    j = e[1] + (1 if n == 1 else 0)
                    k = e[2] + (1 if n == 2 else 0)
                    a0, a1, a2 = rotated_derivative(trig, i, j, k, tx, ty, tz)
                    r, t = ang[m], ang[n]
                    d2p[r, t, 0] = d2p[t, r, 0] = a0
                    d2p[r, t, 1] = d2p[t, r, 1] = a1
                    d2p[r, t, 2] = d2p[t, r, 2] = a2
        for i in range(6):
            Fw[s, i] = dp[i, 2] - fx * dp[i, 0] - fy * dp[i, 1]
        if order >= 2:
            for i in range(6):
                for j in range(6):
                    Fww[s, i, j] = (
                        d2p[i, j, 2]
                        - fx * d2p[i, j, 0]
                        - fy * d2p[i, j, 1]
                        - fxx * dp[i, 0] * dp[j, 0]
                        - fxy * (dp[i, 0] * dp[j, 1] + dp[i, 1] * dp[j, 0])
                        - fyy * dp[i, 1] * dp[j, 1]
                    )
    # F_u = [[Fw[0,4], Fw[0,5]], [Fw[1,4], Fw[1,5]]] with Fw[s,4] = 1
    a, b, c, d = Fw[0, 4], Fw[0, 5], Fw[1, 4], Fw[1, 5]
    inv_det = 1.0 / (a * d - b * c)
    D = np.zeros((6, 4))
    for i in range(4):
        D[i, i] = 1.0
        Z_q[i] = -(d * Fw[0, i] - b * Fw[1, i]) * inv_det
        gamma_q[i] = -(-c * Fw[0, i] + a * Fw[1, i]) * inv_det
        D[4, i], D[5, i] = Z_q[i], gamma_q[i]
    if order < 2:
        return Z, gamma
    for i in range(4):
        for j in range(i, 4):
            h0 = 0.0
            h1 = 0.0
            for k in range(6):
                for m in range(6):
                    h0 += D[k, i] * Fww[0, k, m] * D[m, j]
                    h1 += D[k, i] * Fww[1, k, m] * D[m, j]
            zq = -(d * h0 - b * h1) * inv_det
            gq = -(-c * h0 + a * h1) * inv_det
            Z_qq[i, j] = Z_qq[j, i] = zq
            gamma_qq[i, j] = gamma_qq[j, i] = gq
    return Z, gamma


@kernel
def parasitic_plane(P, q, order, Z_q, gamma_q, Z_qq, gamma_qq, trig):
    """Eq. (5): the parasitic motions with their derivatives.

    Eq. (5): ``Z(q), gamma(q)`` with gradients ``Z_q, gamma_q (4,)`` and, for ``order >= 2``,
    Hessians ``Z_qq, gamma_qq (4, 4)`` (written in place); ``trig (6,)`` receives the cosines and
    sines of ``alpha, beta, gamma`` (see ``rotation``). Returns ``(Z, gamma)``.
    """
    p1, p2, tx, tz = P[P1], P[P2], P[TX], P[TZ]
    X, a, b = q[0], q[2], q[3]
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    # gamma = -atan(u), u = sin(alpha)/d, d = p1 cos(beta) + cos(alpha) sin(beta)
    d = p1 * cb + ca * sb
    d_a, d_b = -sa * sb, -p1 * sb + ca * cb
    i1 = 1.0 / d
    i2 = i1 * i1
    u = sa * i1
    u_a = ca * i1 - sa * d_a * i2
    u_b = -sa * d_b * i2
    w = 1.0 / (1.0 + u * u)
    gamma = -math.atan(u)
    g_a, g_b = -u_a * w, -u_b * w
    cg, sg = math.cos(gamma), math.sin(gamma)
    trig[0], trig[1], trig[2], trig[3], trig[4], trig[5] = ca, sa, cb, sb, cg, sg
    # Z = p1 X + p2 + f(alpha, beta, gamma), f = (p1 R[0,:] - R[2,:]) . [tx, 0, tz]
    f = p1 * (tx * cb * cg + tz * sb) - tx * (sa * sg - ca * sb * cg) - tz * ca * cb
    f_a = -tx * ca * sg - tx * sa * sb * cg + tz * sa * cb
    f_b = -p1 * tx * sb * cg + p1 * tz * cb + tx * ca * cb * cg + tz * ca * sb
    f_g = -p1 * tx * cb * sg - tx * sa * cg - tx * ca * sb * sg
    Z = p1 * X + p2 + f
    Z_q[0], Z_q[1], Z_q[2], Z_q[3] = p1, 0.0, f_a + f_g * g_a, f_b + f_g * g_b
    gamma_q[0], gamma_q[1], gamma_q[2], gamma_q[3] = 0.0, 0.0, g_a, g_b
    if order < 2:
        return Z, gamma
    d_aa, d_ab, d_bb = -ca * sb, -sa * cb, -d
    i3 = i2 * i1
    u_aa = -sa * i1 - 2 * ca * d_a * i2 - sa * d_aa * i2 + 2 * sa * d_a * d_a * i3
    u_ab = -ca * d_b * i2 - sa * d_ab * i2 + 2 * sa * d_a * d_b * i3
    u_bb = -sa * d_bb * i2 + 2 * sa * d_b * d_b * i3
    w2u = 2 * u * w * w
    g_aa = -u_aa * w + w2u * u_a * u_a
    g_ab = -u_ab * w + w2u * u_a * u_b
    g_bb = -u_bb * w + w2u * u_b * u_b
    f_aa = tx * sa * sg - tx * ca * sb * cg + tz * ca * cb
    f_ab = -tx * sa * cb * cg - tz * sa * sb
    f_ag = -tx * ca * cg + tx * sa * sb * sg
    f_bb = -p1 * tx * cb * cg - p1 * tz * sb - tx * ca * sb * cg + tz * ca * cb
    f_bg = p1 * tx * sb * sg - tx * ca * cb * sg
    f_gg = -p1 * tx * cb * cg + tx * sa * sg - tx * ca * sb * cg
    Z_aa = f_aa + 2 * f_ag * g_a + f_gg * g_a * g_a + f_g * g_aa
    Z_ab = f_ab + f_ag * g_b + f_bg * g_a + f_gg * g_a * g_b + f_g * g_ab
    Z_bb = f_bb + 2 * f_bg * g_b + f_gg * g_b * g_b + f_g * g_bb
    Z_qq[:] = 0.0
    gamma_qq[:] = 0.0
    Z_qq[2, 2], Z_qq[2, 3], Z_qq[3, 2], Z_qq[3, 3] = Z_aa, Z_ab, Z_ab, Z_bb
    gamma_qq[2, 2], gamma_qq[2, 3], gamma_qq[3, 2], gamma_qq[3, 3] = g_aa, g_ab, g_ab, g_bb
    return Z, gamma


@kernel
def angles_trig(alpha, beta, gamma, trig):
    """``trig = [cos alpha, sin alpha, cos beta, sin beta, cos gamma, sin gamma]``."""
    trig[0], trig[1] = math.cos(alpha), math.sin(alpha)
    trig[2], trig[3] = math.cos(beta), math.sin(beta)
    trig[4], trig[5] = math.cos(gamma), math.sin(gamma)


@kernel
def rotation(trig, R):
    """``R = Rx(alpha) Ry(beta) Rz(gamma)`` into ``R (3, 3)`` (``trig`` of ``angles_trig``)."""
    ca, sa, cb, sb, cg, sg = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5]
    R[0, 0], R[0, 1], R[0, 2] = cb * cg, -cb * sg, sb
    R[1, 0], R[1, 1], R[1, 2] = ca * sg + sa * sb * cg, ca * cg - sa * sb * sg, -sa * cb
    R[2, 0], R[2, 1], R[2, 2] = sa * sg - ca * sb * cg, sa * cg + ca * sb * sg, ca * cb


@kernel
def angular_velocity(trig, E):
    """The angular velocity map ``E``.

    ``E (3, 3)`` with ``omega = E [alpha_d, beta_d, gamma_d]``: columns ``e_x, Rx e_y,
    Rx Ry e_z`` (``trig`` of ``angles_trig``).
    """
    ca, sa, cb, sb = trig[0], trig[1], trig[2], trig[3]
    E[0, 0], E[1, 0], E[2, 0] = 1.0, 0.0, 0.0
    E[0, 1], E[1, 1], E[2, 1] = 0.0, ca, sa
    E[0, 2], E[1, 2], E[2, 2] = sb, -sa * cb, ca * cb


@kernel
def ee_pose(P, q, hessians, x6, R, E, A, Phi_q, Z_qq, gamma_qq, trig, warm):
    """Pose of one sample (Eqs. 5-6).

    Pose of one sample (Eqs. 5-6) for ``n = len(q)`` coordinates (4: RAPM task, 6: the 6RSS's
    ``x6``): ``x6``, ``R``, ``E``, ``Phi_q = d x6/dq (6, n)`` and ``A = [[E Phi_ang],
    [Phi_pos]]`` (``t_EE = A qd``); with ``hessians`` also ``Z_qq, gamma_qq (4, 4)`` of Eq. (5)
    for ``ee_rates`` (``trig (6,)`` scratch; ``warm (6,)`` the parasitic solve's warm start,
    ``parasitic``).
    """
    n = q.shape[0]
    Phi_q[:] = 0.0
    if n == 6:
        for i in range(6):
            x6[i] = q[i]
            Phi_q[i, i] = 1.0
        angles_trig(q[3], q[4], q[5], trig)
    else:
        Z, gamma = parasitic(
            P, q, 2 if hessians else 1, Phi_q[2], Phi_q[5], Z_qq, gamma_qq, trig, warm
        )
        x6[0], x6[1], x6[2], x6[3], x6[4], x6[5] = q[0], q[1], Z, q[2], q[3], gamma
        Phi_q[0, 0] = Phi_q[1, 1] = Phi_q[3, 2] = Phi_q[4, 3] = 1.0
    angular_velocity(trig, E)
    rotation(trig, R)
    for j in range(n):
        for i in range(3):
            A[i, j] = E[i, 0] * Phi_q[3, j] + E[i, 1] * Phi_q[4, j] + E[i, 2] * Phi_q[5, j]
            A[3 + i, j] = Phi_q[i, j]


@kernel
def ee_rates(
    qd, qdd, level, E, Phi_q, Z_qq, gamma_qq, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot
):
    """Velocity and acceleration of the end effector at the pose of ``ee_pose``.

    Motion of one sample at the pose of ``ee_pose`` (computed with its Hessians for the RAPM):
    with ``level >= 1`` ``x6_d, t_EE, E_dot, Phi_q_dot`` from ``qd``; with ``level >= 2``
    ``x6_dd, t_EE_dot`` from ``qdd``.
    """
    n = Phi_q.shape[1]
    if level < 1:
        return
    Phi_q_dot[:] = 0.0
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += Phi_q[i, j] * qd[j]
        x6_d[i] = s
    if n == 4:  # only the Z and gamma rows of Phi depend on q
        for i in range(4):
            z = 0.0
            g = 0.0
            for j in range(4):
                z += Z_qq[i, j] * qd[j]
                g += gamma_qq[i, j] * qd[j]
            Phi_q_dot[2, i] = z
            Phi_q_dot[5, i] = g
    # E_dot = [0, w1 x e2, (w1 + w2) x e3] with w1 = e1 alpha_d, w2 = e2 beta_d
    w1x, w1y, w1z = E[0, 0] * x6_d[3], E[1, 0] * x6_d[3], E[2, 0] * x6_d[3]
    wx, wy, wz = w1x + E[0, 1] * x6_d[4], w1y + E[1, 1] * x6_d[4], w1z + E[2, 1] * x6_d[4]
    E_dot[0, 0] = E_dot[1, 0] = E_dot[2, 0] = 0.0
    E_dot[0, 1] = w1y * E[2, 1] - w1z * E[1, 1]
    E_dot[1, 1] = w1z * E[0, 1] - w1x * E[2, 1]
    E_dot[2, 1] = w1x * E[1, 1] - w1y * E[0, 1]
    E_dot[0, 2] = wy * E[2, 2] - wz * E[1, 2]
    E_dot[1, 2] = wz * E[0, 2] - wx * E[2, 2]
    E_dot[2, 2] = wx * E[1, 2] - wy * E[0, 2]
    for i in range(3):
        t_EE[i] = E[i, 0] * x6_d[3] + E[i, 1] * x6_d[4] + E[i, 2] * x6_d[5]
        t_EE[3 + i] = x6_d[i]
    if level < 2:
        return
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += Phi_q[i, j] * qdd[j] + Phi_q_dot[i, j] * qd[j]
        x6_dd[i] = s
    for i in range(3):
        t_EE_dot[i] = (
            E[i, 0] * x6_dd[3]
            + E[i, 1] * x6_dd[4]
            + E[i, 2] * x6_dd[5]
            + E_dot[i, 0] * x6_d[3]
            + E_dot[i, 1] * x6_d[4]
            + E_dot[i, 2] * x6_d[5]
        )
        t_EE_dot[3 + i] = x6_dd[i]


@kernel
def ee_motion(
    P,
    q,
    qd,
    qdd,
    level,
    x6,
    R,
    E,
    A,
    Phi_q,
    x6_d,
    x6_dd,
    t_EE,
    t_EE_dot,
    E_dot,
    Phi_q_dot,
    Z_qq,
    gamma_qq,
    trig,
    warm,
):
    """``ee_pose`` and ``ee_rates`` of one sample.

    ``ee_pose`` and ``ee_rates`` of one sample (``level`` 0: pose only; scratch ``Z_qq,
    gamma_qq (4, 4)``, ``trig (6,)``; ``warm (6,)`` the parasitic solve's warm start).
    """
    ee_pose(P, q, level >= 1, x6, R, E, A, Phi_q, Z_qq, gamma_qq, trig, warm)
    ee_rates(
        qd, qdd, level, E, Phi_q, Z_qq, gamma_qq, x6_d, x6_dd, t_EE, t_EE_dot, E_dot, Phi_q_dot
    )


@kernel
def rotation_xyz(alpha, beta, gamma, R, trig):
    """``R = Rx(alpha) Ry(beta) Rz(gamma)`` into ``R (3, 3)`` (``trig (6,)`` scratch)."""
    angles_trig(alpha, beta, gamma, trig)
    rotation(trig, R)


@kernel
def angular_velocity_map(alpha, beta, E, trig):
    """``E (3, 3)`` from the angles (``trig (6,)`` scratch)."""
    angles_trig(alpha, beta, 0.0, trig)
    angular_velocity(trig, E)
