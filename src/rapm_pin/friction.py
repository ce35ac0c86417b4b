"""Friction at the jaw joints (HKPs) and in the motors: the model and its exact minimum norm.

The model (issue 16, kept exactly so that results compare):

- condyle ``k`` (left, right) carries the signed normal force ``N_k n`` and the tangential force
  ``T_k = -mu |N_k| u_k`` with ``u_k = v_k / sqrt(|v_k|^2 + v_s^2)``, ``v_k`` the velocity of the
  mandible's condyle point (in the plane) and ``v_s`` the regularisation speed; the slot holds
  the ball both ways, so ``|N_k|`` carries the friction whatever the sign of ``N_k``;
- motor ``i`` delivers ``tau_i = tau_dyn_i + b_i theta_d_i + c_i tanh(theta_d_i / w_i)``.

With the 6-D balance of the end effector, the torques the chains need are
``tau_dyn = a + sum_k (g_k N_k + mu |N_k| h_k)`` (``a``: the 6RSS torques, ``g_k``: the torques per
unit normal force, ``h_k``: per unit friction force along ``-u_k``), piecewise linear in
``N = (N_L, N_R)``. On the sign quadrant ``s`` (``|N_k| = s_k N_k``) it is linear, so each
quadrant is a least-squares problem in ``y_k = s_k N_k >= 0`` (``nnls2``: the interior solution,
the faces ``y_k = 0`` or the corner, whichever is feasible and least); the best of the four
quadrants is the exact global minimum (``min_norm_normal_forces``). Nothing is warm-started, so
two quadrants that tie to 1e-6 are still told apart to rounding.

Every function here is a numba kernel for one sample; the ``*_batch`` functions loop over
samples inside numba and call the same kernels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .kernels.jit import kernel, runtime_kernel

#: The four sign patterns of ``(N_L, N_R)``, in the order they are searched (ties keep the first).
QUADRANTS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


@kernel(error_model="python")
def motor_friction_torque(theta_d, b, c, w, out):
    """Motor friction ``b_i theta_d_i + c_i tanh(theta_d_i / w_i)`` (N*m) into ``out (6,)``.

    Args:
        theta_d: crank rates ``(6,)`` (rad/s).
        b: viscous coefficients ``(6,)`` (N*m*s/rad).
        c: Coulomb torques ``(6,)`` (N*m).
        w: regularisation speeds ``(6,)`` (rad/s, positive where ``c_i != 0``).
        out: ``(6,)`` output.
    """
    for i in range(theta_d.shape[0]):
        coulomb = c[i] * np.tanh(theta_d[i] / w[i]) if c[i] != 0.0 else 0.0
        out[i] = b[i] * theta_d[i] + coulomb


@kernel(error_model="python")
def motor_friction_batch(theta_d, b, c, w, out):
    """``motor_friction_torque`` of every sample: ``theta_d (N, 6)`` into ``out (N, 6)``."""
    for n in range(theta_d.shape[0]):
        motor_friction_torque(theta_d[n], b, c, w, out[n])


def motor_friction(theta_d: ArrayLike, b: ArrayLike, c: ArrayLike, w: ArrayLike) -> np.ndarray:
    """Motor friction torques of many samples, by the kernel ``motor_friction_torque``.

    Args:
        theta_d: ``(N, 6)`` crank rates (rad/s).
        b: ``(6,)`` viscous coefficients (N*m*s/rad).
        c: ``(6,)`` Coulomb torques (N*m).
        w: ``(6,)`` regularisation speeds (rad/s; unused where ``c_i = 0``).

    Returns:
        ``(N, 6)`` ``b_i theta_d_i + c_i tanh(theta_d_i / w_i)`` (N*m).
    """
    theta_d = np.ascontiguousarray(np.atleast_2d(np.asarray(theta_d, dtype=float)))
    coefficients = (np.ascontiguousarray(np.broadcast_to(v, (6,)), dtype=float) for v in (b, c, w))
    out = np.empty(theta_d.shape)
    motor_friction_batch(theta_d, *coefficients, out)
    return out


@kernel(error_model="python")
def motor_friction_power(theta_d, b, c, w):
    """Power dissipated in the motors (W).

    ``sum_i b_i theta_d_i^2 + c_i theta_d_i tanh(theta_d_i/w_i)``.
    """
    p = 0.0
    for i in range(theta_d.shape[0]):
        p += b[i] * theta_d[i] * theta_d[i]
        if c[i] != 0.0:
            p += c[i] * theta_d[i] * np.tanh(theta_d[i] / w[i])
    return p


@kernel(error_model="python")
def slip_direction(v, v_s, out):
    """``u = v / sqrt(|v|^2 + v_s^2)`` into ``out (3,)``: ``T_k = -mu |N_k| u``, ``|u| < 1``.

    Args:
        v: velocity ``(3,)`` of the condyle point of the mandible (m/s, in ``{S}``).
        v_s: regularisation speed (m/s, positive).
        out: ``(3,)`` output.
    """
    s = 1.0 / np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v_s * v_s)
    for j in range(3):
        out[j] = v[j] * s


@kernel(error_model="python")
def _residual_norm2(a, C, y0, y1):
    r2 = 0.0
    for i in range(a.shape[0]):
        r = a[i] + C[i, 0] * y0 + C[i, 1] * y1
        r2 += r * r
    return r2


@kernel(error_model="python")
def nnls2(a, C, y):
    """Exact ``min ||a + C y||^2`` subject to ``y >= 0`` for ``C (m, 2)``; ``y (2,)`` is written.

    A convex problem in two unknowns: its minimum is the least-squares point of one of the four
    active sets (none, ``y_1 = 0``, ``y_0 = 0``, both), and of those that are feasible it is the
    least. The two-column least squares uses a Gram-Schmidt QR, so its accuracy is that of
    ``C``'s condition number, not its square.

    Returns:
        The minimum ``||a + C y||^2``.
    """
    m = a.shape[0]
    best = _residual_norm2(a, C, 0.0, 0.0)
    y[0] = 0.0
    y[1] = 0.0
    # one unknown free, the other at zero
    for k in range(2):
        cc = 0.0
        ca = 0.0
        for i in range(m):
            cc += C[i, k] * C[i, k]
            ca += C[i, k] * a[i]
        if cc > 0.0 and -ca / cc > 0.0:
            t = -ca / cc
            r2 = _residual_norm2(a, C, t if k == 0 else 0.0, t if k == 1 else 0.0)
            if r2 < best:
                best = r2
                y[0] = t if k == 0 else 0.0
                y[1] = t if k == 1 else 0.0
    # both free: C = Q R by Gram-Schmidt, y = -R^-1 Q^T a
    r11 = 0.0
    for i in range(m):
        r11 += C[i, 0] * C[i, 0]
    r11 = np.sqrt(r11)
    if r11 == 0.0:
        return best
    r12 = 0.0
    for i in range(m):
        r12 += C[i, 0] / r11 * C[i, 1]
    r22 = 0.0
    for i in range(m):
        e = C[i, 1] - r12 * C[i, 0] / r11
        r22 += e * e
    r22 = np.sqrt(r22)
    if r22 <= 1e-14 * r11:  # parallel columns: the faces above hold the minimum
        return best
    qa0 = 0.0
    qa1 = 0.0
    for i in range(m):
        q0 = C[i, 0] / r11
        qa0 += q0 * a[i]
        qa1 += (C[i, 1] - r12 * q0) / r22 * a[i]
    y1 = -qa1 / r22
    y0 = (-qa0 - r12 * y1) / r11
    if y0 >= 0.0 and y1 >= 0.0:
        r2 = _residual_norm2(a, C, y0, y1)
        if r2 <= best:
            best = r2
            y[0] = y0
            y[1] = y1
    return best


@runtime_kernel(error_model="python")
def min_norm_normal_forces(a, G, H, mu, L_T, N_out):
    """The normal forces ``N (2,)`` of least ``||L_T tau_dyn||`` over all four sign quadrants.

    ``tau_dyn(N) = a + sum_k (G[:, k] N_k + mu |N_k| H[:, k])``. ``L_T`` is the transposed Cholesky
    factor of the weight (``W = L L^T``: the objective ``tau_dyn^T W tau_dyn``; the identity for
    the minimum norm). Allocates its scratch; ``min_norm_normal_forces_into`` does not.

    Args:
        a: ``(6,)`` torques at ``N = 0`` (N*m).
        G: ``(6, 2)`` torques per unit normal force (N*m/N).
        H: ``(6, 2)`` torques per unit friction magnitude ``mu |N_k|`` (N*m/N).
        mu: Coulomb coefficient.
        L_T: ``(6, 6)`` weight factor.
        N_out: ``(2,)`` output, the normal forces (N).

    Returns:
        The index of the winning quadrant in ``QUADRANTS``.
    """
    n = a.shape[0]
    return min_norm_normal_forces_into(
        a, G, H, mu, L_T, N_out, np.empty(n), np.empty((n, 2)), np.empty((n, 2)), np.empty(2)
    )


@kernel(error_model="python")
def _is_identity(M):
    """Whether the square ``M`` is the identity, exactly."""
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            if M[i, j] != (1.0 if i == j else 0.0):
                return False
    return True


@kernel(error_model="python")
def min_norm_normal_forces_into(a, G, H, mu, L_T, N_out, aw, C, Cw, y):
    """``min_norm_normal_forces`` with its scratch: ``aw (6,)``, ``C, Cw (6, 2)``, ``y (2,)``.

    With ``L_T`` the identity (the minimum norm) the products by it are skipped: ``0.0 + x`` is
    what the sum ``0.0 + sum_j L_T[i, j] x_j`` gives then (``-0.0`` becomes ``0.0``).
    """
    n = a.shape[0]
    identity = _is_identity(L_T)
    for i in range(n):
        s = 0.0
        if identity:
            s += a[i]
        else:
            for j in range(n):
                s += L_T[i, j] * a[j]
        aw[i] = s
    best = np.inf
    winner = 0
    for q in range(4):
        for k in range(2):
            s = QUADRANTS[q, k]
            for i in range(n):
                C[i, k] = s * G[i, k] + mu * H[i, k]
        for i in range(n):
            for k in range(2):
                s = 0.0
                if identity:
                    s += C[i, k]
                else:
                    for j in range(n):
                        s += L_T[i, j] * C[j, k]
                Cw[i, k] = s
        r2 = nnls2(aw, Cw, y)
        if r2 < best:
            best = r2
            winner = q
            N_out[0] = QUADRANTS[q, 0] * y[0]
            N_out[1] = QUADRANTS[q, 1] * y[1]
    return winner


@kernel(error_model="python")
def torques_at(a, G, H, mu, N, out):
    """``tau_dyn = a + sum_k (G_k N_k + mu |N_k| H_k)`` into ``out (6,)``."""
    for i in range(a.shape[0]):
        out[i] = (
            a[i]
            + G[i, 0] * N[0]
            + G[i, 1] * N[1]
            + mu * (abs(N[0]) * H[i, 0] + abs(N[1]) * H[i, 1])
        )


@kernel(error_model="python")
def min_norm_batch(a, G, H, mu, L_T, N_out, tau_out, quadrant_out):
    """``min_norm_normal_forces`` and ``torques_at`` over samples.

    Inputs ``a (S, 6)``, ``G, H (S, 6, 2)``; outputs ``N_out (S, 2)``, ``tau_out (S, 6)``,
    ``quadrant_out (S,)``.
    """
    for n in range(a.shape[0]):
        quadrant_out[n] = min_norm_normal_forces(a[n], G[n], H[n], mu, L_T, N_out[n])
        torques_at(a[n], G[n], H[n], mu, N_out[n], tau_out[n])


def min_norm(
    a: np.ndarray, G: np.ndarray, H: np.ndarray, mu: float, weight: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact minimum-(weighted-)norm torques with HKP friction over samples.

    Args:
        a: ``(S, 6)`` torques at zero normal force (the 6RSS torques, N*m).
        G: ``(S, 6, 2)`` torques per unit normal force of each condyle.
        H: ``(S, 6, 2)`` torques per unit friction magnitude ``mu |N_k|`` of each condyle.
        mu: Coulomb coefficient (``0``: today's minimum norm, Eq. 38).
        weight: ``(6, 6)`` symmetric positive-definite ``W`` of ``tau_dyn^T W tau_dyn`` (None:
            the identity).

    Returns:
        ``tau_dyn (S, 6)``, ``N (S, 2)`` and the winning quadrant index ``(S,)`` (rows of
        ``QUADRANTS``).
    """
    a = np.ascontiguousarray(a, dtype=float)
    G = np.ascontiguousarray(G, dtype=float)
    H = np.ascontiguousarray(H, dtype=float)
    L_T = np.eye(6) if weight is None else np.ascontiguousarray(np.linalg.cholesky(weight).T)
    S = a.shape[0]
    N, tau, quadrant = np.empty((S, 2)), np.empty((S, 6)), np.empty(S, dtype=np.int64)
    min_norm_batch(a, G, H, float(mu), L_T, N, tau, quadrant)
    return tau, N, quadrant


@kernel(error_model="python")
def coupled_normal_forces(N0, D, N):
    """The exact solution ``N (2,)`` of ``N = N0 + D |N|`` (``D (2, 2)``, ``mu`` included).

    The forward dynamics with HKP friction (both simulation plants): on the sign quadrant ``s``
    the equation is linear, ``(I - D diag(s)) N = N0``; the answer is the solution that has its
    quadrant's signs, searched from the signs of ``N0`` and then in ``QUADRANTS`` order. With
    ``|D|_inf < 1`` the map ``N -> N0 + D |N|`` is a contraction, so exactly one exists; a force
    at zero may miss its sign by rounding, so the least violation wins if none is exact.

    Args:
        N0: the normal forces without condyle friction ``(2,)`` (N).
        D: their change per unit friction magnitude ``|N_k|``, times ``mu`` ``(2, 2)``.
        N: ``(2,)`` output (N).

    Returns:
        0, or -1 (``N`` untouched) where ``|D|_inf >= 1`` (no unique solution).
    """
    if not max(abs(D[0, 0]) + abs(D[0, 1]), abs(D[1, 0]) + abs(D[1, 1])) < 1.0:
        return -1
    f0 = -1.0 if N0[0] < 0.0 else 1.0
    f1 = -1.0 if N0[1] < 0.0 else 1.0
    best = np.inf
    for c in range(5):  # the first quadrant, then the others in order
        if c == 0:
            s0, s1 = f0, f1
        else:
            s0, s1 = QUADRANTS[c - 1, 0], QUADRANTS[c - 1, 1]
            if s0 == f0 and s1 == f1:
                continue
        a00, a01 = 1.0 - D[0, 0] * s0, -D[0, 1] * s1
        a10, a11 = -D[1, 0] * s0, 1.0 - D[1, 1] * s1
        det = a00 * a11 - a01 * a10
        n0 = (a11 * N0[0] - a01 * N0[1]) / det
        n1 = (a00 * N0[1] - a10 * N0[0]) / det
        violation = max(-s0 * n0, -s1 * n1, 0.0)
        if violation < best:
            best = violation
            N[0], N[1] = n0, n1
            if violation == 0.0:
                return 0
    return 0


@kernel(error_model="python")
def slip_direction_batch(v, v_s, out):
    """``slip_direction`` of every row: velocities ``v (n, 3)`` into ``out (n, 3)``."""
    for n in range(v.shape[0]):
        slip_direction(v[n], v_s, out[n])
