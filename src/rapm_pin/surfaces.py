"""Second-order articular surfaces of the HKPs (issue 26).

Each condyle centre moves on ``Z = f(X, Y) = c0 + c1 X + c2 Y + c3 X^2 + c4 X Y + c5 Y^2`` in
``{S}`` (metres); the paper's plane (Eq. 1) is ``c = [p2, p1, 0, 0, 0, 0]``. This module holds
the surface geometry evaluated with numpy (the Lagrange and Pinocchio methods, the validation,
the drawings); the compiled kernels evaluate the same polynomial per sample
(``kernels.task.surface_terms``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

#: The surface kinds of ``[hkp] surface``.
SURFACES = ("plane", "quadric")
#: Largest tilt of the surface normal from ``+Z`` accepted over the HKP range (deg): a steeper
#: surface makes ``Z = f(X, Y)`` a poor description of a guide and the normal ill defined.
MAX_TILT_DEG = 80.0
#: Smallest accepted ``|det dF/d(Z, gamma)|`` of the parasitic equations relative to its scale.
MIN_PARASITIC_DET = 1e-3


def plane_coefficients(p1: float, p2: float) -> np.ndarray:
    """``(6,)``: the plane ``Z = p1 X + p2`` (Eq. 1) as quadric coefficients.

    Args:
        p1: slope of Eq. (1).
        p2: offset of Eq. (1) (m).

    Returns:
        ``[p2, p1, 0, 0, 0, 0]``.
    """
    return np.array([p2, p1, 0.0, 0.0, 0.0, 0.0])


def height(c: ArrayLike, x: ArrayLike, y: ArrayLike) -> np.ndarray:
    """``f(x, y)`` of the quadric ``c (6,)`` (m).

    Args:
        c: the six coefficients.
        x: X (m), any shape.
        y: Y (m), same shape.

    Returns:
        ``Z`` on the surface (m), the shape of ``x``.
    """
    c = np.asarray(c, float)
    x, y = np.asarray(x, float), np.asarray(y, float)
    return c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y


def gradient(c: ArrayLike, x: ArrayLike, y: ArrayLike) -> np.ndarray:
    """``(..., 2)``: ``[df/dx, df/dy]`` of the quadric ``c (6,)`` at ``(x, y)``.

    Args:
        c: the six coefficients.
        x: X (m), any shape.
        y: Y (m), same shape.

    Returns:
        The gradient, shape ``x.shape + (2,)``.
    """
    c = np.asarray(c, float)
    x, y = np.asarray(x, float), np.asarray(y, float)
    return np.stack([c[1] + 2 * c[3] * x + c[4] * y, c[2] + c[4] * x + 2 * c[5] * y], axis=-1)


def hessian(c: ArrayLike) -> np.ndarray:
    """``(2, 2)``: the (constant) Hessian of ``f``.

    Args:
        c: the six coefficients.

    Returns:
        ``[[2 c3, c4], [c4, 2 c5]]`` (1/m).
    """
    c = np.asarray(c, float)
    return np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])


def unit_normal(c: ArrayLike, x: ArrayLike, y: ArrayLike) -> np.ndarray:
    """``(..., 3)``: the unit normal ``(-f_x, -f_y, 1) / |.|`` (pointing up, HKP forces positive).

    Args:
        c: the six coefficients.
        x: X (m), any shape.
        y: Y (m), same shape.

    Returns:
        Unit normals, shape ``x.shape + (3,)``.
    """
    g = gradient(c, x, y)
    n = np.concatenate([-g, np.ones(g.shape[:-1] + (1,))], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def tangent_plane(c: ArrayLike, x0: float, y0: float) -> tuple[float, float]:
    """``(p1, p2)`` of the plane ``Z = p1 X + p2`` touching the surface at ``(x0, y0)`` along X.

    Args:
        c: the six coefficients (the surface must have ``f_y = 0`` there for an exact tangent
            plane of Eq. 1's form; otherwise only the X slope is matched).
        x0: X of the contact point (m).
        y0: Y of the contact point (m).

    Returns:
        ``(p1, p2)``: ``p1 = f_x(x0, y0)``, ``p2 = f(x0, y0) - p1 x0``.
    """
    p1 = float(gradient(c, x0, y0)[0])
    return p1, float(height(c, x0, y0)) - p1 * x0


def validate(
    quadrics: np.ndarray,
    condyles: np.ndarray,
    x_range: tuple[float, float],
    y_abs_range: tuple[float, float],
    tol: float,
) -> str | None:
    """Why the surfaces cannot carry the condyles, or None.

    Checks, per condyle (left ``Y > 0``, right ``Y < 0``): the home condyle on its surface; the
    normal's tilt below ``MAX_TILT_DEG`` over the HKP range (corners and a grid); and the
    parasitic equations ``F_k(Z, gamma) = 0`` regular along the range (the 2x2 Jacobian
    ``dF/d(Z, gamma)`` at ``gamma = 0`` keeps the sign it has at home and its size relative to
    its scale is above ``MIN_PARASITIC_DET``: no fold, so one solution near the home pose).

    Args:
        quadrics: ``(2, 6)`` coefficients, left and right.
        condyles: ``(2, 3)`` condyle centres in ``{M}`` (= ``{S}`` at home).
        x_range: HKP X limits (m).
        y_abs_range: HKP |Y| limits (m).
        tol: absolute tolerance of the on-surface check (m).

    Returns:
        A message naming the condyle and the point, or None when the surfaces are valid.
    """
    names = ("left", "right")
    for s in range(2):
        t = condyles[s]
        off = t[2] - float(height(quadrics[s], t[0], t[1]))
        if abs(off) > tol:
            return (
                f"{names[s]} condyle at home (X = {t[0]:.6g}, Y = {t[1]:.6g}) is not on its "
                f"surface (off by {off:.3e} m)"
            )
    xs = np.linspace(x_range[0], x_range[1], 9)
    ys = np.linspace(y_abs_range[0], y_abs_range[1], 5)
    max_grad = np.tan(np.radians(MAX_TILT_DEG))
    for s, sign in ((0, 1.0), (1, -1.0)):
        for x in xs:
            for y in ys:
                g = gradient(quadrics[s], x, sign * y)
                if not np.hypot(g[0], g[1]) < max_grad:
                    return (
                        f"{names[s]} condyle surface: normal not well defined at X = {x:.6g}, "
                        f"Y = {sign * y:.6g} m (tilt above {MAX_TILT_DEG:g} deg)"
                    )
    # dF_k/dgamma at gamma = 0 for a pure translation by (dx, 0) of the home pose:
    # F_k = Z + (R t_k)_z - f_k, d/dgamma (R t_k) = (-t_y, t_x, 0), so dF_k/dgamma =
    # f_x t_y - f_y t_x; det [[1, dF_L], [1, dF_R]] = dF_R - dF_L.
    tL, tR = condyles
    det0 = None
    for x in np.concatenate([[tL[0]], xs]):
        dx = x - tL[0]
        gL = gradient(quadrics[0], tL[0] + dx, tL[1])
        gR = gradient(quadrics[1], tR[0] + dx, tR[1])
        dL = gL[0] * tL[1] - gL[1] * tL[0]
        dR = gR[0] * tR[1] - gR[1] * tR[0]
        det = dR - dL
        scale = (np.abs(gL).sum() + np.abs(gR).sum() + 1.0) * max(abs(tL[1]), abs(tL[0]))
        if det0 is None:
            det0 = det
        if abs(det) < MIN_PARASITIC_DET * scale or det * det0 <= 0.0:
            return (
                f"the parasitic equations are singular (no or several solutions Z, gamma) with "
                f"the left condyle at X = {tL[0] + dx:.6g}, Y = {tL[1]:.6g} m and the right at "
                f"X = {tR[0] + dx:.6g}, Y = {tR[1]:.6g} m (det dF/d(Z, gamma) = {det:.3e})"
            )
    return None


def side_y_range(
    y_abs_range: tuple[float, float], side: int, margin: float = 0.0
) -> tuple[float, float]:
    """The Y interval of one condyle's HKP range in ``{S}``, widened by ``margin``.

    Args:
        y_abs_range: HKP |Y| limits (m).
        side: 0 for the left condyle (``Y > 0``), 1 for the right (``Y < 0``).
        margin: widening on each side (m), e.g. the condyle ball's radius.

    Returns:
        ``(y_lo, y_hi)`` (m), ``y_lo < y_hi``.
    """
    lo, hi = y_abs_range[0] - margin, y_abs_range[1] + margin
    return (lo, hi) if side == 0 else (-hi, -lo)


def patch(
    c: ArrayLike,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    offset: float = 0.0,
    n_x: int = 14,
    n_y: int = 5,
) -> tuple[np.ndarray, np.ndarray]:
    """A triangle mesh of the surface ``Z = f(X, Y)`` over a rectangle (the drawings).

    Vertices on an ``n_x`` by ``n_y`` grid of ``(X, Y)``, each moved by ``offset`` along the
    unit normal (``offset`` = the condyle ball's radius draws the guide the ball touches; 0 the
    surface of the condyle centre).

    Args:
        c: the six coefficients.
        x_range: X limits (m).
        y_range: Y limits (m).
        offset: distance along the unit normal (m).
        n_x: grid points along X (>= 2).
        n_y: grid points along Y (>= 2).

    Returns:
        ``vertices (n_x n_y, 3)`` (m, in ``{S}``) and ``faces (2 (n_x - 1)(n_y - 1), 3)``
        (vertex indices, counter-clockwise seen from the normal's side).
    """
    X, Y = np.meshgrid(np.linspace(*x_range, n_x), np.linspace(*y_range, n_y), indexing="ij")
    P = np.stack([X, Y, height(c, X, Y)], axis=-1) + offset * unit_normal(c, X, Y)
    k = np.arange(n_x * n_y).reshape(n_x, n_y)
    a, b, d, e = k[:-1, :-1], k[1:, :-1], k[:-1, 1:], k[1:, 1:]
    faces = np.concatenate([np.stack([a, b, e], -1), np.stack([a, e, d], -1)], axis=0)
    return P.reshape(-1, 3), faces.reshape(-1, 3)
