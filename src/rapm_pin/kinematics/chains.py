"""The six chains: closed-form inverse kinematics and the matrices of Eqs. (9)-(25).

The vectorised face of ``kernels.chains``: ``chain_kinematics`` runs the kernel over the
samples, with the workspace checks of ``kernels.checks`` on the way (reported by
``workspace``), and wraps the result in ``ChainKinematics``, whose properties build the paper's
block matrices on demand. ``chain_rates_dot`` and ``J_theta1_dot`` are their time derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..kernels import batch
from ..kernels.params import pack
from ..spatial import cross, point_velocity_operator, skew
from .samples import as_batch, unbatch
from .task import EEMotion, ee_motion
from .workspace import check_condition_numbers, first_workspace_error

if TYPE_CHECKING:  # the type only: mechanism imports nothing from here, and no cycle forms
    from ..mechanism import Mechanism

_I3 = np.eye(3)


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
        return block_diag_rows(rows)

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


def block_diag_rows(rows: np.ndarray) -> np.ndarray:
    """Place per-chain rows on a block diagonal, as ``Q_GS`` is built from its rows (Eq. 19).

    Args:
        rows: ``(N, k, m)``: row ``i`` of each sample is block ``i``.

    Returns:
        ``(N, k, k m)``: row ``i`` holds ``rows[:, i]`` in columns ``i m ... (i + 1) m - 1``.
    """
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
    theta_hint: ArrayLike | None = None,
    allow_near_singular: bool = False,
) -> ChainKinematics:
    """Crank angles (closed form, home branch) and the chain quantities of Eqs. (11)-(20), (25).

    When the motion carries velocities/accelerations, also ``theta_d`` (Eq. 25) and
    ``theta_dd`` (kernel ``kernels.chains.chain_kinematics``).

    With ``check`` the workspace checks (``kernels.checks``) raise ``WorkspaceError`` for the
    first sample that fails, in this order: no real crank solution, condyle out of range, dead
    point, universal-joint lock, conditioning (``workspace.check_condition_numbers``).

    Args:
        mech: the mechanism.
        motion: ``ee_motion`` of the ``N`` samples (task coordinates, or ``x6`` for the 6RSS:
            then ``cond(J_EE)`` is checked as well as ``cond(J_theta1)``).
        check: run the workspace checks; False skips them (and ``gram_chol`` is None).
        theta_hint: ``(6,)`` or ``(N, 6)`` crank angles (rad) whose branch to follow instead of
            the home branch, or None.
        allow_near_singular: warn instead of raising for near-singular Jacobians.

    Returns:
        ``ChainKinematics`` of the ``N`` samples: ``theta (N, 6)``, the vectors
        ``GS, r_M, SM (N, 6, 3)``, ``q_GS (N, 6)``, ``J_EE (N, 6, 6)``, ``J_theta1 (N, 6, n)``,
        ``crank_ratio (N, 6)``; with rates ``theta_d, V_S, V_M``; with accelerations
        ``theta_dd, A_S, A_M``.

    Raises:
        WorkspaceError: with ``check``, the first failing sample (local index: 0 is the first
            row of ``motion``), its chain and the reason.

    Warns:
        NearSingularWarning: with ``allow_near_singular``, the near-singular samples.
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
    if check:  # the earliest bad sample over all checks (issue 24)
        err = first_workspace_error(mech, flags, ujoint_sin, condyle_flags, condyles, ratio, q_GS)
        upto = N if err is None else err.sample
        conds = ([("J_EE", cond_J_EE)] if n == 6 else []) + [("J_theta1", cond_J_theta1)]
        check_condition_numbers(
            [(name, c[:upto]) for name, c in conds], allow_near_singular=allow_near_singular
        )
        if err is not None:
            raise err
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


def chain_rates_dot(mech: Mechanism, ck: ChainKinematics) -> dict[str, np.ndarray]:
    """Time derivatives of the per-chain blocks of Eqs. (11)-(19) along the motion of ``ck``.

    Args:
        mech: the mechanism.
        ck: chain kinematics with velocities (``theta_d``, ``V_S``, ``V_M`` set).

    Returns:
        ``{"M_2GS", "A_EE": (N, 6, 3, 6), "B_SM": (N, 6, 3, 3), "C_EE", "D_EE": (N, 6, 6, 6),
        "q_GS": (N, 6), "J_EE": (N, 6, 6)}``: the time derivative of each.
    """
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


def J_theta1_dot(
    mech: Mechanism, ck: ChainKinematics, rates: dict[str, np.ndarray] | None = None
) -> np.ndarray:
    """Time derivative of ``J_theta1 = diag(1/q_GS) J_EE A`` (Eq. 25) along the motion.

    Args:
        mech: the mechanism.
        ck: chain kinematics with velocities.
        rates: ``chain_rates_dot(mech, ck)`` if already computed (else computed here).

    Returns:
        ``(N, 6, n)``: ``d J_theta1 / dt``, so that ``theta_dd = J_theta1 qdd + J_theta1_dot qd``.
    """
    rates = rates or chain_rates_dot(mech, ck)
    A, A_d = ck.motion.A, ck.motion.A_dot
    num = ck.J_EE @ A
    num_d = rates["J_EE"] @ A + ck.J_EE @ A_d
    return num_d / ck.q_GS[..., None] - num * (rates["q_GS"] / ck.q_GS**2)[..., None]


def inverse_kinematics(mech: Mechanism, q: ArrayLike, *, check: bool = True) -> np.ndarray:
    """Closed-form crank angles ``theta(q_EE)`` on the branch continuous with home (Eqs. 7-9).

    Args:
        mech: the mechanism.
        q: task pose(s) ``[X, Y, alpha, beta]`` (m, rad), ``(4,)`` or ``(N, 4)``.
        check: run the workspace checks of ``chain_kinematics``.

    Returns:
        Crank angles (rad): ``(6,)`` for one pose, ``(N, 6)`` for ``N``.

    Raises:
        ValueError: ``q`` has the wrong shape.
        WorkspaceError: with ``check``, the first pose outside the workspace.
    """
    qb, single = as_batch(q, 4, "q")
    ck = chain_kinematics(mech, ee_motion(mech, qb), check=check)
    return unbatch(ck.theta, single)
