"""The generic closed-loop layer's batched algebra, one compiled pass per block of samples.

Of :mod:`rapm_pin.closed_loop.batch` (any closed-loop Pinocchio model, not only the RAPM):

- ``J_o^-1`` by block forward substitution (:mod:`rapm_pin.closed_loop.blocks`): the sparsity
  pattern of the samples, then per sample the diagonal blocks' inverses (closed form up to
  ``3 x 3``, LU with partial pivoting beyond) and the couplings, with the bound
  ``|J_o^-1|_F |J_o|_F`` that judges singularity;
- the task minimum norm (:func:`rapm_pin.closed_loop.batch.task_minimum_norm`): per sample
  ``G = S^T_t - X^T S^T_o``, ``G G^T`` by Cholesky, the rank certificates and the solution
  ``tau = G^T (G G^T)^-1 N^T b``, ``lambda = J_o^-T (b - S^T tau)_o`` for every right-hand side;
- the right-hand sides ``b = M a + h - J_f^T f`` and the velocity and acceleration residuals.

The stages of a block-triangular pattern are packed by block: ``sizes (K,)``, ``rows, cols
(K, b_max)`` (padded), and per block the columns ``earlier (K, m)`` of the blocks it follows
and their rows ``earlier_rows (K, m)`` (``n_earlier (K,)`` of them). Kernels never raise:
a singular block gives non-finite entries, judged by the caller.
"""

from __future__ import annotations

import math

import numpy as np

from .checks import cholesky, cholesky_solve, spd_cond_bound
from .jit import kernel, runtime_kernel

#: task minimum norm status of a sample: the fast formulas are certified
CERTIFIED = 0
#: full row rank certain and ``G G^T`` factorised, but the Cholesky bound of its condition
#: number too loose: its eigenvalues decide (the caller)
UNDECIDED = 1
#: not certain: the SVD path
DOUBTFUL = 2


@kernel
def max_abs(r, x):
    """``max(r, |x|)``, NaN once either is NaN (a NaN residual is never hidden)."""
    a = abs(x)
    return a if a > r or a != a else r


@kernel
def nonzero_pattern(J, o, pattern):
    """``pattern |= J[n, :, o] != 0`` over every sample ``n`` (``pattern (m, m)`` booleans)."""
    N, m = J.shape[0], J.shape[1]
    for n in range(N):
        for i in range(m):
            for j in range(o.shape[0]):
                if J[n, i, o[j]] != 0.0:
                    pattern[i, j] = True


@kernel
def invert(D, b, out, lu, piv):
    """The inverse of the top-left ``b x b`` of ``D`` into ``out`` (module summary).

    Up to ``3 x 3`` the adjugate over the determinant (LAPACK's call per matrix costs more than
    its arithmetic), beyond LU with partial pivoting (``lu (b, b)``, ``piv (b,)`` scratch).
    Non-finite entries where the matrix is singular.
    """
    if b == 1:
        out[0, 0] = 1.0 / D[0, 0]
    elif b == 2:
        a, c, d, e = D[0, 0], D[0, 1], D[1, 0], D[1, 1]
        det = a * e - c * d
        out[0, 0], out[0, 1] = e / det, -c / det
        out[1, 0], out[1, 1] = -d / det, a / det
    elif b == 3:
        # the adjugate's columns: the rows' cross products (r1 x r2, r2 x r0, r0 x r1)
        for k in range(3):
            u, w = (k + 1) % 3, (k + 2) % 3
            out[0, k] = D[u, 1] * D[w, 2] - D[u, 2] * D[w, 1]
            out[1, k] = D[u, 2] * D[w, 0] - D[u, 0] * D[w, 2]
            out[2, k] = D[u, 0] * D[w, 1] - D[u, 1] * D[w, 0]
        det = D[0, 0] * out[0, 0] + D[0, 1] * out[1, 0] + D[0, 2] * out[2, 0]
        for i in range(3):
            for k in range(3):
                out[i, k] /= det
    else:
        for i in range(b):
            piv[i] = i
            for j in range(b):
                lu[i, j] = D[i, j]
        for k in range(b):
            p = k
            for i in range(k + 1, b):
                if abs(lu[i, k]) > abs(lu[p, k]):
                    p = i
            if p != k:
                piv[k], piv[p] = piv[p], piv[k]
                for j in range(b):
                    lu[k, j], lu[p, j] = lu[p, j], lu[k, j]
            for i in range(k + 1, b):
                lu[i, k] /= lu[k, k]
                for j in range(k + 1, b):
                    lu[i, j] -= lu[i, k] * lu[k, j]
        for c in range(b):  # column c of the inverse: L U x = P e_c
            for i in range(b):
                s = 1.0 if piv[i] == c else 0.0
                for j in range(i):
                    s -= lu[i, j] * out[j, c]
                out[i, c] = s
            for i in range(b - 1, -1, -1):
                s = out[i, c]
                for j in range(i + 1, b):
                    s -= lu[i, j] * out[j, c]
                out[i, c] = s / lu[i, i]


@runtime_kernel
def inverses(D, out):
    """``invert`` of every matrix of ``D (M, b, b)`` into ``out (M, b, b)``."""
    b = D.shape[1]
    lu, piv = np.empty((b, b)), np.empty(b, np.int64)
    for n in range(D.shape[0]):
        invert(D[n], b, out[n], lu, piv)


@kernel
def block_inverse_sample(
    J, o, sizes, rows, cols, n_earlier, earlier, earlier_rows, inv, D, D_inv, T, lu, piv
):
    """``Y = J_o^-1`` of one sample by block forward substitution (``blocks`` module equation).

    ``J (m, n)`` the sample's rows, ``J_o`` its columns ``o``; ``inv (m, m)`` is overwritten.
    Scratch: ``D, D_inv, lu (b_max, b_max)``, ``T (b_max, m)``, ``piv (b_max,)``.
    Returns ``|J_o|_F^2 |Y|_F^2`` (NaN or inf where a block is singular).
    """
    m = inv.shape[0]
    for i in range(m):
        for j in range(m):
            inv[i, j] = 0.0
    for k in range(sizes.shape[0]):
        b = sizes[k]
        for i in range(b):
            for j in range(b):
                D[i, j] = J[rows[k, i], o[cols[k, j]]]
        invert(D, b, D_inv, lu, piv)
        for i in range(b):  # Y[c_k, r_k] = D_k^-1
            for j in range(b):
                inv[cols[k, i], rows[k, j]] = D_inv[i, j]
        p = n_earlier[k]
        if p == 0:
            continue
        # Y[c_k, r_<k] = -D_k^-1 (J_o[r_k, c_<k] Y[c_<k, r_<k])
        for i in range(b):
            for f in range(p):
                s = 0.0
                for e in range(p):
                    s += J[rows[k, i], o[earlier[k, e]]] * inv[earlier[k, e], earlier_rows[k, f]]
                T[i, f] = s
        for i in range(b):
            for f in range(p):
                s = 0.0
                for j in range(b):
                    s += D_inv[i, j] * T[j, f]
                inv[cols[k, i], earlier_rows[k, f]] = -s
    size_Jo, size_inv = 0.0, 0.0
    for i in range(m):
        for j in range(m):
            size_Jo += J[i, o[j]] * J[i, o[j]]
            size_inv += inv[i, j] * inv[i, j]
    return size_Jo * size_inv


@runtime_kernel
def block_inverses(J, o, sizes, rows, cols, n_earlier, earlier, earlier_rows, inv, size):
    """``block_inverse_sample`` of every sample of ``J (N, m, n)``.

    Into ``inv (N, m, m)`` and ``size (N,)``, the bounds ``|J_o|_F |J_o^-1|_F``.
    """
    b_max, m = rows.shape[1], inv.shape[1]
    D, D_inv, lu = np.empty((b_max, b_max)), np.empty((b_max, b_max)), np.empty((b_max, b_max))
    T, piv = np.empty((b_max, m)), np.empty(b_max, np.int64)
    for n in range(J.shape[0]):
        size2 = block_inverse_sample(
            J[n],
            o,
            sizes,
            rows,
            cols,
            n_earlier,
            earlier,
            earlier_rows,
            inv[n],
            D,
            D_inv,
            T,
            lu,
            piv,
        )
        size[n] = math.sqrt(size2)


@kernel
def full_row_rank_certain(J, Jo_inv, limit):
    """Whether ``|J_o^-1|_F |J|_F < limit`` (``rank.certainly_full_row_rank``'s bound).

    ``J (m, nv)`` rows, ``Jo_inv (m, m)`` the inverse of ``m`` of their columns:
    ``s_min(J) >= 1 / |J_o^-1|_F`` and ``s_max(J) <= |J|_F``.
    """
    size_J, size_inv = 0.0, 0.0
    for i in range(J.shape[0]):
        for v in range(J.shape[1]):
            size_J += J[i, v] * J[i, v]
        for j in range(Jo_inv.shape[1]):
            size_inv += Jo_inv[i, j] * Jo_inv[i, j]
    return math.sqrt(size_inv * size_J) < limit


@runtime_kernel
def full_row_rank_certificates(J, Jo_inv, limit, out):
    """``full_row_rank_certain`` of every sample: ``J (N, m, nv)``, ``out (N,)`` booleans."""
    for n in range(J.shape[0]):
        out[n] = full_row_rank_certain(J[n], Jo_inv[n], limit)


@kernel
def task_minimum_norm_sample(
    J, Jo_inv, X, S, t, o, B, n, rank_limit, cond_limit, tau, lam, resid, G, GGt, Lf, y, rest
):
    """The task minimum norm of sample ``n`` for every right-hand side (``batch`` module).

    ``J (m, nv)``, ``Jo_inv (m, m)``, ``X (m, k)`` of the sample; ``S (nv, na)`` the actuation
    matrix; ``B (sets, N, nv)`` the right-hand sides, solved into ``tau (sets, N, na)``,
    ``lam (sets, N, m)``, ``resid (sets, N)`` (max abs of ``b - S tau - J^T lambda``).
    ``G (k, na)`` and ``GGt (k, k)`` are written; ``Lf (k, k)``, ``y (k,)``, ``rest (nv,)``
    are scratch. Returns the status: ``CERTIFIED`` when ``|J_o^-1|_F |J|_F < rank_limit``
    (``full_row_rank_certain``) and ``cond(G G^T) (1 + |X|_F^2)``, by
    ``checks.spd_cond_bound``, is below ``cond_limit``; ``UNDECIDED`` when only the bound is too
    loose; else ``DOUBTFUL``.
    """
    m, nv = J.shape
    k, na = G.shape
    for i in range(k):
        for a in range(na):
            s = S[t[i], a]
            for j in range(m):
                s -= X[j, i] * S[o[j], a]
            G[i, a] = s
    for i in range(k):
        for j in range(i, k):
            s = 0.0
            for a in range(na):
                s += G[i, a] * G[j, a]
            GGt[i, j] = s
            GGt[j, i] = s
    size_X = 0.0
    for i in range(m):
        for j in range(k):
            size_X += X[i, j] * X[i, j]
    full_rank = full_row_rank_certain(J, Jo_inv, rank_limit)
    cholesky(GGt, Lf)
    factorised = True
    for i in range(k):
        if not Lf[i, i] > 0.0:
            factorised = False
    status = DOUBTFUL
    if full_rank and factorised and k <= na:
        status = UNDECIDED
        if spd_cond_bound(GGt, Lf, y) * (1.0 + size_X) < cond_limit:
            status = CERTIFIED
    for c in range(B.shape[0]):
        for i in range(k):  # N^T b = b_t - X^T b_o
            s = B[c, n, t[i]]
            for j in range(m):
                s -= X[j, i] * B[c, n, o[j]]
            y[i] = s
        cholesky_solve(Lf, y)
        for a in range(na):  # tau = G^T (G G^T)^-1 N^T b
            s = 0.0
            for i in range(k):
                s += G[i, a] * y[i]
            tau[c, n, a] = s
        for v in range(nv):
            s = B[c, n, v]
            for a in range(na):
                s -= S[v, a] * tau[c, n, a]
            rest[v] = s
        for j in range(m):  # lambda = J_o^-T (b - S tau)_o
            s = 0.0
            for i in range(m):
                s += Jo_inv[i, j] * rest[o[i]]
            lam[c, n, j] = s
        for j in range(m):
            for v in range(nv):
                rest[v] -= J[j, v] * lam[c, n, j]
        r = 0.0
        for v in range(nv):
            r = max_abs(r, rest[v])
        resid[c, n] = r
    return status


@runtime_kernel
def task_minimum_norms(
    J, Jo_inv, X, S, t, o, B, rank_limit, cond_limit, tau, lam, resid, GGt, status
):
    """``task_minimum_norm_sample`` of every sample (``GGt (N, k, k)``, ``status (N,)``)."""
    k, na, nv = t.shape[0], S.shape[1], J.shape[2]
    G, Lf = np.empty((k, na)), np.empty((k, k))
    y, rest = np.empty(k), np.empty(nv)
    for n in range(J.shape[0]):
        status[n] = task_minimum_norm_sample(
            J[n],
            Jo_inv[n],
            X[n],
            S,
            t,
            o,
            B,
            n,
            rank_limit,
            cond_limit,
            tau,
            lam,
            resid,
            G,
            GGt[n],
            Lf,
            y,
            rest,
        )


@kernel
def right_hand_sides(rnea, J_f, F, B):
    """``B[c] = M a + h - sum_i J_f[i]^T F[i, c]`` for every force set ``c``.

    ``rnea (N, nv)``, ``J_f (n_forces, N, 3, nv)`` the force points' linear Jacobians,
    ``F (n_forces, sets, N, 3)`` their forces, ``B (sets, N, nv)``. Each set's sums in the same
    order whatever the number of sets (a set solved alone or stacked: the same numbers).
    """
    sets, N, nv = B.shape
    for c in range(sets):
        for n in range(N):
            for v in range(nv):
                s = rnea[n, v]
                for i in range(J_f.shape[0]):
                    s -= (
                        J_f[i, n, 0, v] * F[i, c, n, 0]
                        + J_f[i, n, 1, v] * F[i, c, n, 1]
                        + J_f[i, n, 2, v] * F[i, c, n, 2]
                    )
                B[c, n, v] = s


@kernel
def rate_residuals(J, V, A, drift, out):
    """``out = [max |J v|, max |J a + drift|]`` over the samples (``J (N, m, nv)``)."""
    velocity, acceleration = 0.0, 0.0
    N, m, nv = J.shape
    for n in range(N):
        for i in range(m):
            jv, ja = 0.0, drift[n, i]
            for v in range(nv):
                jv += J[n, i, v] * V[n, v]
                ja += J[n, i, v] * A[n, v]
            velocity = max_abs(velocity, jv)
            acceleration = max_abs(acceleration, ja)
    out[0], out[1] = velocity, acceleration
