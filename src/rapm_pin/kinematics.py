"""Kinematics of the RAPM over arrays of samples: the numpy interface every method calls.

The numbers come from the compiled per-sample kernels of ``rapm_pin.kernels`` run over the
samples (``kernels.batch``); this module allocates the arrays, wraps them in ``EEMotion`` and
``ChainKinematics`` and turns the kernels' workspace flags into ``WorkspaceError``.

Coordinates
    ``q = [X, Y, alpha, beta]`` (task, Eq. 6); ``x6 = [X, Y, Z, alpha, beta, gamma]`` (full pose,
    the coordinates of the 6RSS counterpart). ``R = Rx(alpha) Ry(beta) Rz(gamma)``.
Twists ``[omega; v]`` and wrenches ``[moment; force]`` are in ``{S}``; the end-effector twist is
the one of its mass centre ``O_M``.

Arrays carry a leading sample axis ``N``; chain quantities a second axis of length 6.

Notation (the paper's symbols; ``n`` = 4 task coordinates, or 6 for the 6RSS):

================  =========  ===================================  ==============
symbol            equation   attribute                            shape
================  =========  ===================================  ==============
Z, gamma          (5)        ``EEMotion.x6[:, 2]``, ``x6[:, 5]``  (N,)
R                 (5)        ``EEMotion.R``                       (N, 3, 3)
t_EE              (20)       ``EEMotion.t_EE`` = ``A q_d``        (N, 6)
A                 (20, 25)   ``EEMotion.A`` (``t_EE = A q_d``)    (N, 6, n)
theta_i           (7-9)      ``ChainKinematics.theta``            (N, 6)
G_iS_i            (9)        ``ChainKinematics.GS``               (N, 6, 3)
O_M M_i           (12)       ``ChainKinematics.r_M``              (N, 6, 3)
S_iM_i            (13)       ``ChainKinematics.SM``               (N, 6, 3)
M_1GS             (10)       ``ChainKinematics.M_1GS``            (6, 6)
M_2GS             (11)       ``ChainKinematics.M_2GS``            (N, 6, 3, 6)
A_EE              (12)       ``ChainKinematics.A_EE``             (N, 6, 3, 6)
B_SM              (14)       ``ChainKinematics.B_SM``             (N, 6, 3, 3)
C_EE, D_EE        (16)       ``ChainKinematics.C_EE``, ``D_EE``   (N, 6, 6, 6)
Q_GS              (19)       ``ChainKinematics.Q_GS``; diagonal   (N, 6, 36);
                             of ``Q_GS T_d``: ``q_GS``            (N, 6)
T_d               (19)       ``ChainKinematics.T_d``              (36, 6)
J_EE              (19)       ``ChainKinematics.J_EE``             (N, 6, 6)
K = J_EE^-1 Q_GS  (20)       ``ChainKinematics.K``                (N, 6, 6)
T_d
J_theta1          (25)       ``ChainKinematics.J_theta1``         (N, 6, n)
theta_d,          (25)       ``ChainKinematics.theta_d``,         (N, 6)
theta_dd                     ``theta_dd``
================  =========  ===================================  ==============
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import NearSingularWarning, WorkspaceError
from .kernels import batch, checks
from .kernels.params import BRANCH, pack
from .mechanism import Mechanism
from .spatial import (  # noqa: F401  (re-exported: kinematics.cross etc. stay public)
    angular_velocity_map,
    cross,
    dot,
    point_velocity_operator,
    rotation_xyz,
    skew,
)

#: ``cond(J_EE)`` or ``cond(J_theta1)`` at or above this is near-singular: a WorkspaceError, or a
#: NearSingularWarning with ``allow_near_singular`` (torque errors grow like cond * data errors).
COND_LIMIT = 1e4
#: At or above this (or where the factorisation fails) the Jacobian is singular: always an error.
COND_HARD_LIMIT = 1e12
#: ``|cos|`` of the crank-coupler transmission angle above this is a dead point.
DEAD_POINT_COS = checks.DEAD_POINT_COS

_I3 = np.eye(3)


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
@dataclass(frozen=True)
class Parasitic:
    """``Z(q), gamma(q)`` of Eq. (5), analytic gradients ``(N, 4)`` and Hessians ``(N, 4, 4)``."""

    Z: np.ndarray
    gamma: np.ndarray
    Z_q: np.ndarray
    gamma_q: np.ndarray
    Z_qq: np.ndarray
    gamma_qq: np.ndarray


def parasitic_derivatives(mech: Mechanism, q: np.ndarray, order: int = 2) -> Parasitic:
    """Eq. (5) and its first and (``order=2``) second derivatives with respect to ``q``.

    ``q`` is ``(N, 4)``; with ``order=1`` the Hessians are None.
    """
    q = np.ascontiguousarray(q, dtype=float)
    N = q.shape[0]
    Z, gamma = np.empty(N), np.empty(N)
    Z_q, gamma_q = np.empty((N, 4)), np.empty((N, 4))
    Z_qq, gamma_qq = np.empty((N, 4, 4)), np.empty((N, 4, 4))
    batch.parasitic(pack(mech).P, q, order, Z, gamma, Z_q, gamma_q, Z_qq, gamma_qq)
    if order < 2:
        return Parasitic(Z, gamma, Z_q, gamma_q, None, None)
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
@dataclass(frozen=True, kw_only=True)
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
        """``(N, 6, n)``: time derivative of ``A``.

        Computed on first use; the DeNOC needs only ``t_EE_dot``.
        """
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
        """Number of generalised coordinates: 4 (RAPM task coordinates) or 6 (6RSS ``x6``)."""
        return self.A.shape[2]


def ee_motion(mech: Mechanism, q, qd=None, qdd=None, *, six_dof: bool = False) -> EEMotion:
    """End-effector motion for the RAPM task coordinates ``q`` or the 6RSS coordinates ``x6``.

    ``six_dof=False``: ``q`` (Eqs. 5-6); ``six_dof=True``: ``x6``. ``qd``/``qdd`` are optional.

    ``A = [[E Phi_ang], [Phi_pos]]`` with ``Phi = d x6/dq`` and ``E`` the angular velocity map
    (kernel ``kernels.task.ee_motion``).
    """
    n = 6 if six_dof else 4
    q, _ = as_batch(q, n, "x6" if six_dof else "q")
    q = np.ascontiguousarray(q)
    N = q.shape[0]
    level = 0
    if qd is not None:
        qd = np.ascontiguousarray(as_batch(qd, n, "qd")[0])
        level = 1
        if qdd is not None:
            qdd = np.ascontiguousarray(as_batch(qdd, n, "qdd")[0])
            level = 2
    N1 = N if level >= 1 else 1
    N2 = N if level >= 2 else 1
    qd_in = qd if level >= 1 else np.zeros((1, n))
    qdd_in = qdd if level >= 2 else np.zeros((1, n))
    x6, R, E = np.empty((N, 6)), np.empty((N, 3, 3)), np.empty((N, 3, 3))
    A, Phi_q = np.empty((N, 6, n)), np.empty((N, 6, n))
    x6_d, t_EE = np.empty((N1, 6)), np.empty((N1, 6))
    E_dot, Phi_q_dot = np.empty((N1, 3, 3)), np.empty((N1, 6, n))
    x6_dd, t_EE_dot = np.empty((N2, 6)), np.empty((N2, 6))
    batch.ee_motion(
        pack(mech).P,
        q,
        qd_in,
        qdd_in,
        level,
        x6,
        R,
        E,
        A,
        Phi_q,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        E_dot,
        Phi_q_dot,
    )
    pose = dict(x6=x6, p=x6[:, :3].copy(), R=R, A=A, Phi_q=Phi_q, E=E)
    if level == 0:
        return EEMotion(**pose)
    rates = dict(qd=qd, x6_d=x6_d, t_EE=t_EE, E_dot=E_dot, Phi_q_dot=None if six_dof else Phi_q_dot)
    if level == 1:
        return EEMotion(**pose, **rates)
    return EEMotion(**pose, **rates, qdd=qdd, x6_dd=x6_dd, t_EE_dot=t_EE_dot)


def point_jacobian(motion: EEMotion, r_local: np.ndarray) -> np.ndarray:
    """``(N, 3, n)`` velocity Jacobian of a point fixed on the end effector (``r_local`` in {M})."""
    r = np.einsum("nij,j->ni", motion.R, r_local)
    # v_P = v + omega x r = [-[r]x, I] t_EE
    return -skew(r) @ motion.A[:, :3] + motion.A[:, 3:]


def point_position(motion: EEMotion, r_local: np.ndarray) -> np.ndarray:
    """``(N, 3)`` position (m, in {S}) of a point fixed on the end effector (``r_local`` in {M})."""
    return motion.p + np.einsum("nij,j->ni", motion.R, r_local)


# ---------------------------------------------------------------------------------------
# Chains: inverse kinematics, Eqs. (7)-(20), (25) and their time derivatives
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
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
    #: (N, 6) ``c / rho`` of each crank's closure ``a cos(theta) + b sin(theta) = c``: a real
    #: crank solution exists where ``|crank_ratio| <= 1`` (the workspace margin of a chain)
    crank_ratio: np.ndarray | None = None

    # ---- the paper's matrices (blocks) ---------------------------------------------------
    @property
    def M_1GS(self) -> np.ndarray:
        """``(6, 6)``: per chain, the crank twist per unit ``theta_d``: ``[Z_Ci; 0]`` (Eq. 10)."""
        return np.concatenate([self.Z_C, np.zeros_like(self.Z_C)], axis=1)

    @property
    def M_2GS(self) -> np.ndarray:
        """``(N, 6, 3, 6)``: velocity of S_i from the crank twist, ``[-[G_iS_i]x, E_3]``, Eq. 11."""
        return point_velocity_operator(self.GS)

    @property
    def A_EE(self) -> np.ndarray:
        """``(N, 6, 3, 6)``: velocity of M_i from ``t_EE``, ``[-[O_M M_i]x, E_3]`` (Eq. 12)."""
        return point_velocity_operator(self.r_M)

    @property
    def B_SM(self) -> np.ndarray:
        """``(N, 6, 3, 3)``: ``[S_iM_i]x / |S_iM_i|^2`` (Eq. 14)."""
        return skew(self.SM) / (self.L**2)[:, None, None]

    @property
    def C_EE(self) -> np.ndarray:
        """``(N, 6, 6, 6)``: ``[B_SM; E/2] A_EE`` (Eq. 16)."""
        return (
            np.concatenate([self.B_SM, np.broadcast_to(0.5 * _I3, self.B_SM.shape)], -2) @ self.A_EE
        )

    @property
    def D_EE(self) -> np.ndarray:
        """``(N, 6, 6, 6)``: ``[-B_SM; E/2] M_2GS`` (Eq. 16)."""
        return (
            np.concatenate([-self.B_SM, np.broadcast_to(0.5 * _I3, self.B_SM.shape)], -2)
            @ self.M_2GS
        )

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
    """Crank angles (closed form, home branch) and the chain quantities of Eqs. (11)-(20), (25).

    When the motion carries velocities/accelerations, also ``theta_d`` (Eq. 25) and
    ``theta_dd`` (kernel ``kernels.chains.chain_kinematics``).

    With ``check`` the workspace checks (``kernels.checks``) raise ``WorkspaceError`` for the
    first sample that fails, in this order: no real crank solution, condyle out of range, dead
    point, universal-joint lock, conditioning (see ``check_conditioning``).
    """
    x6 = np.ascontiguousarray(motion.x6)
    N, n = x6.shape[0], motion.n
    level = 0 if motion.qd is None else (1 if motion.qdd is None else 2)
    N1, N2 = (N if level >= 1 else 1), (N if level >= 2 else 1)
    qd = np.ascontiguousarray(motion.qd) if level >= 1 else np.zeros((1, n))
    t_EE = np.ascontiguousarray(motion.t_EE) if level >= 1 else np.zeros((1, 6))
    t_EE_dot = np.ascontiguousarray(motion.t_EE_dot) if level >= 2 else np.zeros((1, 6))
    use_hint = theta_hint is not None
    hint = (
        np.ascontiguousarray(np.broadcast_to(theta_hint, (N, 6)), dtype=float)
        if use_hint
        else np.zeros((1, 6))
    )
    Nc = N if check else 1
    theta, ratio, q_GS = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6))
    GS, r_M, SM = np.empty((N, 6, 3)), np.empty((N, 6, 3)), np.empty((N, 6, 3))
    J_EE, J_theta1, gram_chol = np.empty((N, 6, 6)), np.empty((N, 6, n)), np.empty((N, n, n))
    theta_d, V_S, V_M = np.empty((N1, 6)), np.empty((N1, 6, 3)), np.empty((N1, 6, 3))
    theta_dd, A_S, A_M = np.empty((N2, 6)), np.empty((N2, 6, 3)), np.empty((N2, 6, 3))
    flags, ujoint_sin = np.zeros((Nc, 6), dtype=np.int64), np.empty((Nc, 6))
    condyle_flags, condyles = np.zeros(Nc, dtype=np.int64), np.empty((Nc, 2, 3))
    cond_J_theta1, cond_J_EE = np.empty(Nc), np.empty(Nc)
    pk = pack(mech)
    batch.chain_kinematics(
        pk.P,
        pk.C,
        x6,
        np.ascontiguousarray(motion.R),
        np.ascontiguousarray(motion.A),
        qd,
        t_EE,
        t_EE_dot,
        level,
        use_hint,
        hint,
        check,
        n == 6,
        theta,
        ratio,
        GS,
        r_M,
        SM,
        q_GS,
        J_EE,
        J_theta1,
        theta_d,
        theta_dd,
        V_S,
        V_M,
        A_S,
        A_M,
        gram_chol,
        flags,
        ujoint_sin,
        condyle_flags,
        condyles,
        cond_J_theta1,
        cond_J_EE,
    )
    if check:
        _raise_workspace(
            mech, flags, ujoint_sin, condyle_flags, condyles, ratio, q_GS, sample_offset
        )
        conds = ([("J_EE", cond_J_EE)] if n == 6 else []) + [("J_theta1", cond_J_theta1)]
        _check_conds(conds, sample_offset, COND_LIMIT, allow_near_singular)
    pose = dict(
        motion=motion,
        theta=theta,
        GS=GS,
        r_M=r_M,
        SM=SM,
        q_GS=q_GS,
        J_EE=J_EE,
        J_theta1=J_theta1,
        Z_C=mech.Z_C,
        L=mech.coupler_length,
        gram_chol=gram_chol if check else None,
        crank_ratio=ratio,
    )
    if level == 0:
        return ChainKinematics(**pose)
    if level == 1:
        return ChainKinematics(**pose, theta_d=theta_d, V_S=V_S, V_M=V_M)
    return ChainKinematics(
        **pose, theta_d=theta_d, V_S=V_S, V_M=V_M, theta_dd=theta_dd, A_S=A_S, A_M=A_M
    )


def _branch(mech: Mechanism) -> np.ndarray:
    """The home branch (sign of ``acos`` per chain), packed once per mechanism object."""
    return pack(mech).C[:, BRANCH]


def _raise_workspace(mech, flags, ujoint_sin, condyle_flags, condyles, ratio, q_GS, sample_offset):
    """``WorkspaceError`` for the first sample flagged by ``kernels.checks``, check by check."""
    _raise_first_chain(
        mech,
        (flags & checks.NO_CRANK_SOLUTION) != 0,
        sample_offset,
        lambda n, k: (
            "no real crank solution (the coupler cannot reach the crank circle, "
            f"|c/rho| = {abs(ratio[n, k]):.6g} > 1)"
        ),
    )
    for side, bit, s in (("left", checks.CONDYLE_LEFT, 0), ("right", checks.CONDYLE_RIGHT, 1)):
        bad = (condyle_flags & bit) != 0
        if np.any(bad):
            n = int(np.argmax(bad))
            P = condyles[:, s]
            raise WorkspaceError(
                f"sample {n + sample_offset}: {side} condyle at X = {P[n, 0]:.6g} m, "
                f"Y = {P[n, 1]:.6g} m is outside "
                f"hkp.x_range {list(mech.hkp.x_range)} / "
                f"hkp.y_abs_range {list(mech.hkp.y_abs_range)}",
                n + sample_offset,
            )
    _raise_first_chain(
        mech,
        (flags & checks.DEAD_POINT) != 0,
        sample_offset,
        lambda n, k: (
            "dead point, the coupler is in the plane of the crank shaft "
            f"(Q_GS = {q_GS[n, k]:.3e}), theta_d is unbounded"
        ),
    )
    _raise_first_chain(
        mech,
        (flags & checks.UJOINT_LOCK) != 0,
        sample_offset,
        lambda n, k: (
            "coupler aligned with the universal-joint axis Y_N at S "
            f"(angle {np.degrees(np.arcsin(ujoint_sin[n, k])):.3g} "
            f"deg): the URDF tree is at gimbal lock"
        ),
    )


def _raise_first_chain(mech, bad: np.ndarray, sample_offset: int, reason) -> None:
    """``WorkspaceError`` for the first ``(sample, chain)`` flagged in ``bad (N, 6)``."""
    if np.any(bad):
        n, k = np.argwhere(bad)[0]
        raise WorkspaceError(
            f"sample {n + sample_offset}: chain {mech.chain_names[k]}: {reason(n, k)}",
            int(n + sample_offset),
        )


#: ``|cos|`` of the angle between a coupler and the first universal-joint axis of the URDF tree
#: below which the tree's universal joint is at gimbal lock.
UJOINT_MIN_SIN = checks.UJOINT_MIN_SIN


def _check_universal_joints(mech, theta, SM, sample_offset):
    """Raise ``WorkspaceError`` where a coupler is along the first universal-joint axis.

    ``SM (N, 6, 3)`` are the couplers, ``theta (N, 6)`` the cranks of the URDF tree
    (``kernels.checks.ujoint_sine``).
    """
    sin = np.empty(np.shape(theta))
    batch.ujoint_sines(
        pack(mech).C,
        np.ascontiguousarray(theta, dtype=float),
        np.ascontiguousarray(SM, dtype=float),
        sin,
    )
    flags = np.where(sin < UJOINT_MIN_SIN, checks.UJOINT_LOCK, 0)
    _raise_workspace(
        mech, flags, sin, np.zeros(len(sin), dtype=np.int64), None, None, None, sample_offset
    )


def check_conditioning(
    mech,
    J_EE,
    J_theta1,
    sample_offset: int = 0,
    limit: float | None = None,
    *,
    allow_near_singular: bool = False,
) -> np.ndarray:
    """Raise ``WorkspaceError`` where ``J_EE`` is singular or ``J_theta1`` rank deficient.

    ``J_theta1`` (the RAPM's ``theta_d = J_theta1 q_EE_dot``) is always checked; ``J_EE`` only
    where it is inverted (the 6RSS, ``J_EE`` given; pass None to skip): a singular ``J_EE`` in
    a direction the HKPs forbid does not affect the RAPM, and one they allow shows in
    ``J_theta1``. ``cond(J)`` is estimated from the extreme eigenvalues of ``J^T J``
    (``kernels.checks.spd_cond``; no SVD per sample). Returns the Cholesky factor of
    ``J_theta1^T J_theta1`` for reuse by the minimum-norm solve (Eq. 38).
    """
    limit = COND_LIMIT if limit is None else limit
    conds = []
    L_t = None
    for name, J in (("J_EE", J_EE), ("J_theta1", J_theta1)):
        if J is None:
            continue
        J = np.ascontiguousarray(J, dtype=float)
        N, n = J.shape[0], J.shape[2]
        G, L, cond = np.empty((N, n, n)), np.empty((N, n, n)), np.empty(N)
        batch.conditioning(J, G, L, cond)
        conds.append((name, cond))
        L_t = L
    _check_conds(conds, sample_offset, limit, allow_near_singular)
    return L_t


def _check_conds(conds, sample_offset, limit, allow_near_singular):
    for name, cond in conds:
        hard = ~(cond < COND_HARD_LIMIT)
        near = ~(cond < limit)
        bad = hard if allow_near_singular else near
        if np.any(bad):
            n = int(np.argmax(bad))
            what = "singular" if hard[n] else "near-singular"
            lim = COND_HARD_LIMIT if hard[n] else limit
            hint = (
                ""
                if hard[n]
                else " (allow_near_singular / --allow-near-singular accepts it with a warning)"
            )
            raise WorkspaceError(
                f"sample {n + sample_offset}: all chains: {name} is {what} "
                f"(cond = {cond[n]:.3e} >= {lim:.0e}){hint}",
                n + sample_offset,
            )
        if np.any(near):
            idx = np.nonzero(near)[0] + sample_offset
            listed = ", ".join(map(str, idx[:20])) + (" ..." if idx.size > 20 else "")
            warnings.warn(
                f"{name} near-singular (cond >= {limit:.0e}, max {np.nanmax(cond):.3e}) "
                f"at {idx.size} samples: {listed}",
                NearSingularWarning,
                stacklevel=4,
            )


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
    C_EE_d = (
        np.concatenate([B_SM_d, zero_blk], -2) @ ck.A_EE
        + np.concatenate([ck.B_SM, half], -2) @ A_EE_d
    )
    D_EE_d = (
        np.concatenate([-B_SM_d, zero_blk], -2) @ ck.M_2GS
        + np.concatenate([-ck.B_SM, half], -2) @ M_2GS_d
    )
    q_GS_d = np.einsum("nki,nki->nk", dV, cross(mech.Z_C, ck.GS)) + np.einsum(
        "nki,nki->nk", ck.SM, cross(mech.Z_C, ck.V_S)
    )
    J_EE_d = np.concatenate([cross(r_M_d, ck.SM) + cross(ck.r_M, dV), dV], -1)
    return dict(
        M_2GS=M_2GS_d, A_EE=A_EE_d, B_SM=B_SM_d, C_EE=C_EE_d, D_EE=D_EE_d, q_GS=q_GS_d, J_EE=J_EE_d
    )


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
    """Incisor position (m, in {S}): ``(3,)`` for one pose ``q (4,)``, ``(N, 3)`` for ``(N, 4)``."""
    qb, single = as_batch(q, 4, "q")
    return _unbatch(point_position(ee_motion(mech, qb), mech.end_effector.incisor), single)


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
    """Task pose(s) ``q_EE`` from crank angles.

    Gauss-Newton on the six loop equations in four unknowns (least squares), all samples at
    once, warm-started from ``q0`` (default home). A sample has converged when its step is below
    ``step_tol`` (Gauss-Newton converges quadratically on exact data, so the pose after that step
    is accurate to ~``step_tol**2`` times the curvature: 5e-16 on the reference chew); a residual
    above ``residual_limit`` (m) or no convergence raises ``WorkspaceError`` naming the sample.
    """
    th, single = as_batch(theta, 6, "theta")
    th = np.ascontiguousarray(th)
    N = th.shape[0]
    q = (
        np.zeros((N, 4))
        if q0 is None
        else np.array(np.broadcast_to(as_batch(q0, 4, "q0")[0], (N, 4)))
    )
    iters = np.empty(N, dtype=np.int64)
    res_norm = np.empty(N)
    pk = pack(mech)
    batch.forward_kinematics(pk.P, pk.C, th, q, step_tol, max_iter, iters, res_norm)
    bad = (res_norm > residual_limit) | (iters >= max_iter)
    if np.any(bad):
        n = int(np.argmax(bad))
        why = "did not converge" if iters[n] >= max_iter else "leaves a loop residual"
        raise WorkspaceError(
            f"sample {n}: forward kinematics {why} (loop residual {res_norm[n]:.3e} m, "
            f"limit {residual_limit:.0e} m, "
            f"after {iters[n]} Gauss-Newton iterations): "
            "the crank angles do not fit the mechanism or are outside "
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
    """``(N, 6, 2)``: the angles ``beta_i, gamma_i`` of ``{N_i}``.

    About ``Y`` then ``Z``, no spin (Eq. 14): ``X_Ni = Ry(beta_i) Rz(gamma_i) X_S``.
    """
    x = coupler_directions(ck)
    return np.stack(
        [np.arctan2(-x[..., 2], x[..., 0]), np.arcsin(np.clip(x[..., 1], -1.0, 1.0))], -1
    )


def universal_angles(mech: Mechanism, ck: ChainKinematics) -> np.ndarray:
    """``(N, 6, 2)``: the universal-joint angles at ``S_i`` of the URDF tree.

    First about ``Y_Ni``, then about the rotated ``Z_Ni``: they point the coupler along
    ``S_iM_i``.
    """
    c, s = np.cos(ck.theta), np.sin(ck.theta)
    # crank rotation about Z_C by theta, expressed in {S}: R_C0 Rz(theta) R_C0^T
    N = ck.theta.shape[0]
    Rz = np.zeros((N, 6, 3, 3))
    Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1], Rz[..., 2, 2] = c, -s, s, c, 1.0
    R_u0 = mech.R_C0 @ Rz @ np.swapaxes(mech.R_C0, -1, -2) @ mech.R_N0
    u = np.einsum("nkji,nkj->nki", R_u0, ck.SM / mech.coupler_length[:, None])
    return np.stack(
        [np.arctan2(-u[..., 2], u[..., 0]), np.arcsin(np.clip(u[..., 1], -1.0, 1.0))], -1
    )


def tree_joint_values(
    mech: Mechanism,
    q,
    *,
    check: bool = True,
    six_dof: bool = False,
    sample_offset: int = 0,
    allow_near_singular: bool = False,
) -> dict[str, np.ndarray]:
    """Joint values ``(N,)`` of the URDF tree (see ``rapm_pin.urdf``) that close every loop.

    At the task pose(s) ``q`` (or 6-D poses ``x6``): the end-effector joints, cranks and
    universal joints. With ``check`` the workspace checks of ``chain_kinematics`` run on the way.
    """
    qb, _ = as_batch(q, 6 if six_dof else 4, "x6" if six_dof else "q")
    motion = ee_motion(mech, qb, six_dof=six_dof)
    ck = chain_kinematics(
        mech,
        motion,
        check=check,
        sample_offset=sample_offset,
        allow_near_singular=allow_near_singular,
    )
    ua = universal_angles(mech, ck)
    out = {j: motion.x6[:, k] for k, j in enumerate(("PX", "PY", "PZ", "RX", "RY", "RZ"))}
    for k, c in enumerate(mech.chains):
        out[f"{c.name}_crank"] = ck.theta[:, k]
        out[f"{c.name}_u1"] = ua[:, k, 0]
        out[f"{c.name}_u2"] = ua[:, k, 1]
    return out
