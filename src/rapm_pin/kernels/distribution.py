"""Torque distribution kernels on the 2-D null space, solved exactly by enumeration.

Torque distribution kernels on the 2-D null space: ``tau = tau_min + N2 z``, ``lambda =
lambda_min + Lam z`` (see ``rapm_pin.distribution``), solved exactly by enumeration.

In two dimensions a convex QP with linear constraints has its minimiser at the unconstrained
minimum, on one constraint line or at the intersection of two; a 2-variable min-max (an LP in
``(z, t)``) at a vertex where three of the twelve signed torques are equal. Each candidate is a
tiny linear solve and the feasible one with the best objective is exact (no iterations, no
tolerance other than the feasibility test). ProxQP/HiGHS stay as the cross-check in the tests.
"""

from __future__ import annotations

import math

import numpy as np

from .checks import cholesky
from .jit import kernel

#: feasibility tolerance of a candidate, relative to the constraint scale
CANDIDATE_TOL = 1e-12


@kernel
def null_space(J, Q, A, v):
    """Orthonormal null-space basis of ``J^T`` by Householder QR.

    ``Q (m, m)``: the orthogonal factor of a Householder QR of ``J (m, n)``; its last ``m - n``
    columns are an orthonormal basis of the null space of ``J^T`` (``A (m, n)``, ``v (m,)``
    scratch).
    """
    m, n = J.shape
    for i in range(m):
        for j in range(m):
            Q[i, j] = 1.0 if i == j else 0.0
        for j in range(n):  # element by element (jit.kernel)
            A[i, j] = J[i, j]
    for k in range(n):
        s = 0.0
        for i in range(k, m):
            s += A[i, k] * A[i, k]
        alpha = -math.sqrt(s) if A[k, k] >= 0 else math.sqrt(s)
        for i in range(m):
            v[i] = 0.0
        for i in range(k, m):
            v[i] = A[i, k]
        v[k] -= alpha
        vn = 0.0
        for i in range(k, m):
            vn += v[i] * v[i]
        if vn == 0.0:
            continue
        for j in range(k, n):  # A <- (I - 2 v v^T / v^T v) A
            d = 0.0
            for i in range(k, m):
                d += v[i] * A[i, j]
            f = 2.0 * d / vn
            for i in range(k, m):
                A[i, j] -= f * v[i]
        for r in range(m):  # Q <- Q (I - 2 v v^T / v^T v)
            d = 0.0
            for i in range(k, m):
                d += Q[r, i] * v[i]
            f = 2.0 * d / vn
            for i in range(k, m):
                Q[r, i] -= f * v[i]


@kernel
def qp2(H, g, C, u, z, Lh, D):
    """Exact solution of a two-variable convex QP with linear constraints.

    ``min 1/2 z^T H z + g^T z  s.t.  C z <= u`` for ``z (2,)`` and ``C (m, 2)``, exactly:
    with ``H = L L^T`` and ``y = L^T z`` it is the projection of ``y0 = -L^-1 g`` onto a polygon,
    attained at ``y0``, on one edge line or at a vertex (``Lh (2, 2)``, ``D (m, 2)`` scratch).
    Returns False when infeasible.
    """
    m = C.shape[0]
    cholesky(H, Lh)
    # y0 = -L^-1 g ; constraints in y: (C L^-T) y <= u
    y00 = -g[0] / Lh[0, 0]
    y01 = -(g[1] + Lh[1, 0] * y00) / Lh[1, 1]
    scale = 1.0
    for i in range(m):
        d0 = C[i, 0] / Lh[0, 0]  # row of C L^-T: L d^T = c^T
        d1 = (C[i, 1] - Lh[1, 0] * d0) / Lh[1, 1]
        D[i, 0], D[i, 1] = d0, d1
        scale = max(scale, abs(u[i]))
    tol = CANDIDATE_TOL * scale
    best = np.inf
    b0 = b1 = 0.0
    # the candidates: y0, its projections on each line, the vertices of each pair of lines
    for i in range(-1, m):
        for j in range(i, m):
            if i < 0:
                c0, c1 = y00, y01
                if j >= 0:
                    nn = D[j, 0] ** 2 + D[j, 1] ** 2
                    if nn == 0.0:
                        continue
                    t = (D[j, 0] * y00 + D[j, 1] * y01 - u[j]) / nn
                    c0, c1 = y00 - t * D[j, 0], y01 - t * D[j, 1]
            else:
                if j == i:
                    continue
                det = D[i, 0] * D[j, 1] - D[i, 1] * D[j, 0]
                if det == 0.0:
                    continue
                c0 = (u[i] * D[j, 1] - D[i, 1] * u[j]) / det
                c1 = (D[i, 0] * u[j] - u[i] * D[j, 0]) / det
            dist = (c0 - y00) ** 2 + (c1 - y01) ** 2
            if dist >= best:
                continue
            ok = True
            for k in range(m):
                if D[k, 0] * c0 + D[k, 1] * c1 - u[k] > tol:
                    ok = False
                    break
            if ok:
                best, b0, b1 = dist, c0, c1
            if i < 0 and j < 0 and ok:
                break
    if best == np.inf:
        return False
    # z = L^-T y
    z[1] = b1 / Lh[1, 1]
    z[0] = (b0 - Lh[1, 0] * z[1]) / Lh[0, 0]
    return True


@kernel
def min_max(tau_min, N2, z, M, rhs):
    """Exact ``min_z max_i |tau_min + N2 z|_i`` by vertex enumeration.

    ``min_z max_i |tau_min + N2 z|_i`` exactly: the vertex of the LP in ``(z, t)`` where three
    signed torques equal ``t`` with every other one below (``M (3, 3)``, ``rhs (3,)`` scratch).
    Returns the optimal ``t`` (inf when there is none).
    """
    m = tau_min.shape[0]
    best = np.inf
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(tau_min[i]))
    tol = CANDIDATE_TOL * max(scale, 1e-300)
    for a in range(2 * m):
        for b in range(a + 1, 2 * m):
            for c in range(b + 1, 2 * m):
                # s_k (tau_k + n_k . z) = t for the three picked signed rows
                idx = (a, b, c)
                for r in range(3):
                    k = idx[r] % m
                    s = 1.0 if idx[r] < m else -1.0
                    M[r, 0], M[r, 1], M[r, 2] = s * N2[k, 0], s * N2[k, 1], -1.0
                    rhs[r] = -s * tau_min[k]
                det = (
                    M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
                    - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
                    + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])
                )
                if abs(det) < 1e-14:
                    continue
                z0 = (
                    rhs[0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
                    - M[0, 1] * (rhs[1] * M[2, 2] - M[1, 2] * rhs[2])
                    + M[0, 2] * (rhs[1] * M[2, 1] - M[1, 1] * rhs[2])
                ) / det
                z1 = (
                    M[0, 0] * (rhs[1] * M[2, 2] - M[1, 2] * rhs[2])
                    - rhs[0] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
                    + M[0, 2] * (M[1, 0] * rhs[2] - rhs[1] * M[2, 0])
                ) / det
                t = (
                    M[0, 0] * (M[1, 1] * rhs[2] - rhs[1] * M[2, 1])
                    - M[0, 1] * (M[1, 0] * rhs[2] - rhs[1] * M[2, 0])
                    + rhs[0] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])
                ) / det
                if t >= best:
                    continue
                ok = True
                for k in range(m):
                    if abs(tau_min[k] + N2[k, 0] * z0 + N2[k, 1] * z1) > t + tol:
                        ok = False
                        break
                if ok:
                    best = t
                    z[0], z[1] = z0, z1
    return best


@kernel
def hkp_sensitivity(B, J_EE, q_GS, N2, Lam):
    """Change of the HKP forces per unit null-space coordinate.

    ``Lam (2, 2)``: change of the HKP forces per unit ``z`` from ``W_hkp lambda = W - J_EE^T
    diag(1/q_GS) (tau - c)`` (least squares in ``B = W_hkp (6, 2)``).
    """
    a00 = a01 = a11 = 0.0
    for i in range(6):
        a00 += B[i, 0] * B[i, 0]
        a01 += B[i, 0] * B[i, 1]
        a11 += B[i, 1] * B[i, 1]
    det = a00 * a11 - a01 * a01
    for col in range(2):
        b0 = b1 = 0.0
        for i in range(6):
            r = 0.0
            for k in range(6):
                r -= J_EE[k, i] * N2[k, col] / q_GS[k]
            b0 += B[i, 0] * r
            b1 += B[i, 1] * r
        Lam[0, col] = (a11 * b0 - a01 * b1) / det
        Lam[1, col] = (a00 * b1 - a01 * b0) / det


# strategies (the order of rapm_pin.distribution.STRATEGIES)
MIN_NORM, WEIGHTED, MIN_MAX, BOUNDED, COMPRESSIVE_HKP, MIN_HKP_LOAD = 0, 1, 2, 3, 4, 5


@kernel
def distribute(strategy, limit, margin, W, tau, hkp, N2, Lam, z, H, g, C, u, Lh, D, M3, rhs):
    """Move the minimum-norm torques and HKP forces along the null space.

    Move ``tau (6,)`` and ``hkp (2,)`` (minimum norm on entry) along the null space,
    ``tau += N2 z``, ``hkp += Lam z``, for ``strategy`` (see ``rapm_pin.distribution``):
    weighted (``W (6, 6)``), min-max, bounded (``|tau_i| <= limit_i``), compressive-hkp
    (``hkp >= margin``), min-hkp-load (``|tau_i| <= limit_i``). ``z (2,)`` receives the
    coordinates; the rest is scratch (``C``, ``D (12, 2)``, ``u (12,)``). Returns False when
    infeasible (``tau``, ``hkp`` then unchanged).
    """
    z[0] = z[1] = 0.0
    if strategy == MIN_NORM:
        return True
    ok = True
    if strategy == MIN_MAX:
        ok = min_max(tau, N2, z, M3, rhs) < np.inf
    else:
        # objective: |tau|^2 (bounded, compressive-hkp), tau^T W tau (weighted), |hkp|^2
        for a in range(2):
            for b in range(2):
                s = 0.0
                for k in range(6):
                    if strategy == WEIGHTED:
                        for j in range(6):
                            s += N2[k, a] * W[k, j] * N2[j, b]
                    elif strategy == MIN_HKP_LOAD:
                        if k < 2:
                            s += Lam[k, a] * Lam[k, b]
                    else:
                        s += N2[k, a] * N2[k, b]
                H[a, b] = s
            s = 0.0
            for k in range(6):
                if strategy == WEIGHTED:
                    for j in range(6):
                        s += N2[k, a] * W[k, j] * tau[j]
                elif strategy == MIN_HKP_LOAD:
                    if k < 2:
                        s += Lam[k, a] * hkp[k]
                else:
                    s += N2[k, a] * tau[k]
            g[a] = s
        if strategy == WEIGHTED:
            det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
            z[0] = -(H[1, 1] * g[0] - H[0, 1] * g[1]) / det
            z[1] = -(H[0, 0] * g[1] - H[1, 0] * g[0]) / det
        elif strategy == COMPRESSIVE_HKP:  # hkp + Lam z >= margin
            for k in range(2):
                C[k, 0], C[k, 1] = -Lam[k, 0], -Lam[k, 1]
                u[k] = hkp[k] - margin
            ok = qp2(H, g, C[:2], u[:2], z, Lh, D[:2])
        else:  # |tau + N2 z| <= limit
            for k in range(6):
                C[k, 0], C[k, 1] = N2[k, 0], N2[k, 1]
                C[6 + k, 0], C[6 + k, 1] = -N2[k, 0], -N2[k, 1]
                u[k] = limit[k] - tau[k]
                u[6 + k] = limit[k] + tau[k]
            ok = qp2(H, g, C, u, z, Lh, D)
    if not ok:
        z[0] = z[1] = 0.0
        return False
    for k in range(6):
        tau[k] += N2[k, 0] * z[0] + N2[k, 1] * z[1]
    for k in range(2):
        hkp[k] += Lam[k, 0] * z[0] + Lam[k, 1] * z[1]
    return True


# ---------------------------------------------------------------------------------------
# With HKP friction (issue 16): per sign quadrant of the normal forces
# ---------------------------------------------------------------------------------------
#: the sign quadrants of ``(N_L, N_R)`` (the order of ``rapm_pin.friction.QUADRANTS``)
_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))


@kernel
def _max_abs(tau0, Cs, y0, y1):
    """``max_i |tau0_i + Cs_i . y|``."""
    t = 0.0
    for i in range(tau0.shape[0]):
        t = max(t, abs(tau0[i] + Cs[i, 0] * y0 + Cs[i, 1] * y1))
    return t


@kernel
def min_max_face(tau0, Cs, k):
    """Exact ``min_{t >= 0} max_i |tau0_i + Cs[i, k] t|``; returns ``(value, t)``.

    A convex piecewise-linear function of one variable: its minimum on ``t >= 0`` is at ``t = 0``
    or where two signed rows cross.
    """
    m = tau0.shape[0]
    best = _max_abs(tau0, Cs, 0.0, 0.0)
    best_t = 0.0
    for a in range(2 * m):
        for b in range(a + 1, 2 * m):
            sa = 1.0 if a < m else -1.0
            sb = 1.0 if b < m else -1.0
            ia, ib = a % m, b % m
            den = sa * Cs[ia, k] - sb * Cs[ib, k]
            if den == 0.0:
                continue
            t = (sb * tau0[ib] - sa * tau0[ia]) / den
            if not t > 0.0:
                continue
            v = _max_abs(tau0, Cs, t if k == 0 else 0.0, t if k == 1 else 0.0)
            if v < best:
                best, best_t = v, t
    return best, best_t


@kernel
def distribute_friction(
    strategy, limit, margin, a, f, G, Hf, mu, tau, tau_dyn, hkp, Cs, y, H, g, C, u, Lh, D, M3, rhs
):
    """A distribution with HKP friction: the exact optimum over the four sign quadrants.

    The torques the chains need are ``tau_dyn = a + sum_k (G_k N_k + mu |N_k| Hf_k)``; on the
    quadrant ``s`` (``N = s y``, ``y >= 0``) ``tau_dyn = a + Cs y`` with ``Cs_k = s_k G_k +
    mu Hf_k`` is linear, so each strategy is its convex problem in ``y`` with ``y >= 0`` added:
    ``bounded`` (minimum ``|tau_dyn|`` with ``|a + f + Cs y| <= limit``), ``compressive-hkp``
    (minimum ``|tau_dyn|`` with ``s_k y_k >= margin``), ``min-hkp-load`` (minimum ``|y|`` within
    the limits) by ``qp2``; ``min-max`` (minimum ``max |a + f + Cs y|``) by ``min_max`` and, where
    its vertex leaves ``y >= 0``, the faces (``min_max_face``). The best quadrant wins; the limits
    and ``min-max`` act on the delivered torques ``tau = tau_dyn + f``.

    ``tau, tau_dyn, hkp`` hold the minimum-norm solution on entry (kept when infeasible).
    Scratch: ``Cs (6, 2)``, ``y, g (2,)``, ``H, Lh (2, 2)``, ``C, D (14, 2)``, ``u (14,)``,
    ``M3 (3, 3)``, ``rhs (3,)``.

    Args:
        strategy: ``MIN_MAX``, ``BOUNDED``, ``COMPRESSIVE_HKP`` or ``MIN_HKP_LOAD``.
        limit: ``(6,)`` torque limits (N*m).
        margin: the HKP margin (N).
        a: ``(6,)`` torques at ``N = 0``.
        f: ``(6,)`` motor friction.
        G: ``(6, 2)`` torques per unit normal force (``dynamics.friction_basis``).
        Hf: ``(6, 2)`` torques per unit friction magnitude.
        mu: the Coulomb coefficient.
        tau: ``(6,)`` output, the delivered torques.
        tau_dyn: ``(6,)`` output, the chains' torques.
        hkp: ``(2,)`` output, the normal forces.
        Cs: scratch.
        y: scratch.
        H: scratch.
        g: scratch.
        C: scratch.
        u: scratch.
        Lh: scratch.
        D: scratch.
        M3: scratch.
        rhs: scratch.

    Returns:
        The winning quadrant (row of ``rapm_pin.friction.QUADRANTS``), -1 when infeasible
        (outputs then unchanged).
    """
    n = a.shape[0]
    best = np.inf
    winner = -1
    by0 = by1 = 0.0
    for q in range(4):
        s0, s1 = _SIGNS[q]
        for i in range(n):
            Cs[i, 0] = s0 * G[i, 0] + mu * Hf[i, 0]
            Cs[i, 1] = s1 * G[i, 1] + mu * Hf[i, 1]
        for i in range(n):
            tau[i] = a[i] + f[i]  # delivered torques at y = 0 (scratch until the end)
        if strategy == MIN_MAX:
            val = min_max(tau[:n], Cs, y, M3, rhs)
            if not (val < np.inf and y[0] >= 0.0 and y[1] >= 0.0):
                val = np.inf
                for k in range(2):
                    v, t = min_max_face(tau[:n], Cs, k)
                    if v < val:
                        val = v
                        y[0], y[1] = (t, 0.0) if k == 0 else (0.0, t)
        else:
            for r in range(2):
                for c in range(2):
                    h = 0.0
                    for i in range(n):
                        h += Cs[i, r] * Cs[i, c]
                    H[r, c] = h if strategy != MIN_HKP_LOAD else (1.0 if r == c else 0.0)
                gg = 0.0
                for i in range(n):
                    gg += Cs[i, r] * a[i]
                g[r] = gg if strategy != MIN_HKP_LOAD else 0.0
            m = 0
            if strategy == COMPRESSIVE_HKP:  # s_k y_k >= margin
                C[0, 0], C[0, 1], u[0] = -s0, 0.0, -margin
                C[1, 0], C[1, 1], u[1] = 0.0, -s1, -margin
                m = 2
            else:  # |a + f + Cs y| <= limit
                for i in range(n):
                    C[i, 0], C[i, 1] = Cs[i, 0], Cs[i, 1]
                    C[n + i, 0], C[n + i, 1] = -Cs[i, 0], -Cs[i, 1]
                    u[i] = limit[i] - tau[i]
                    u[n + i] = limit[i] + tau[i]
                m = 2 * n
            C[m, 0], C[m, 1], u[m] = -1.0, 0.0, 0.0  # y >= 0
            C[m + 1, 0], C[m + 1, 1], u[m + 1] = 0.0, -1.0, 0.0
            if not qp2(H, g, C[: m + 2], u[: m + 2], y, Lh, D[: m + 2]):
                continue
            if strategy == MIN_HKP_LOAD:
                val = y[0] * y[0] + y[1] * y[1]
            else:
                val = 0.0
                for i in range(n):
                    e = a[i] + Cs[i, 0] * y[0] + Cs[i, 1] * y[1]
                    val += e * e
        if val < best:
            best, winner, by0, by1 = val, q, y[0], y[1]
    if winner < 0:
        for i in range(n):
            tau[i] = tau_dyn[i] + f[i]  # unchanged
        return -1
    s0, s1 = _SIGNS[winner]
    hkp[0], hkp[1] = s0 * by0, s1 * by1
    for i in range(n):
        tau_dyn[i] = (
            a[i]
            + G[i, 0] * hkp[0]
            + G[i, 1] * hkp[1]
            + mu * (abs(hkp[0]) * Hf[i, 0] + abs(hkp[1]) * Hf[i, 1])
        )
        tau[i] = tau_dyn[i] + f[i]
    return winner
