"""Kinematics of the RAPM, vectorised over samples: the one implementation every method calls.

Coordinates
    ``q = [X, Y, alpha, beta]`` (task, Eq. 6); ``x6 = [X, Y, Z, alpha, beta, gamma]`` (full pose,
    the coordinates of the 6RSS counterpart). ``R = Rx(alpha) Ry(beta) Rz(gamma)``.
Twists ``[omega; v]`` and wrenches ``[moment; force]`` are in ``{S}``; the end-effector twist is
the one of its mass centre ``O_M``.

Arrays carry a leading sample axis ``N``; chain quantities a second axis of length 6.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import batched
from .errors import NearSingularWarning, WorkspaceError
from .mechanism import Mechanism, skew

#: ``cond(J_EE)`` or ``cond(J_theta1)`` at or above this is near-singular: a WorkspaceError, or a
#: NearSingularWarning with ``allow_near_singular`` (torque errors grow like cond * data errors).
COND_LIMIT = 1e4
#: At or above this (or where the factorisation fails) the Jacobian is singular: always an error.
COND_HARD_LIMIT = 1e12
#: ``|cos|`` of the crank-coupler transmission angle above this is a dead point.
DEAD_POINT_COS = 1.0 - 1e-10

_I3 = np.eye(3)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (broadcasting); faster than ``np.cross`` on small trailing axes."""
    out = np.empty(np.broadcast_shapes(np.shape(a), np.shape(b)))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.multiply(a1, b2, out=out[..., 0])
    out[..., 0] -= a2 * b1
    np.multiply(a2, b0, out=out[..., 1])
    out[..., 1] -= a0 * b2
    np.multiply(a0, b1, out=out[..., 2])
    out[..., 2] -= a1 * b0
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


# ---------------------------------------------------------------------------------------
# input handling
# ---------------------------------------------------------------------------------------
def as_batch(a, width: int, name: str) -> tuple[np.ndarray, bool]:
    """Return ``a`` as ``(N, width)`` float array and whether the input was a single sample."""
    arr = np.asarray(a, dtype=float)
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {np.shape(a)}")
    return arr, single


def _unbatch(x: np.ndarray, single: bool) -> np.ndarray:
    return x[0] if single else x


# ---------------------------------------------------------------------------------------
# End effector: parasitic motions (Eq. 5) and the 6-D pose
# ---------------------------------------------------------------------------------------
def rotation_xyz(alpha, beta, gamma) -> np.ndarray:
    """``Rx(alpha) Ry(beta) Rz(gamma)`` for arrays of angles, shape ``(..., 3, 3)``."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    cg, sg = np.cos(gamma), np.sin(gamma)
    return np.stack(
        [
            np.stack([cb * cg, -cb * sg, sb], -1),
            np.stack([ca * sg + sa * sb * cg, ca * cg - sa * sb * sg, -sa * cb], -1),
            np.stack([sa * sg - ca * sb * cg, sa * cg + ca * sb * sg, ca * cb], -1),
        ],
        -2,
    )


def angular_velocity_map(alpha, beta) -> np.ndarray:
    """``E`` with ``omega = E [alpha_d, beta_d, gamma_d]``: columns ``e_x, Rx e_y, Rx Ry e_z``."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    one, zero = np.ones_like(alpha), np.zeros_like(alpha)
    e1 = np.stack([one, zero, zero], -1)
    e2 = np.stack([zero, ca, sa], -1)
    e3 = np.stack([sb, -sa * cb, ca * cb], -1)
    return np.stack([e1, e2, e3], -1)


@dataclass(frozen=True)
class Parasitic:
    """``Z(q), gamma(q)`` of Eq. (5) with analytic gradients ``(N, 4)`` and Hessians ``(N, 4, 4)``."""

    Z: np.ndarray
    gamma: np.ndarray
    Z_q: np.ndarray
    gamma_q: np.ndarray
    Z_qq: np.ndarray
    gamma_qq: np.ndarray


def parasitic_derivatives(mech: Mechanism, q: np.ndarray, order: int = 2) -> Parasitic:
    """Eq. (5) and its first and (``order=2``) second derivatives with respect to ``q`` (``(N, 4)``);
    with ``order=1`` the Hessians are None."""
    p1, p2 = mech.hkp.p1, mech.hkp.p2
    tx, tz = mech.hkp.condyle_left[0], mech.hkp.condyle_left[2]
    X, a, b = q[:, 0], q[:, 2], q[:, 3]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    N = q.shape[0]

    # gamma = -atan(u), u = sin(alpha)/d, d = p1 cos(beta) + cos(alpha) sin(beta)
    d = p1 * cb + ca * sb
    d_a, d_b = -sa * sb, -p1 * sb + ca * cb
    d_aa, d_ab, d_bb = -ca * sb, -sa * cb, -d
    i1 = 1.0 / d
    i2 = i1 * i1
    i3 = i2 * i1
    u = sa * i1
    u_a = ca * i1 - sa * d_a * i2
    u_b = -sa * d_b * i2
    w = 1.0 / (1.0 + u * u)
    gamma = -np.arctan(u)
    g_a, g_b = -u_a * w, -u_b * w
    cg, sg = np.cos(gamma), np.sin(gamma)
    f = p1 * (tx * cb * cg + tz * sb) - tx * (sa * sg - ca * sb * cg) - tz * ca * cb
    f_a = -tx * ca * sg - tx * sa * sb * cg + tz * sa * cb
    f_b = -p1 * tx * sb * cg + p1 * tz * cb + tx * ca * cb * cg + tz * ca * sb
    f_g = -p1 * tx * cb * sg - tx * sa * cg - tx * ca * sb * sg
    Z = p1 * X + p2 + f
    Z_a = f_a + f_g * g_a
    Z_b = f_b + f_g * g_b
    zero = np.zeros(N)
    Z_q = np.stack([np.full(N, p1), zero, Z_a, Z_b], -1)
    gamma_q = np.stack([zero, zero, g_a, g_b], -1)
    if order < 2:
        return Parasitic(Z, gamma, Z_q, gamma_q, None, None)
    u_aa = -sa * i1 - 2 * ca * d_a * i2 - sa * d_aa * i2 + 2 * sa * d_a * d_a * i3
    u_ab = -ca * d_b * i2 - sa * d_ab * i2 + 2 * sa * d_a * d_b * i3
    u_bb = -sa * d_bb * i2 + 2 * sa * d_b * d_b * i3
    w2u = 2 * u * w * w
    g_aa = -u_aa * w + w2u * u_a * u_a
    g_ab = -u_ab * w + w2u * u_a * u_b
    g_bb = -u_bb * w + w2u * u_b * u_b

    # Z = p1 X + p2 + f(alpha, beta, gamma), f = (p1 R[0,:] - R[2,:]) . [tx, 0, tz]
    f_aa = tx * sa * sg - tx * ca * sb * cg + tz * ca * cb
    f_ab = -tx * sa * cb * cg - tz * sa * sb
    f_ag = -tx * ca * cg + tx * sa * sb * sg
    f_bb = -p1 * tx * cb * cg - p1 * tz * sb - tx * ca * sb * cg + tz * ca * cb
    f_bg = p1 * tx * sb * sg - tx * ca * cb * sg
    f_gg = -p1 * tx * cb * cg + tx * sa * sg - tx * ca * sb * cg
    Z_aa = f_aa + 2 * f_ag * g_a + f_gg * g_a * g_a + f_g * g_aa
    Z_ab = f_ab + f_ag * g_b + f_bg * g_a + f_gg * g_a * g_b + f_g * g_ab
    Z_bb = f_bb + 2 * f_bg * g_b + f_gg * g_b * g_b + f_g * g_bb
    Z_qq = np.zeros((N, 4, 4))
    gamma_qq = np.zeros((N, 4, 4))
    for H, (haa, hab, hbb) in ((Z_qq, (Z_aa, Z_ab, Z_bb)), (gamma_qq, (g_aa, g_ab, g_bb))):
        H[:, 2, 2], H[:, 2, 3], H[:, 3, 2], H[:, 3, 3] = haa, hab, hab, hbb
    return Parasitic(Z, gamma, Z_q, gamma_q, Z_qq, gamma_qq)


def parasitic(mech: Mechanism, q) -> tuple[np.ndarray, np.ndarray]:
    """``Z, gamma`` (Eq. 5) for ``q`` of shape (4,) or (N, 4)."""
    qb, single = as_batch(q, 4, "q")
    par = parasitic_derivatives(mech, qb, order=1)
    return _unbatch(par.Z, single), _unbatch(par.gamma, single)


def full_pose(mech: Mechanism, q) -> np.ndarray:
    """``x6 = [X, Y, Z, alpha, beta, gamma]`` for task pose(s) ``q``."""
    qb, single = as_batch(q, 4, "q")
    Z, gamma = parasitic(mech, qb)
    return _unbatch(np.column_stack([qb[:, 0], qb[:, 1], Z, qb[:, 2], qb[:, 3], gamma]), single)


# ---------------------------------------------------------------------------------------
# End-effector motion in either coordinate set
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EEMotion:
    """End-effector pose, twist Jacobian and motion for ``n`` generalised coordinates.

    ``A`` maps the coordinate rates to ``t_EE`` (the paper's ``J_EE^-1 Q_GS T_d J_theta1`` for the
    RAPM); ``A_dot`` is its time derivative along the motion, so ``t_EE_dot = A qdd + A_dot qd``.
    """

    x6: np.ndarray  # (N, 6)
    p: np.ndarray  # (N, 3)
    R: np.ndarray  # (N, 3, 3)
    A: np.ndarray  # (N, 6, n)
    Phi_q: np.ndarray  # (N, 6, n): d x6 / d coordinates
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    x6_d: np.ndarray | None = None
    x6_dd: np.ndarray | None = None
    t_EE: np.ndarray | None = None
    t_EE_dot: np.ndarray | None = None
    E: np.ndarray | None = None  # (N, 3, 3) angular velocity map
    E_dot: np.ndarray | None = None
    Phi_q_dot: np.ndarray | None = None

    @cached_property
    def A_dot(self) -> np.ndarray | None:
        """``(N, 6, n)``: time derivative of ``A`` (computed on first use; the DeNOC needs only
        ``t_EE_dot``)."""
        if self.E_dot is None:
            return None
        A_dot = np.zeros(self.A.shape)
        if self.Phi_q_dot is None:  # 6-D coordinates
            A_dot[:, :3, 3:] = self.E_dot
        else:
            A_dot[:, :3] = self.E_dot @ self.Phi_q[:, 3:] + self.E @ self.Phi_q_dot[:, 3:]
            A_dot[:, 3:] = self.Phi_q_dot[:, :3]
        return A_dot

    @property
    def n(self) -> int:
        return self.A.shape[2]


def ee_motion(mech: Mechanism, q, qd=None, qdd=None, *, six_dof: bool = False) -> EEMotion:
    """End-effector motion for the RAPM task coordinates ``q`` (``six_dof=False``, Eqs. 5-6) or
    the 6RSS coordinates ``x6`` (``six_dof=True``). ``qd``/``qdd`` are optional.

    ``A = [[E Phi_ang], [Phi_pos]]`` with ``Phi = d x6/dq`` and ``E`` the angular velocity map, so
    only 3x3 products are formed (no 6x6 ones)."""
    n = 6 if six_dof else 4
    q, _ = as_batch(q, n, "x6" if six_dof else "q")
    N = q.shape[0]
    if six_dof:
        x6 = q
        Phi_q = np.broadcast_to(np.eye(6), (N, 6, 6))
    else:
        par = parasitic_derivatives(mech, q, order=1 if qd is None else 2)
        x6 = np.column_stack([q[:, 0], q[:, 1], par.Z, q[:, 2], q[:, 3], par.gamma])
        Phi_q = np.zeros((N, 6, 4))
        Phi_q[:, 0, 0] = Phi_q[:, 1, 1] = Phi_q[:, 3, 2] = Phi_q[:, 4, 3] = 1.0
        Phi_q[:, 2] = par.Z_q
        Phi_q[:, 5] = par.gamma_q
    E = angular_velocity_map(x6[:, 3], x6[:, 4])
    A = np.zeros((N, 6, n))
    if six_dof:
        A[:, :3, 3:] = E
    else:
        A[:, :3] = E @ Phi_q[:, 3:]
    A[:, 3:] = Phi_q[:, :3]
    R = rotation_xyz(x6[:, 3], x6[:, 4], x6[:, 5])
    p = x6[:, :3].copy()
    if qd is None:
        return EEMotion(x6, p, R, A, Phi_q, E=E)
    qd, _ = as_batch(qd, n, "qd")
    if six_dof:
        x6_d = qd
        Phi_q_dot = None
    else:  # only the Z and gamma rows of Phi depend on q
        x6_d = np.column_stack([qd[:, 0], qd[:, 1], _rowdot(par.Z_q, qd), qd[:, 2], qd[:, 3], _rowdot(par.gamma_q, qd)])
        Phi_q_dot = np.zeros((N, 6, 4))
        Phi_q_dot[:, 2] = (par.Z_qq @ qd[..., None])[..., 0]
        Phi_q_dot[:, 5] = (par.gamma_qq @ qd[..., None])[..., 0]
    E_dot = _E_dot(E, x6_d)
    rates = x6_d[:, 3:, None]
    t_EE = np.concatenate([(E @ rates)[..., 0], x6_d[:, :3]], -1)
    if qdd is None:
        return EEMotion(x6, p, R, A, Phi_q, qd, None, x6_d, None, t_EE, None, E, E_dot, Phi_q_dot)
    qdd, _ = as_batch(qdd, n, "qdd")
    if six_dof:
        x6_dd = qdd
    else:
        x6_dd = np.column_stack([
            qdd[:, 0], qdd[:, 1], _rowdot(par.Z_q, qdd) + _rowdot(Phi_q_dot[:, 2], qd),
            qdd[:, 2], qdd[:, 3], _rowdot(par.gamma_q, qdd) + _rowdot(Phi_q_dot[:, 5], qd),
        ])
    t_EE_dot = np.concatenate([(E @ x6_dd[:, 3:, None] + E_dot @ rates)[..., 0], x6_dd[:, :3]], -1)
    return EEMotion(x6, p, R, A, Phi_q, qd, qdd, x6_d, x6_dd, t_EE, t_EE_dot, E, E_dot, Phi_q_dot)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ni,ni->n", a, b)


def _E_dot(E: np.ndarray, x6_d: np.ndarray) -> np.ndarray:
    """Time derivative of the angular velocity map: ``[0, w1 x e2, (w1 + w2) x e3]``."""
    w1 = E[:, :, 0] * x6_d[:, 3:4]
    w2 = E[:, :, 1] * x6_d[:, 4:5]
    out = np.zeros_like(E)
    out[:, :, 1] = cross(w1, E[:, :, 1])
    out[:, :, 2] = cross(w1 + w2, E[:, :, 2])
    return out


def point_jacobian(motion: EEMotion, r_local: np.ndarray) -> np.ndarray:
    """``(N, 3, n)`` velocity Jacobian of a point fixed on the end effector (``r_local`` in {M})."""
    r = np.einsum("nij,j->ni", motion.R, r_local)
    # v_P = v + omega x r = [-[r]x, I] t_EE
    return -skew(r) @ motion.A[:, :3] + motion.A[:, 3:]


def point_position(motion: EEMotion, r_local: np.ndarray) -> np.ndarray:
    return motion.p + np.einsum("nij,j->ni", motion.R, r_local)


# ---------------------------------------------------------------------------------------
# Chains: inverse kinematics, Eqs. (7)-(20), (25) and their time derivatives
# ---------------------------------------------------------------------------------------
def _crank_home_branch(mech: Mechanism) -> np.ndarray:
    """Sign of ``acos`` in the crank solution that gives ``theta = 0`` at home, per chain."""
    home = ee_motion(mech, np.zeros((1, 4)))
    phi, delta, _ = _crank_angles(mech, home.p, home.R)
    plus = np.abs(_wrap(phi + delta))[0]
    minus = np.abs(_wrap(phi - delta))[0]
    return np.where(plus <= minus, 1.0, -1.0)


def _wrap(x):
    return x - 2 * np.pi * np.round(x / (2 * np.pi))


def attachment_vectors(mech: Mechanism, R: np.ndarray) -> np.ndarray:
    """``(N, 6, 3)``: ``O_M M_i`` in ``{S}``."""
    return np.swapaxes(R @ mech.M_local.T, 1, 2)


def _crank_angles(mech: Mechanism, p, R, r_M=None):
    """``a cos(theta) + b sin(theta) = c`` per chain: returns ``phi = atan2(b, a)``,
    ``delta = acos(c / rho)`` (NaN where no real solution) and ``c / rho``."""
    r_M = attachment_vectors(mech, R) if r_M is None else r_M
    d = p[:, None, :] + r_M - mech.G
    X_C, Y_C = mech.R_C0[:, :, 0], mech.R_C0[:, :, 1]
    a = dot(d, X_C)
    b = dot(d, Y_C)
    rc, L = mech.crank_radius, mech.coupler_length
    c = (dot(d, d) + rc * rc - L * L) / (2 * rc)
    ratio = c / np.hypot(a, b)
    with np.errstate(invalid="ignore"):
        delta = np.arccos(ratio)
    return np.arctan2(b, a), delta, ratio


@dataclass(frozen=True)
class ChainKinematics:
    """Configuration, velocity and acceleration of the six chains (paper names, Eqs. 9-25).

    Shapes: ``(N, 6)`` scalars per chain, ``(N, 6, 3)`` vectors, ``(N, 6, r, c)`` per-chain blocks.
    """

    motion: EEMotion
    theta: np.ndarray
    GS: np.ndarray  # G_i -> S_i
    r_M: np.ndarray  # O_M -> M_i
    SM: np.ndarray  # S_i -> M_i
    q_GS: np.ndarray  # (N, 6): the diagonal of Q_GS T_d, S_iM_i . (Z_Ci x G_iS_i)  (Eq. 19)
    J_EE: np.ndarray  # (N, 6, 6)   (Eq. 19)
    J_theta1: np.ndarray  # (N, 6, n)  (Eq. 25)
    theta_d: np.ndarray | None = None
    theta_dd: np.ndarray | None = None
    V_S: np.ndarray | None = None
    V_M: np.ndarray | None = None
    A_S: np.ndarray | None = None  # (N, 6, 3) acceleration of S_i
    A_M: np.ndarray | None = None  # (N, 6, 3) acceleration of M_i
    gram_chol: np.ndarray | None = None  # (N, n, n) Cholesky factor of J_theta1^T J_theta1
    Z_C: np.ndarray | None = None  # (6, 3) shaft axes
    L: np.ndarray | None = None  # (6,) coupler lengths

    # ---- the paper's matrices (blocks) ---------------------------------------------------
    @property
    def M_1GS(self) -> np.ndarray:
        """``(6, 6)``: per chain, the crank twist per unit ``theta_d``: ``[Z_Ci; 0]`` (Eq. 10)."""
        return np.concatenate([self.Z_C, np.zeros_like(self.Z_C)], axis=1)

    @property
    def M_2GS(self) -> np.ndarray:
        """``(N, 6, 3, 6)``: velocity of S_i from the crank twist, ``[-[G_iS_i]x, E_3]`` (Eq. 11)."""
        return _point_velocity_operator(self.GS)

    @property
    def A_EE(self) -> np.ndarray:
        """``(N, 6, 3, 6)``: velocity of M_i from ``t_EE``, ``[-[O_M M_i]x, E_3]`` (Eq. 12)."""
        return _point_velocity_operator(self.r_M)

    @property
    def B_SM(self) -> np.ndarray:
        """``(N, 6, 3, 3)``: ``[S_iM_i]x / |S_iM_i|^2`` (Eq. 14)."""
        return skew(self.SM) / (self.L**2)[:, None, None]

    @property
    def C_EE(self) -> np.ndarray:
        """``(N, 6, 6, 6)``: ``[B_SM; E/2] A_EE`` (Eq. 16)."""
        return np.concatenate([self.B_SM, np.broadcast_to(0.5 * _I3, self.B_SM.shape)], -2) @ self.A_EE

    @property
    def D_EE(self) -> np.ndarray:
        """``(N, 6, 6, 6)``: ``[-B_SM; E/2] M_2GS`` (Eq. 16)."""
        return np.concatenate([-self.B_SM, np.broadcast_to(0.5 * _I3, self.B_SM.shape)], -2) @ self.M_2GS

    @property
    def Q_GS(self) -> np.ndarray:
        """``(N, 6, 36)``: block diagonal ``diag(S_iM_i^T M_2GS_i)`` (Eq. 19)."""
        rows = np.einsum("nki,nkij->nkj", self.SM, self.M_2GS)
        return _block_diag_rows(rows)

    @property
    def T_d(self) -> np.ndarray:
        """``(36, 6)``: constant block diagonal ``diag(M_1GS_i)`` (Eq. 19)."""
        T_d = np.zeros((36, 6))
        for k in range(6):
            T_d[6 * k : 6 * k + 6, k] = self.M_1GS[k]
        return T_d

    @property
    def K(self) -> np.ndarray:
        """``(N, 6, 6)``: ``J_EE^-1 Q_GS T_d``, so that ``t_EE = K theta_d`` (Eq. 20)."""
        return np.linalg.solve(self.J_EE, np.eye(6) * self.q_GS[:, None, :])



def _point_velocity_operator(r: np.ndarray) -> np.ndarray:
    """``[-[r]x, E_3]`` of shape ``(..., 3, 6)``: velocity of the point ``r`` from a twist."""
    return np.concatenate([-skew(r), np.broadcast_to(_I3, r.shape + (3,))], -1)


def _block_diag_rows(rows: np.ndarray) -> np.ndarray:
    """``(N, 6, 6)`` rows -> ``(N, 6, 36)`` block diagonal."""
    N, k, m = rows.shape
    out = np.zeros((N, k, k * m))
    for i in range(k):
        out[:, i, i * m : (i + 1) * m] = rows[:, i]
    return out


def chain_kinematics(
    mech: Mechanism,
    motion: EEMotion,
    *,
    check: bool = True,
    sample_offset: int = 0,
    theta_hint: np.ndarray | None = None,
    allow_near_singular: bool = False,
) -> ChainKinematics:
    """Crank angles (closed form, home branch), Eqs. (11)-(20) and (25) and, when the motion
    carries velocities/accelerations, ``theta_d`` (Eq. 25) and ``theta_dd``."""
    p, R = motion.p, motion.R
    r_M = attachment_vectors(mech, R)
    phi, delta, ratio = _crank_angles(mech, p, R, r_M)
    if check:
        _raise_first_chain(mech, ~(np.abs(ratio) <= 1.0), sample_offset, lambda n, k: (
            f"no real crank solution (the coupler cannot reach the crank circle, |c/rho| = {abs(ratio[n, k]):.6g} > 1)"))
        check_condyles(mech, motion, sample_offset)
    theta = _wrap(phi + _branch(mech) * delta)
    if theta_hint is not None:
        theta = theta_hint + _wrap(theta - theta_hint)
    GS = crank_vectors(mech, theta)
    SM = p[:, None, :] + r_M - (mech.G + GS)
    Z_x_GS = cross(mech.Z_C, GS)  # velocity of S_i per unit theta_d
    q_GS = dot(SM, Z_x_GS)
    J_EE = np.concatenate([cross(r_M, SM), SM], -1)
    if check:
        _check_dead_points(mech, SM, GS, q_GS, sample_offset)
        _check_universal_joints(mech, theta, SM, sample_offset)
    J_theta1 = (J_EE @ motion.A) / q_GS[..., None]
    gram_chol = (
        check_conditioning(mech, J_EE if motion.n == 6 else None, J_theta1, sample_offset,
                           allow_near_singular=allow_near_singular)
        if check else None
    )
    kw = dict(Z_C=mech.Z_C, L=mech.coupler_length, gram_chol=gram_chol)
    if motion.qd is None:
        return ChainKinematics(motion, theta, GS, r_M, SM, q_GS, J_EE, J_theta1, **kw)
    theta_d = np.einsum("nkj,nj->nk", J_theta1, motion.qd)
    V_S = Z_x_GS * theta_d[..., None]
    omega, v = motion.t_EE[:, None, :3], motion.t_EE[:, None, 3:]
    w_x_r = cross(omega, r_M)
    V_M = v + w_x_r
    if motion.qdd is None:
        return ChainKinematics(motion, theta, GS, r_M, SM, q_GS, J_EE, J_theta1, theta_d, None, V_S, V_M, **kw)
    # d/dt [S_iM_i . (V_M - V_S)] = 0 with A_S = Z_C x GS theta_dd - GS theta_d^2 (GS _|_ Z_C)
    A_M = motion.t_EE_dot[:, None, 3:] + cross(motion.t_EE_dot[:, None, :3], r_M) + cross(omega, w_x_r)
    dV = V_M - V_S
    theta_d2 = theta_d**2
    theta_dd = (dot(dV, dV) + dot(SM, A_M) + dot(SM, GS) * theta_d2) / q_GS
    A_S = Z_x_GS * theta_dd[..., None] - GS * theta_d2[..., None]
    return ChainKinematics(motion, theta, GS, r_M, SM, q_GS, J_EE, J_theta1, theta_d, theta_dd, V_S, V_M, A_S, A_M,
                           **kw)


def _branch(mech: Mechanism) -> np.ndarray:
    """The home branch, computed once per mechanism object (kept in its instance dict)."""
    b = mech.__dict__.get("_crank_branch")
    if b is None:
        b = mech.__dict__["_crank_branch"] = _crank_home_branch(mech)
    return b


def check_condyles(mech: Mechanism, motion: EEMotion, sample_offset: int = 0) -> None:
    """Raise ``WorkspaceError`` for the first sample whose condyle leaves the plane's limits."""
    lo, hi = mech.hkp.x_range
    ylo, yhi = mech.hkp.y_abs_range
    for side, T in zip(("left", "right"), mech.hkp.condyles):
        P = point_position(motion, T)
        tol = 1e-12
        bad = (P[:, 0] < lo - tol) | (P[:, 0] > hi + tol) | (np.abs(P[:, 1]) < ylo - tol) | (np.abs(P[:, 1]) > yhi + tol)
        if np.any(bad):
            n = int(np.argmax(bad))
            raise WorkspaceError(
                f"sample {n + sample_offset}: {side} condyle at X = {P[n, 0]:.6g} m, Y = {P[n, 1]:.6g} m is outside "
                f"hkp.x_range {list(mech.hkp.x_range)} / hkp.y_abs_range {list(mech.hkp.y_abs_range)}",
                n + sample_offset,
            )


def crank_vectors(mech: Mechanism, theta: np.ndarray) -> np.ndarray:
    """``(N, 6, 3)``: ``G_i S_i`` for crank angles ``theta (N, 6)`` (Eq. 9: rotation about ``Z_Ci``)."""
    c, s = np.cos(theta), np.sin(theta)
    return mech.crank_radius[:, None] * (c[..., None] * mech.R_C0[:, :, 0] + s[..., None] * mech.R_C0[:, :, 1])


def _raise_first_chain(mech, bad: np.ndarray, sample_offset: int, reason) -> None:
    """``WorkspaceError`` for the first ``(sample, chain)`` flagged in ``bad (N, 6)``."""
    if np.any(bad):
        n, k = np.argwhere(bad)[0]
        raise WorkspaceError(f"sample {n + sample_offset}: chain {mech.chain_names[k]}: {reason(n, k)}",
                             int(n + sample_offset))


def _check_dead_points(mech, SM, GS, q_GS, sample_offset):
    cos = q_GS / (np.linalg.norm(SM, axis=-1) * np.linalg.norm(GS, axis=-1))
    _raise_first_chain(mech, np.abs(cos) < 1.0 - DEAD_POINT_COS, sample_offset, lambda n, k: (
        f"dead point, the coupler is in the plane of the crank shaft (Q_GS = {q_GS[n, k]:.3e}), theta_d is unbounded"))


#: ``|cos|`` of the angle between a coupler and the first universal-joint axis of the URDF tree
#: below which the tree's universal joint is at gimbal lock.
UJOINT_MIN_SIN = 1e-4


def _check_universal_joints(mech, theta, SM, sample_offset):
    """The URDF tree models the spherical joint at ``S_i`` as a universal joint whose first axis
    is ``Y_Ni`` (home) turning with the crank about ``Z_Ci``; a coupler along that axis locks it."""
    Y0 = mech.R_N0[:, :, 1]  # (6, 3)
    a = np.einsum("ki,ki->k", Y0, mech.Z_C)
    Y_perp = Y0 - a[:, None] * mech.Z_C
    Z_x_Y = np.cross(mech.Z_C, Y_perp)
    # axis(theta) = cos(theta) Y_perp + sin(theta) Z_C x Y_perp + a Z_C (rotation about Z_C)
    cos = (np.cos(theta) * dot(SM, Y_perp) + np.sin(theta) * dot(SM, Z_x_Y) + a * dot(SM, mech.Z_C)) / mech.coupler_length
    sin = np.sqrt(np.clip(1.0 - cos * cos, 0.0, None))
    _raise_first_chain(mech, sin < UJOINT_MIN_SIN, sample_offset, lambda n, k: (
        f"coupler aligned with the universal-joint axis Y_N at S (angle {np.degrees(np.arcsin(sin[n, k])):.3g} deg): "
        f"the URDF tree is at gimbal lock"))


def check_conditioning(mech, J_EE, J_theta1, sample_offset: int = 0, limit: float | None = None, *,
                       allow_near_singular: bool = False) -> np.ndarray:
    """Raise ``WorkspaceError`` where ``J_EE`` is singular or ``J_theta1`` rank deficient.

    ``J_theta1`` (the RAPM's ``theta_d = J_theta1 q_EE_dot``) is always checked; ``J_EE`` only
    where it is inverted (the 6RSS, ``J_EE`` given; pass None to skip): a singular ``J_EE`` in
    a direction the HKPs forbid does not affect the RAPM, and one they allow shows in
    ``J_theta1``. ``cond(J)`` is estimated from the extreme eigenvalues of ``J^T J``
    (``batched.spd_cond``; no SVD per sample). Returns the Cholesky factor of
    ``J_theta1^T J_theta1`` for reuse by the minimum-norm solve (Eq. 38).
    """
    limit = COND_LIMIT if limit is None else limit
    G_t = np.swapaxes(J_theta1, 1, 2) @ J_theta1
    L_t = batched.cholesky(G_t)
    checks = [("J_theta1", G_t, L_t)]
    if J_EE is not None:
        checks.insert(0, ("J_EE", np.swapaxes(J_EE, 1, 2) @ J_EE, None))
    for name, G, L in checks:
        with np.errstate(invalid="ignore"):
            cond = np.sqrt(batched.spd_cond(G, L))
        hard = ~(cond < COND_HARD_LIMIT)
        near = ~(cond < limit)
        bad = hard if allow_near_singular else near
        if np.any(bad):
            n = int(np.argmax(bad))
            what = "singular" if hard[n] else "near-singular"
            lim = COND_HARD_LIMIT if hard[n] else limit
            hint = "" if hard[n] else " (allow_near_singular / --allow-near-singular accepts it with a warning)"
            raise WorkspaceError(
                f"sample {n + sample_offset}: all chains: {name} is {what} (cond = {cond[n]:.3e} >= {lim:.0e}){hint}",
                n + sample_offset,
            )
        if np.any(near):
            idx = np.nonzero(near)[0] + sample_offset
            listed = ", ".join(map(str, idx[:20])) + (" ..." if idx.size > 20 else "")
            warnings.warn(
                f"{name} near-singular (cond >= {limit:.0e}, max {np.nanmax(cond):.3e}) at {idx.size} samples: {listed}",
                NearSingularWarning, stacklevel=3,
            )
    return L_t


def chain_rates_dot(mech: Mechanism, ck: ChainKinematics) -> dict[str, np.ndarray]:
    """Time derivatives (along the motion of ``ck``) of the per-chain blocks of Eqs. (11)-(19)."""
    dV = ck.V_M - ck.V_S
    omega = ck.motion.t_EE[:, :3]
    r_M_d = cross(omega[:, None, :], ck.r_M)
    zeros3 = np.zeros(ck.GS.shape + (3,))
    M_2GS_d = np.concatenate([-skew(ck.V_S), zeros3], -1)
    A_EE_d = np.concatenate([-skew(r_M_d), zeros3], -1)
    B_SM_d = skew(dV) / (mech.coupler_length**2)[:, None, None]
    zero_blk = np.zeros_like(B_SM_d)
    half = np.broadcast_to(0.5 * _I3, B_SM_d.shape)
    C_EE_d = np.concatenate([B_SM_d, zero_blk], -2) @ ck.A_EE + np.concatenate([ck.B_SM, half], -2) @ A_EE_d
    D_EE_d = np.concatenate([-B_SM_d, zero_blk], -2) @ ck.M_2GS + np.concatenate([-ck.B_SM, half], -2) @ M_2GS_d
    q_GS_d = np.einsum("nki,nki->nk", dV, cross(mech.Z_C, ck.GS)) + np.einsum(
        "nki,nki->nk", ck.SM, cross(mech.Z_C, ck.V_S)
    )
    J_EE_d = np.concatenate([cross(r_M_d, ck.SM) + cross(ck.r_M, dV), dV], -1)
    return dict(M_2GS=M_2GS_d, A_EE=A_EE_d, B_SM=B_SM_d, C_EE=C_EE_d, D_EE=D_EE_d, q_GS=q_GS_d, J_EE=J_EE_d)


def J_theta1_dot(mech: Mechanism, ck: ChainKinematics, rates: dict | None = None) -> np.ndarray:
    """``(N, 6, n)``: time derivative of ``J_theta1 = diag(1/q_GS) J_EE A`` along the motion."""
    rates = rates or chain_rates_dot(mech, ck)
    A, A_d = ck.motion.A, ck.motion.A_dot
    num = ck.J_EE @ A
    num_d = rates["J_EE"] @ A + ck.J_EE @ A_d
    return num_d / ck.q_GS[..., None] - num * (rates["q_GS"] / ck.q_GS**2)[..., None]


# ---------------------------------------------------------------------------------------
# Public convenience: inverse and forward kinematics
# ---------------------------------------------------------------------------------------
def inverse_kinematics(mech: Mechanism, q, *, check: bool = True) -> np.ndarray:
    """Closed-form crank angles ``theta(q_EE)`` on the branch continuous with home."""
    qb, single = as_batch(q, 4, "q")
    ck = chain_kinematics(mech, ee_motion(mech, qb), check=check)
    return _unbatch(ck.theta, single)


def incisor_position(mech: Mechanism, q) -> np.ndarray:
    qb, single = as_batch(q, 4, "q")
    return _unbatch(point_position(ee_motion(mech, qb), mech.end_effector.incisor), single)


def loop_residual(mech: Mechanism, motion: EEMotion, theta: np.ndarray):
    """Residual ``(|S_iM_i|^2 - L_i^2) / (2 L_i)`` (m) of the six loops and its Jacobian ``(N, 6, n)``."""
    GS = crank_vectors(mech, theta)
    r_M = attachment_vectors(mech, motion.R)
    SM = motion.p[:, None, :] + r_M - (mech.G + GS)
    L = mech.coupler_length
    res = (np.einsum("nki,nki->nk", SM, SM) - L**2) / (2 * L)
    J_EE = np.concatenate([cross(r_M, SM), SM], -1)
    return res, (J_EE @ motion.A) / L[:, None]


#: Largest loop residual (m) accepted from the forward kinematics: measured (quantised, noisy)
#: encoder angles make the six loop equations slightly inconsistent, so the solution is a
#: least-squares one; a residual beyond this means the angles do not fit the mechanism.
FK_RESIDUAL_LIMIT = 1e-5


def forward_kinematics(
    mech: Mechanism,
    theta,
    q0=None,
    *,
    step_tol: float = 1e-9,
    max_iter: int = 30,
    residual_limit: float = FK_RESIDUAL_LIMIT,
    return_info: bool = False,
):
    """Task pose(s) ``q_EE`` from crank angles: Gauss-Newton on the six loop equations in four
    unknowns (least squares), all samples at once, warm-started from ``q0`` (default home).
    A sample has converged when its step is below ``step_tol`` (Gauss-Newton converges
    quadratically on exact data, so the pose after that step is accurate to ~``step_tol**2``
    times the curvature: 5e-16 on the reference chew); a residual above
    ``residual_limit`` (m) or no convergence raises ``WorkspaceError`` naming the sample."""
    th, single = as_batch(theta, 6, "theta")
    N = th.shape[0]
    q = np.zeros((N, 4)) if q0 is None else np.array(np.broadcast_to(as_batch(q0, 4, "q0")[0], (N, 4)))
    active = np.arange(N)
    iters = np.full(N, max_iter)
    res_norm = np.zeros(N)
    for it in range(max_iter):
        motion = ee_motion(mech, q[active])
        res, J = loop_residual(mech, motion, th[active])
        res_norm[active] = np.max(np.abs(res), axis=1)
        JT = np.swapaxes(J, 1, 2)
        step = np.linalg.solve(JT @ J, (JT @ res[..., None]))[..., 0]  # Gauss-Newton (normal equations)
        q[active] -= step
        done = np.max(np.abs(step), axis=1) < step_tol
        iters[active[done]] = it + 1
        active = active[~done]
        if active.size == 0:
            break
    bad = (res_norm > residual_limit) | (iters >= max_iter)
    if np.any(bad):
        n = int(np.argmax(bad))
        why = "did not converge" if iters[n] >= max_iter else "leaves a loop residual"
        raise WorkspaceError(
            f"sample {n}: forward kinematics {why} (loop residual {res_norm[n]:.3e} m, limit {residual_limit:.0e} m, "
            f"after {iters[n]} Gauss-Newton iterations): the crank angles do not fit the mechanism or are outside "
            f"the workspace",
            n,
        )
    out = _unbatch(q, single)
    if return_info:
        return out, {"iterations": _unbatch(iters, single), "residual": _unbatch(res_norm, single)}
    return out


def coupler_directions(ck: ChainKinematics) -> np.ndarray:
    """``(N, 6, 3)``: unit vectors ``X_Ni`` from ``S_i`` to ``M_i``."""
    return ck.SM / ck.L[:, None]


def coupler_angles(ck: ChainKinematics) -> np.ndarray:
    """``(N, 6, 2)``: the angles ``beta_i, gamma_i`` of ``{N_i}`` (about ``Y`` then ``Z``, no spin,
    Eq. 14): ``X_Ni = Ry(beta_i) Rz(gamma_i) X_S``."""
    x = coupler_directions(ck)
    return np.stack([np.arctan2(-x[..., 2], x[..., 0]), np.arcsin(np.clip(x[..., 1], -1.0, 1.0))], -1)


def universal_angles(mech: Mechanism, ck: ChainKinematics) -> np.ndarray:
    """``(N, 6, 2)``: the universal-joint angles at ``S_i`` of the URDF tree (first about
    ``Y_Ni``, then about the rotated ``Z_Ni``) that point the coupler along ``S_iM_i``."""
    c, s = np.cos(ck.theta), np.sin(ck.theta)
    # crank rotation about Z_C by theta, expressed in {S}: R_C0 Rz(theta) R_C0^T
    N = ck.theta.shape[0]
    Rz = np.zeros((N, 6, 3, 3))
    Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1], Rz[..., 2, 2] = c, -s, s, c, 1.0
    R_u0 = mech.R_C0 @ Rz @ np.swapaxes(mech.R_C0, -1, -2) @ mech.R_N0
    u = np.einsum("nkji,nkj->nki", R_u0, ck.SM / mech.coupler_length[:, None])
    return np.stack([np.arctan2(-u[..., 2], u[..., 0]), np.arcsin(np.clip(u[..., 1], -1.0, 1.0))], -1)


def tree_joint_values(mech: Mechanism, q, *, check: bool = True, six_dof: bool = False, sample_offset: int = 0,
                      allow_near_singular: bool = False) -> dict[str, np.ndarray]:
    """Joint values ``(N,)`` of the URDF tree (see ``rapm_pin.urdf``) that close every loop at
    the task pose(s) ``q`` (or 6-D poses ``x6``): the end-effector joints, cranks and universal joints.
    With ``check`` the workspace checks of ``chain_kinematics`` run on the way."""
    qb, _ = as_batch(q, 6 if six_dof else 4, "x6" if six_dof else "q")
    motion = ee_motion(mech, qb, six_dof=six_dof)
    ck = chain_kinematics(mech, motion, check=check, sample_offset=sample_offset,
                          allow_near_singular=allow_near_singular)
    ua = universal_angles(mech, ck)
    out = {j: motion.x6[:, k] for k, j in enumerate(("PX", "PY", "PZ", "RX", "RY", "RZ"))}
    for k, c in enumerate(mech.chains):
        out[f"{c.name}_crank"] = ck.theta[:, k]
        out[f"{c.name}_u1"] = ua[:, k, 0]
        out[f"{c.name}_u2"] = ua[:, k, 1]
    return out
