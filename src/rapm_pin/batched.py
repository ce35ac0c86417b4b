"""Small dense linear algebra vectorised over a leading sample axis.

``numpy.linalg`` calls LAPACK once per small matrix, which dominates for thousands of 4x4 or
6x6 systems. These routines move the sample axis last (so that every matrix entry is one
contiguous vector over the samples), loop over the small matrix dimension only, and do every
elementary operation on all samples at once.
"""

from __future__ import annotations

import numpy as np


def _soa(A: np.ndarray) -> np.ndarray:
    """``(N, ...)`` -> contiguous ``(..., N)``."""
    return np.ascontiguousarray(np.moveaxis(A, 0, -1))


def _aos(A: np.ndarray) -> np.ndarray:
    return np.moveaxis(A, -1, 0)


def cholesky(G: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor ``(N, n, n)`` of symmetric positive-definite ``G (N, n, n)``
    (NaN entries where ``G`` is not positive definite)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return _aos(_cholesky_soa(_soa(G)))


def _cholesky_soa(G: np.ndarray) -> np.ndarray:
    n = G.shape[0]
    L = np.zeros_like(G)
    for j in range(n):
        d = G[j, j] - np.einsum("kn,kn->n", L[j, :j], L[j, :j])
        L[j, j] = np.sqrt(d)
        if j + 1 < n:
            L[j + 1 :, j] = (G[j + 1 :, j] - np.einsum("ikn,kn->in", L[j + 1 :, :j], L[j, :j])) / L[j, j]
    return L


def cholesky_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L L^T x = b`` for ``b (N, n)`` or ``(N, n, m)`` given ``L = cholesky(G)``."""
    B = b[..., None] if b.ndim == 2 else b
    with np.errstate(invalid="ignore", divide="ignore"):
        x = _aos(_cholesky_solve_soa(_soa(L), _soa(B)))
    return x[..., 0] if b.ndim == 2 else x


def _cholesky_solve_soa(L: np.ndarray, y: np.ndarray) -> np.ndarray:
    y = np.array(y, dtype=float)  # (n, m, N)
    n = L.shape[0]
    for i in range(n):
        if i:
            y[i] -= np.einsum("kn,kmn->mn", L[i, :i], y[:i])
        y[i] /= L[i, i]
    for i in range(n - 1, -1, -1):
        if i + 1 < n:
            y[i] -= np.einsum("kn,kmn->mn", L[i + 1 :, i], y[i + 1 :])
        y[i] /= L[i, i]
    return y


def spd_cond(G: np.ndarray, L: np.ndarray | None = None, iterations: int = 4) -> np.ndarray:
    """Estimated 2-norm condition numbers of symmetric positive-definite ``G (N, n, n)``:
    ``lambda_max`` by power iteration and ``lambda_min`` by inverse iteration (with the
    Cholesky factor ``L``). Near-singular matrices, where the smallest eigenvalue is well
    separated, are estimated closely; NaN where the factorisation breaks down."""
    L = cholesky(G) if L is None else L
    N, n, _ = G.shape
    v0 = np.broadcast_to(1.0 + 0.37 * np.arange(n) / n, (N, n))
    hi = lo = v0 / np.linalg.norm(v0, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for _ in range(iterations):
            hi = (G @ hi[..., None])[..., 0]
            hi /= np.linalg.norm(hi, axis=1, keepdims=True)
            lo = cholesky_solve(L, lo)
            lo /= np.linalg.norm(lo, axis=1, keepdims=True)
        lam_max = np.einsum("ni,ni->n", hi, (G @ hi[..., None])[..., 0])
        lam_min = np.einsum("ni,ni->n", lo, (G @ lo[..., None])[..., 0])
        return lam_max / lam_min
