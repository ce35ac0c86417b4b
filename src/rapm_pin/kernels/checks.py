"""Workspace and conditioning checks of one sample as flags and values (kernels never raise).

Per chain (``chain_flags``): no real crank solution, dead point (the coupler in the plane of the
crank shaft), universal-joint lock of the URDF tree. Per sample: a condyle outside the HKP
plane's limits (``condyle_flags``) and the estimated condition numbers (``spd_cond``).
``rapm_pin.kinematics.workspace`` turns the first flagged sample into a ``WorkspaceError``;
``rapm_pin.online`` into a status code.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel
from .layout import (
    RC,
    T_LEFT,
    T_RIGHT,
    UJ_A,
    X_C,
    X_HI,
    X_LO,
    Y_C,
    Y_HI,
    Y_LO,
    Y_PERP,
    Z_C,
    Z_X_Y,
    L,
)

NO_CRANK_SOLUTION = 1  # chain flag bits
DEAD_POINT = 2
UJOINT_LOCK = 4
CONDYLE_LEFT = 1  # condyle flag bits
CONDYLE_RIGHT = 2

#: ``|cos|`` of the crank-coupler transmission angle above this is a dead point.
DEAD_POINT_COS = 1.0 - 1e-10
#: ``|cos|`` of the angle between a coupler and the first universal-joint axis of the URDF tree
#: below which the tree's universal joint is at gimbal lock.
UJOINT_MIN_SIN = 1e-4
#: Tolerance (m) of the condyle range check.
CONDYLE_TOL = 1e-12


@kernel
def ujoint_sine_cs(C, k, cos_theta, sin_theta, SM):
    """Sine of the angle between coupler ``k`` and its universal-joint axis.

    The axis is the first one ``Y_N`` of the URDF tree's universal joint: home ``Y_N0`` turned by
    the crank angle (given by its cosine and sine) about ``Z_C``.
    """
    # axis(theta) = cos(theta) Y_perp + sin(theta) Z_C x Y_perp + a Z_C
    sm_y = SM[k, 0] * C[k, Y_PERP] + SM[k, 1] * C[k, Y_PERP + 1] + SM[k, 2] * C[k, Y_PERP + 2]
    sm_zy = SM[k, 0] * C[k, Z_X_Y] + SM[k, 1] * C[k, Z_X_Y + 1] + SM[k, 2] * C[k, Z_X_Y + 2]
    sm_z = SM[k, 0] * C[k, Z_C] + SM[k, 1] * C[k, Z_C + 1] + SM[k, 2] * C[k, Z_C + 2]
    cos = (cos_theta * sm_y + sin_theta * sm_zy + C[k, UJ_A] * sm_z) / C[k, L]
    return math.sqrt(max(1.0 - cos * cos, 0.0)) if cos == cos else np.nan


@kernel
def ujoint_sine(C, k, theta, SM):
    """``ujoint_sine_cs`` at the crank angle ``theta``."""
    return ujoint_sine_cs(C, k, math.cos(theta), math.sin(theta), SM)


@kernel
def chain_flags(C, theta, ratio, GS, SM, q_GS, flags, ujoint_sin):
    """Per-chain workspace flags of one sample.

    Flag bits ``flags (6,)`` per chain and ``ujoint_sin (6,)`` (``ujoint_sine_cs``, with the
    crank angle's cosine and sine read off ``G_iS_i``). Returns the OR of the flags.
    """
    out = 0
    dead = (1.0 - DEAD_POINT_COS) ** 2
    for k in range(6):
        f = 0
        if not abs(ratio[k]) <= 1.0:
            f |= NO_CRANK_SOLUTION
        sm2 = SM[k, 0] ** 2 + SM[k, 1] ** 2 + SM[k, 2] ** 2
        gs2 = GS[k, 0] ** 2 + GS[k, 1] ** 2 + GS[k, 2] ** 2
        # |cos| of the transmission angle below 1 - DEAD_POINT_COS, without square roots
        if q_GS[k] ** 2 < dead * (sm2 * gs2):
            f |= DEAD_POINT
        rc = C[k, RC]
        c = (GS[k, 0] * C[k, X_C] + GS[k, 1] * C[k, X_C + 1] + GS[k, 2] * C[k, X_C + 2]) / rc
        sn = (GS[k, 0] * C[k, Y_C] + GS[k, 1] * C[k, Y_C + 1] + GS[k, 2] * C[k, Y_C + 2]) / rc
        s = ujoint_sine_cs(C, k, c, sn, SM)
        ujoint_sin[k] = s
        if s < UJOINT_MIN_SIN:
            f |= UJOINT_LOCK
        flags[k] = f
        out |= f
    return out


@kernel
def condyle_flags(P, p, R, condyles):
    """Condyle positions ``condyles (2, 3)`` (left, right) in ``{S}`` and their flag bits."""
    f = 0
    for s in range(2):
        o = T_LEFT if s == 0 else T_RIGHT
        for i in range(3):
            condyles[s, i] = p[i] + R[i, 0] * P[o] + R[i, 1] * P[o + 1] + R[i, 2] * P[o + 2]
        x, y = condyles[s, 0], abs(condyles[s, 1])
        tol = CONDYLE_TOL
        # written so that a NaN position (a failed parasitic solve on a curved surface) is flagged
        if not (P[X_LO] - tol <= x <= P[X_HI] + tol and P[Y_LO] - tol <= y <= P[Y_HI] + tol):
            f |= CONDYLE_LEFT if s == 0 else CONDYLE_RIGHT
    return f


@kernel
def gram(J, G):
    """``G = J^T J`` ``(n, n)``."""
    m, n = J.shape
    for a in range(n):
        for b in range(a, n):
            s = 0.0
            for i in range(m):
                s += J[i, a] * J[i, b]
            G[a, b] = s
            G[b, a] = s


@kernel
def cholesky(G, Lf):
    """Lower Cholesky factor ``Lf`` of ``G`` (NaN entries where ``G`` is not positive definite)."""
    n = G.shape[0]
    Lf[:] = 0.0
    for j in range(n):
        d = G[j, j]
        for k in range(j):
            d -= Lf[j, k] * Lf[j, k]
        Lf[j, j] = math.sqrt(d) if d >= 0.0 else np.nan
        for i in range(j + 1, n):
            s = G[i, j]
            for k in range(j):
                s -= Lf[i, k] * Lf[j, k]
            Lf[i, j] = s / Lf[j, j] if Lf[j, j] != 0.0 else np.nan


@kernel
def cholesky_solve(Lf, y):
    """Solve ``Lf Lf^T x = y`` in place (``y (n,)``)."""
    n = Lf.shape[0]
    for i in range(n):
        s = y[i]
        for k in range(i):
            s -= Lf[i, k] * y[k]
        y[i] = s / Lf[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= Lf[k, i] * y[k]
        y[i] = s / Lf[i, i]


@kernel
def _normalise(v):
    s = 0.0
    for i in range(v.shape[0]):
        s += v[i] * v[i]
    s = math.sqrt(s)
    for i in range(v.shape[0]):
        v[i] /= s


@kernel
def _matvec(G, v, w):
    n = v.shape[0]
    for i in range(n):
        t = 0.0
        for j in range(n):
            t += G[i, j] * v[j]
        w[i] = t


@kernel
def _rayleigh(G, v, w):
    _matvec(G, v, w)
    q = 0.0
    for i in range(v.shape[0]):
        q += v[i] * w[i]
    return q


@kernel
def spd_cond(G, Lf, hi, lo, w, iterations=4):
    """Estimated 2-norm condition number of a symmetric positive-definite matrix.

    Estimated 2-norm condition number of symmetric positive-definite ``G (n, n)`` given its
    Cholesky factor ``Lf``: ``lambda_max`` by power iteration, ``lambda_min`` by inverse
    iteration (``hi, lo, w (n,)`` are scratch). NaN where the factorisation broke down.
    """
    n = G.shape[0]
    for i in range(n):
        hi[i] = 1.0 + 0.37 * i / n
    _normalise(hi)
    for i in range(n):  # element by element: an array copy needs numba's runtime (jit.kernel)
        lo[i] = hi[i]
    for _ in range(iterations):
        _matvec(G, hi, w)
        for i in range(n):
            hi[i] = w[i]
        _normalise(hi)
        cholesky_solve(Lf, lo)
        _normalise(lo)
    return _rayleigh(G, hi, w) / _rayleigh(G, lo, w)


@kernel
def conditioning(J, G, Lf, hi, lo, w):
    """``cond(J)`` estimated from ``J^T J`` (into ``G``) with its Cholesky factor ``Lf``."""
    gram(J, G)
    cholesky(G, Lf)
    return math.sqrt(spd_cond(G, Lf, hi, lo, w))


@kernel
def spd_cond_bound(G, Lf, x):
    """An upper bound of the 2-norm condition number of SPD ``G`` from its Cholesky factor.

    ``lambda_max <= tr(G)`` and ``1 / lambda_min <= tr(G^-1) = ||Lf^-1||_F^2``, so
    ``cond(G) <= tr(G) ||Lf^-1||_F^2`` (at most ``n^2`` times the true value; NaN where the
    factorisation broke down). A triangular inverse, column by column into ``x (n,)``.
    """
    n = G.shape[0]
    trace = 0.0
    for i in range(n):
        trace += G[i, i]
    frob = 0.0
    for j in range(n):  # column j of Lf^-1: forward substitution of e_j (rows i >= j)
        for i in range(j, n):
            s = 1.0 if i == j else 0.0
            for k in range(j, i):
                s -= Lf[i, k] * x[k]
            x[i] = s / Lf[i, i]
            frob += x[i] * x[i]
    return trace * frob


@kernel
def cond_below(G, Lf, limit, hi, lo, w):
    """Whether ``sqrt(spd_cond(G, Lf))`` (``cond(J)`` for ``G = J^T J``) is below ``limit``.

    Decided by ``spd_cond_bound`` where it suffices (the estimate of ``spd_cond`` never exceeds
    the true value, which never exceeds the bound), else by the estimate itself: the same answer
    as comparing the estimate, for the cost of a triangular inverse on well-conditioned samples.
    """
    if math.sqrt(spd_cond_bound(G, Lf, w) * (1.0 + 1e-9)) < limit:
        return True
    return math.sqrt(spd_cond(G, Lf, hi, lo, w)) < limit


@kernel
def flagged(
    P, C, p, R, theta, ratio, GS, SM, q_GS, J_EE, G, gram_chol, cond_limit, check_J_EE, flags,
    ujoint_sin, condyles, G6, L6, hi, lo, w,
):  # fmt: skip
    """Whether one sample needs a message: the decisions of ``chain_kinematics``' checks.

    A chain flag, a condyle out of range, or ``cond(J_theta1)`` (from its Gram matrix ``G`` and
    factor ``gram_chol``) not below ``cond_limit`` by ``cond_below``; with ``check_J_EE`` also
    ``cond(J_EE)`` (the 6RSS; ``G6, L6 (6, 6)`` scratch). ``flags, ujoint_sin (6,)``,
    ``condyles (2, 3)``, ``hi, lo, w (6,)`` scratch.
    """
    n = G.shape[0]
    if chain_flags(C, theta, ratio, GS, SM, q_GS, flags, ujoint_sin) != 0:
        return True
    if condyle_flags(P, p, R, condyles) != 0:
        return True
    if not cond_below(G, gram_chol, cond_limit, hi[:n], lo[:n], w[:n]):
        return True
    if check_J_EE:
        gram(J_EE, G6)
        cholesky(G6, L6)
        return not cond_below(G6, L6, cond_limit, hi, lo, w)
    return False
