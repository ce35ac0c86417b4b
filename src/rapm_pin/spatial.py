"""Spatial algebra helpers shared by every method: cross products, rotations, twist operators.

Arrays carry leading batch axes; the last axis (or the last two) is the 3-vector (3 x 3 matrix).
Twists are ``[omega; v]`` and wrenches ``[moment; force]`` (the paper's convention).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .kernels import batch

_I3 = np.eye(3)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v]x``: ``skew(a) @ b == a x b``.

    Args:
        v: ``(..., 3)`` vectors.

    Returns:
        ``(..., 3, 3)`` skew-symmetric matrices.
    """
    v = np.asarray(v)
    if v.ndim == 1:  # one vector: a literal is ~5x faster than the stacked form
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    z = np.zeros_like(v[..., 0])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def cross(
    a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None, axis: int = -1
) -> np.ndarray:
    """``a x b`` over one axis (broadcasting); faster than ``np.cross`` on short axes.

    Args:
        a: ``(..., 3)`` vectors (the 3 on ``axis``).
        b: ``(..., 3)`` vectors, broadcastable against ``a``.
        out: array (or view) to write into, not overlapping ``a`` or ``b``; else a new one.
        axis: the vectors' axis, counted from the end (``-2``: the columns of ``(..., 3, n)``
            arrays, each component a contiguous row).

    Returns:
        ``(..., 3)`` cross products (the 3 on ``axis``).
    """
    if out is None:
        out = np.empty(np.broadcast_shapes(np.shape(a), np.shape(b)))
    if axis == -1:
        a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
        b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
        o0, o1, o2 = out[..., 0], out[..., 1], out[..., 2]
    else:
        after = (slice(None),) * (-1 - axis)  # the axes after the vectors'
        a0, a1, a2 = (a[(..., k, *after)] for k in range(3))
        b0, b1, b2 = (b[(..., k, *after)] for k in range(3))
        o0, o1, o2 = (out[(..., k, *after)] for k in range(3))
    np.multiply(a1, b2, out=o0)
    o0 -= a2 * b1
    np.multiply(a2, b0, out=o1)
    o1 -= a0 * b2
    np.multiply(a0, b1, out=o2)
    o2 -= a1 * b0
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a . b`` over the last axis (broadcasting).

    Args:
        a: ``(..., k)`` vectors.
        b: ``(..., k)`` vectors, broadcastable against ``a``.

    Returns:
        ``(...)`` dot products.
    """
    return np.einsum("...i,...i->...", a, b)


def rotation_xyz(alpha: ArrayLike, beta: ArrayLike, gamma: ArrayLike) -> np.ndarray:
    """Eq. (5)'s orientation ``R = Rx(alpha) Ry(beta) Rz(gamma)``.

    Args:
        alpha: angles (rad), any shape; ``beta`` and ``gamma`` broadcast against it.
        beta: angles (rad).
        gamma: angles (rad).

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    a, b, g = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (alpha, beta, gamma)))
    R = np.empty((a.size, 3, 3))
    batch.rotation_xyz(a.ravel(), b.ravel(), g.ravel(), R)
    return R.reshape(a.shape + (3, 3))


def angular_velocity_map(alpha: ArrayLike, beta: ArrayLike) -> np.ndarray:
    """``E`` with ``omega = E [alpha_d, beta_d, gamma_d]``: columns ``e_x, Rx e_y, Rx Ry e_z``.

    Args:
        alpha: angles (rad), any shape; ``beta`` broadcasts against it.
        beta: angles (rad).

    Returns:
        ``(..., 3, 3)`` maps from the XYZ Euler rates to the angular velocity in ``{S}``.
    """
    a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
    E = np.empty((a.size, 3, 3))
    batch.angular_velocity_map(a.ravel(), b.ravel(), E)
    return E.reshape(a.shape + (3, 3))


def point_velocity_operator(r: np.ndarray) -> np.ndarray:
    """``[-[r]x, E_3]``: the velocity of the point at ``r`` from a twist ``[omega; v]``.

    Args:
        r: ``(..., 3)`` point offsets from the twist's reference point.

    Returns:
        ``(..., 3, 6)`` operators.
    """
    return np.concatenate([-skew(r), np.broadcast_to(_I3, r.shape + (3,))], -1)
