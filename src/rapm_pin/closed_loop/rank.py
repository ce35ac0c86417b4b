"""Numerical rank of constraint rows: the one tolerance, the SVD test and a cheaper certificate.

A row of ``J_c`` is dependent when its singular value is below ``RANK_RTOL * s_max`` (a planar
loop closed in 3-D or 6-D has such rows). The SVD decides; where a square block ``J_o`` of the
columns is invertible, ``s_min(J) >= s_min(J_o) >= 1 / |J_o^-1|_F`` and ``s_max(J) <= |J|_F``
certify full row rank without it.
"""

from __future__ import annotations

import numpy as np

#: Singular values of ``J_c`` below ``RANK_RTOL * s_max`` count as dependent rows.
RANK_RTOL = 1e-9


def svd_rank(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The full SVD ``J = U diag(s) V^T`` and the numerical rank of ``J``.

    Args:
        J: ``(m, n)`` matrix (constraint rows, or some of their columns).

    Returns:
        ``U (m, m)``, ``s (min(m, n),)``, ``V^T (n, n)`` and the number of singular values
        above ``RANK_RTOL * s_max`` (0 for an empty or zero matrix).

    """
    u, s, vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    return u, s, vt, rank


def certainly_full_row_rank(J: np.ndarray, Jo_inv: np.ndarray) -> np.ndarray:
    """Whether ``J`` has full row rank with a margin of 10 over ``RANK_RTOL`` (module bound).

    The SVD's rank test keeps every row when ``|J_o^-1|_F |J|_F < 0.1 / RANK_RTOL``.

    Args:
        J: ``(..., m, nv)`` constraint rows (one sample or a batch).
        Jo_inv: ``(..., m, m)`` inverse of ``m`` of its columns (``J_o``).

    Returns:
        ``(...)`` booleans; ``False`` means "not certain", never "rank deficient".

    """
    with np.errstate(over="ignore", invalid="ignore"):
        bound = np.sqrt((Jo_inv**2).sum(axis=(-2, -1)) * (J**2).sum(axis=(-2, -1)))
    return bound < 0.1 / RANK_RTOL


def task_basis(task_v: np.ndarray, other_v: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The basis ``N = [I; -X]`` of the motions: ``v = N v_task`` with ``v_other = -X v_task``.

    ``X = J_o^-1 J_t`` (or its least-squares value) from the rows split into the other and the
    task columns; ``N^T N = I + X^T X``, so ``cond(N^T N) <= 1 + |X|_F^2``.

    Args:
        task_v: ``(k,)`` velocity indices of the task joints.
        other_v: ``(nv - k,)`` the other velocity indices.
        X: ``(..., nv - k, k)``, one per sample or a batch.

    Returns:
        ``(..., nv, k)`` bases.
    """
    k = task_v.size
    N = np.empty(X.shape[:-2] + (task_v.size + other_v.size, k))
    N[..., task_v, :] = np.eye(k)
    N[..., other_v, :] = -X
    return N
