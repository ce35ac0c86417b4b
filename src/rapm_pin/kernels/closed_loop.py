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

from .checks import cholesky, cholesky_solve, gram, spd_cond_bound
from .dynamics import lu_factor_transpose, lu_solve_factored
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
def add_magnitudes(J, total):
    """``total += |J|`` elementwise (``J, total (m, n)``; contiguous rows: vectorised)."""
    for i in range(J.shape[0]):
        for v in range(J.shape[1]):
            total[i, v] += abs(J[i, v])


@runtime_kernel
def nonzero_pattern(J, total):
    """``total[i, v] = sum_n |J[n, i, v]|``: nonzero (or NaN) where some sample's entry is.

    A sum of magnitudes is zero only when every term is (no cancellation, no underflow of
    positive terms to zero).
    """
    for i in range(total.shape[0]):
        for v in range(total.shape[1]):
            total[i, v] = 0.0
    for n in range(J.shape[0]):
        add_magnitudes(J[n], total)


@kernel
def invert(D, b, out, lu, piv):
    """The inverse of the top-left ``b x b`` of ``D`` into ``out`` (module summary).

    Up to ``3 x 3`` the adjugate over the determinant (LAPACK's call per matrix costs more than
    its arithmetic), beyond LU with partial pivoting (``dynamics.lu_factor_transpose``; ``lu
    (b, b)``, ``piv (b,)`` float scratch).
    Non-finite entries where the matrix is singular.
    """
    if b == 1:
        out[0, 0] = 1.0 / D[0, 0]
    elif b == 2:
        a, c, d, e = D[0, 0], D[0, 1], D[1, 0], D[1, 1]
        scale = 1.0 / (a * e - c * d)  # one division, four products
        out[0, 0], out[0, 1] = e * scale, -c * scale
        out[1, 0], out[1, 1] = -d * scale, a * scale
    elif b == 3:
        # the adjugate's columns: the rows' cross products (r1 x r2, r2 x r0, r0 x r1)
        for k in range(3):
            u, w = (k + 1) % 3, (k + 2) % 3
            out[0, k] = D[u, 1] * D[w, 2] - D[u, 2] * D[w, 1]
            out[1, k] = D[u, 2] * D[w, 0] - D[u, 0] * D[w, 2]
            out[2, k] = D[u, 0] * D[w, 1] - D[u, 1] * D[w, 0]
        scale = 1.0 / (D[0, 0] * out[0, 0] + D[0, 1] * out[1, 0] + D[0, 2] * out[2, 0])
        for i in range(3):
            for k in range(3):
                out[i, k] *= scale
    else:  # D^T x = e_c by dynamics' LU of the transpose: x is row c of D^-1
        D_b, lu_b, piv_b = D[:b, :b], lu[:b, :b], piv[:b]
        lu_factor_transpose(D_b, lu_b, piv_b)
        for c in range(b):
            row = out[c, :b]
            for j in range(b):
                row[j] = 1.0 if j == c else 0.0
            lu_solve_factored(lu_b, piv_b, row)


@runtime_kernel
def inverses(D, out):
    """``invert`` of every matrix of ``D (M, b, b)`` into ``out (M, b, b)``."""
    b = D.shape[1]
    lu, piv = np.empty((b, b)), np.empty(b)
    for n in range(D.shape[0]):
        invert(D[n], b, out[n], lu, piv)


@kernel(fastmath={"reassoc", "nsz"})
def sum_squares(A):
    """``|A|_F^2`` of a 2-D array (reassociated: SIMD, not one chain of additions)."""
    s = 0.0
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            s += A[i, j] * A[i, j]
    return s


@kernel
def block_inverse_sample(
    J, o, sizes, rows, cols, n_earlier, earlier, earlier_rows, inv, D, D_inv, C, T, lu, piv
):
    """``Y = J_o^-1`` of one sample by block forward substitution (``blocks`` module equation).

    ``J (m, n)`` the sample's rows, ``J_o`` its columns ``o``; ``inv (m, m)`` is overwritten.
    Scratch: ``D, D_inv, lu (b_max, b_max)``, ``C, T (b_max, m)``, ``piv (b_max,)``.
    Returns ``|J_o|_F^2 |Y|_F^2`` (NaN or inf where a block is singular), each from the entries
    read or written: the only nonzero ones of the pattern.
    """
    m = inv.shape[0]
    for i in range(m):
        for j in range(m):
            inv[i, j] = 0.0
    size_Jo, size_inv = 0.0, 0.0  # |Y|_F^2 from the entries written (the others are zero)
    for k in range(sizes.shape[0]):
        b, p = sizes[k], n_earlier[k]
        part = 0.0  # a sum per block: short chains of additions
        for i in range(b):
            r = rows[k, i]
            for j in range(b):
                D[i, j] = J[r, o[cols[k, j]]]
                part += D[i, j] * D[i, j]
            for e in range(p):
                C[i, e] = J[r, o[earlier[k, e]]]
                part += C[i, e] * C[i, e]
        size_Jo += part
        invert(D, b, D_inv, lu, piv)
        part = 0.0
        for i in range(b):  # Y[c_k, r_k] = D_k^-1
            for j in range(b):
                inv[cols[k, i], rows[k, j]] = D_inv[i, j]
                part += D_inv[i, j] * D_inv[i, j]
        if p == 0:
            size_inv += part
            continue
        # Y[c_k, r_<k] = -D_k^-1 (J_o[r_k, c_<k] Y[c_<k, r_<k])
        for i in range(b):
            for f in range(p):
                T[i, f] = 0.0
            for e in range(p):
                c, ce = C[i, e], earlier[k, e]
                for f in range(p):
                    T[i, f] += c * inv[ce, earlier_rows[k, f]]
        for i in range(b):
            ci = cols[k, i]
            for f in range(p):
                s = 0.0
                for j in range(b):
                    s += D_inv[i, j] * T[j, f]
                inv[ci, earlier_rows[k, f]] = -s
                part += s * s
        size_inv += part
    return size_Jo * size_inv


@kernel
def task_map_sample(J, inv, t, sizes, rows, cols, n_earlier, earlier_rows, X, J_t):
    """``X = J_o^-1 J_t`` of one sample from its block inverse (``J (m, n)``, ``X (m, k)``).

    Row ``c_k`` of ``J_o^-1`` is nonzero in the columns ``r_k`` and ``r_<k`` only: ``(b + p)
    k`` products a row instead of ``m k``. ``J_t (m, k)`` scratch (the task columns gathered).
    """
    k = t.shape[0]
    for r in range(J.shape[0]):
        for j in range(k):
            J_t[r, j] = J[r, t[j]]
    for K in range(sizes.shape[0]):
        b, p = sizes[K], n_earlier[K]
        for i in range(b):
            c = cols[K, i]
            for j in range(k):
                X[c, j] = 0.0
            for e in range(b + p):
                r = rows[K, e] if e < b else earlier_rows[K, e - b]
                y = inv[c, r]
                for j in range(k):
                    X[c, j] += y * J_t[r, j]


@runtime_kernel
def block_inverses(J, o, t, sizes, rows, cols, n_earlier, earlier, earlier_rows, out):
    """``block_inverse_sample`` and ``task_map_sample`` of every sample of ``J (N, m, n)``.

    ``out = (inv (N, m, m), X (N, m, k), size (N,), total (m, n))``: the inverses, ``J_o^-1
    J_t``, the bounds ``|J_o|_F |J_o^-1|_F`` and the sums over the samples of ``|J|`` (their
    pattern, to check the stages' against: ``nonzero_pattern``), in one pass over ``J``.
    """
    inv, X, size, total = out
    b_max, m = rows.shape[1], inv.shape[1]
    D, D_inv, lu = np.empty((b_max, b_max)), np.empty((b_max, b_max)), np.empty((b_max, b_max))
    C, T, piv = np.empty((b_max, m)), np.empty((b_max, m)), np.empty(b_max)
    J_t = np.empty((m, t.shape[0]))
    for i in range(total.shape[0]):
        for v in range(total.shape[1]):
            total[i, v] = 0.0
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
            C,
            T,
            lu,
            piv,
        )
        size[n] = math.sqrt(size2)
        task_map_sample(J[n], inv[n], t, sizes, rows, cols, n_earlier, earlier_rows, X[n], J_t)
        add_magnitudes(J[n], total)


@kernel
def full_row_rank_certain(J, Jo_inv, limit):
    """Whether ``|J_o^-1|_F |J|_F < limit`` (``rank.certainly_full_row_rank``'s bound).

    ``J (m, nv)`` rows, ``Jo_inv (m, m)`` the inverse of ``m`` of their columns:
    ``s_min(J) >= 1 / |J_o^-1|_F`` and ``s_max(J) <= |J|_F``.
    """
    return math.sqrt(sum_squares(Jo_inv) * sum_squares(J)) < limit


@runtime_kernel
def full_row_rank_certificates(J, Jo_inv, limit, out):
    """``full_row_rank_certain`` of every sample: ``J (N, m, nv)``, ``out (N,)`` booleans."""
    for n in range(J.shape[0]):
        out[n] = full_row_rank_certain(J[n], Jo_inv[n], limit)


@kernel
def task_minimum_norm_sample(
    J, Jo_inv, X, S_t, S_nz, S_val, t, o, B, n, rank_limit, cond_limit, out, G_T, GGt, scratch
):
    """The task minimum norm of sample ``n`` for every right-hand side (``batch`` module).

    ``J (m, nv)``, ``Jo_inv (m, m)``, ``X (m, k)`` of the sample. The actuation matrix ``S (nv,
    na)``: its task rows ``S_t (k, na)`` and its nonzeros ``S_nz (nnz, 3)`` (row, column, index
    of the row in ``o`` or -1) with values ``S_val (nnz,)``. ``B (sets, N, nv)`` the right-hand
    sides; ``out = (tau (sets, N, na), lam (sets, N, m), resid (sets, N))`` (``resid``: max abs
    of ``b - S tau - J^T lambda``). ``G_T (na, k)`` (``G^T``) and ``GGt (k, k)`` are written;
    ``scratch = (Lf (k, k), y (k,), rest (nv,), lam (m,))``. Returns the status: ``CERTIFIED`` when
    ``full_row_rank_certain`` (``rank_limit``) and ``cond(G G^T) (1 + |X|_F^2)``, by
    ``checks.spd_cond_bound``, is below ``cond_limit``; ``UNDECIDED`` when only that bound is
    too loose; else ``DOUBTFUL``.
    """
    tau, lam, resid = out
    Lf, y, rest, lam_n = scratch
    m, nv = J.shape
    na, k = G_T.shape
    for a in range(na):  # G^T = S_t^T - S_o^T X
        for i in range(k):
            G_T[a, i] = S_t[i, a]
    for z in range(S_nz.shape[0]):
        j, a, value = S_nz[z, 2], S_nz[z, 1], S_val[z]
        if j >= 0:
            for i in range(k):
                G_T[a, i] -= X[j, i] * value
    gram(G_T, GGt)
    full_rank = full_row_rank_certain(J, Jo_inv, rank_limit)
    cholesky(GGt, Lf)
    factorised = True
    for i in range(k):
        if not Lf[i, i] > 0.0:
            factorised = False
    status = DOUBTFUL
    if full_rank and factorised and k <= na:
        status = UNDECIDED
        if spd_cond_bound(GGt, Lf, y) * (1.0 + sum_squares(X)) < cond_limit:
            status = CERTIFIED
    for c in range(B.shape[0]):
        b = B[c, n]
        for i in range(k):  # N^T b = b_t - X^T b_o
            y[i] = b[t[i]]
        for j in range(m):
            b_o = b[o[j]]
            for i in range(k):
                y[i] -= X[j, i] * b_o
        cholesky_solve(Lf, y)
        for a in range(na):  # tau = G^T (G G^T)^-1 N^T b
            s = 0.0
            for i in range(k):
                s += G_T[a, i] * y[i]
            tau[c, n, a] = s
        for v in range(nv):  # b - S tau
            rest[v] = b[v]
        for z in range(S_nz.shape[0]):
            rest[S_nz[z, 0]] -= S_val[z] * tau[c, n, S_nz[z, 1]]
        for j in range(m):  # lambda = J_o^-T (b - S tau)_o
            lam_n[j] = 0.0
        for i in range(m):
            r = rest[o[i]]
            for j in range(m):
                lam_n[j] += Jo_inv[i, j] * r
        for j in range(m):
            lam[c, n, j] = lam_n[j]
            for v in range(nv):
                rest[v] -= J[j, v] * lam_n[j]
        r = 0.0
        for v in range(nv):
            r = max_abs(r, rest[v])
        resid[c, n] = r
    return status


@runtime_kernel
def task_minimum_norms(
    J, Jo_inv, X, S_t, S_nz, S_val, t, o, B, rank_limit, cond_limit, out, GGt, status, rates
):
    """``task_minimum_norm_sample`` of every sample (``GGt (N, k, k)``, ``status (N,)``).

    With ``rates = (V (N, nv), A (N, nv), drift (N, m), residuals (2,))`` also the
    ``rate_residuals`` of the states, while each sample's ``J`` is at hand (``V`` with no
    samples: none).
    """
    V, A, drift, residuals = rates
    residuals[0], residuals[1] = 0.0, 0.0
    m, k, na, nv = J.shape[1], t.shape[0], S_t.shape[1], J.shape[2]
    G_T = np.empty((na, k))
    scratch = (np.empty((k, k)), np.empty(k), np.empty(nv), np.empty(m))
    for n in range(J.shape[0]):
        status[n] = task_minimum_norm_sample(
            J[n],
            Jo_inv[n],
            X[n],
            S_t,
            S_nz,
            S_val,
            t,
            o,
            B,
            n,
            rank_limit,
            cond_limit,
            out,
            G_T,
            GGt[n],
            scratch,
        )
        if V.shape[0]:
            rate_residuals(J[n], V[n], A[n], drift[n], residuals)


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
def rate_residuals(J, v, a, drift, out):
    """``out = [max |J v|, max |J a + drift|]``, running maxima over samples (``J (m, nv)``)."""
    for i in range(J.shape[0]):
        jv, ja = 0.0, 0.0
        for k in range(J.shape[1]):
            jv += J[i, k] * v[k]
            ja += J[i, k] * a[k]
        out[0] = max_abs(out[0], jv)
        out[1] = max_abs(out[1], ja + drift[i])
