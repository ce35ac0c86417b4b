"""DeNOC inverse dynamics in the joint space (section "Dynamics modelling" of the paper).

Thirteen bodies in the paper's order: ``crank_1, coupler_1, ..., crank_6, coupler_6, EE``. The
system twist is ``t = T_h T_d theta_d`` (Eqs. 22-23) and the NOC of the RAPM is
``T = T_h T_d J_theta1`` (Eq. 26); the 6RSS counterpart uses the two-factor ``T_h T_d``.

The dense matrices (``T_h``, ``T_h_dot``, ``T_d``, ``M``, ``W``, ``w_W``) are available for reading
the code next to the paper; the solver uses their block structure (``*_blocks``):
``T_h T_d`` has, per chain ``i``, the crank block ``M_1GS_i e_i^T`` and the coupler block
``C_EE_i K + D_EE_i M_1GS_i e_i^T``, and the end-effector block ``K = J_EE^-1 Q_GS T_d``.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import kinematics
from .distribution import STRATEGIES, distribute, null_space_basis, weight_matrix
from .kernels import batch
from .kernels.params import pack
from .mechanism import Mechanism
from .methods import ChunkSolver, MethodResult
from .spatial import skew

N_BODIES = 13
EE = 12  # index of the end effector among the bodies


# ---------------------------------------------------------------------------------------
# Velocity level: T_h T_d in blocks, its derivative, and the system twist (Eqs. 21-24)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NOCBlocks:
    """``T_h T_d`` (twist of each body per unit ``theta_d``) by blocks.

    ``K (N,6,6)``: the end-effector block. ``C (N,6,6,6)``/``D1 (N,6,6)``: per chain, the coupler
    twist is ``C_i t_EE + D1_i theta_d_i`` with ``D1_i = D_EE_i M_1GS_i``; the crank twist is
    ``M_1GS_i theta_d_i``. ``*_dot``: the time derivatives along the motion.
    """

    K: np.ndarray
    C: np.ndarray
    D1: np.ndarray
    M_1GS: np.ndarray
    K_dot: np.ndarray | None = None
    C_dot: np.ndarray | None = None
    D1_dot: np.ndarray | None = None
    # general bodies: r (N, 13, 3) from each body's reference point (G_i, the coupler's midpoint,
    # O_M) to its mass centre, and its rate omega x r along the motion; None: r = 0
    com_offset: np.ndarray | None = None
    com_offset_dot: np.ndarray | None = None

    def body_twists(self, theta_d: np.ndarray, t_EE: np.ndarray | None = None) -> np.ndarray:
        """``(N, 13, 6)`` twists ``T_h T_d theta_d`` (Eq. 23) of the mass centres.

        Args:
            theta_d: ``(N, 6)`` crank rates (rad/s), or any ``(N, 6)`` column of ``J_theta``.
            t_EE: ``(N, 6)`` end-effector twist ``[omega; v]`` at ``O_M`` if known (it equals
                ``K theta_d``, computed when None).

        Returns:
            ``(N, 13, 6)`` twists ``[omega; v]`` of the 13 bodies (paper's order), ``v`` at the
            mass centres, in ``{S}``.
        """
        t = self._reference_twists(theta_d, t_EE)
        if self.com_offset is not None:  # v_c = v + omega x r
            t[..., 3:] += np.cross(t[..., :3], self.com_offset)
        return t

    def _reference_twists(self, theta_d: np.ndarray, t_EE: np.ndarray | None) -> np.ndarray:
        if t_EE is None:
            t_EE = np.einsum("nij,nj->ni", self.K, theta_d)
        t = np.empty(theta_d.shape[:1] + (N_BODIES, 6))
        t[:, 0:12:2] = self.M_1GS * theta_d[..., None]
        t[:, 1:12:2] = np.einsum("nkij,nj->nki", self.C, t_EE) + self.D1 * theta_d[..., None]
        t[:, EE] = t_EE
        return t

    def body_twist_rates(
        self,
        theta_d: np.ndarray,
        theta_dd: np.ndarray,
        t_EE: np.ndarray,
        t_EE_dot: np.ndarray,
    ) -> np.ndarray:
        """``(N, 13, 6)`` twist derivatives ``T_h_dot T_d theta_d + T_h T_d theta_dd`` (Eq. 24).

        At the mass centres: ``v_c_dot = v_dot + omega_dot x r + omega x (omega_motion x r)``.
        Needs the blocks built with rates (``noc_blocks(..., with_rates=True)``).

        Args:
            theta_d: ``(N, 6)`` crank rates (rad/s).
            theta_dd: ``(N, 6)`` crank accelerations (rad/s^2).
            t_EE: ``(N, 6)`` end-effector twist at ``O_M``.
            t_EE_dot: ``(N, 6)`` its time derivative.

        Returns:
            ``(N, 13, 6)`` twist rates of the 13 bodies, in ``{S}``.
        """
        td = self._reference_twist_rates(theta_d, theta_dd, t_EE, t_EE_dot)
        if self.com_offset is not None:
            w = self._reference_twists(theta_d, t_EE)[..., :3]
            td[..., 3:] += np.cross(td[..., :3], self.com_offset) + np.cross(w, self.com_offset_dot)
        return td

    def _reference_twist_rates(self, theta_d, theta_dd, t_EE, t_EE_dot) -> np.ndarray:
        td = np.empty(theta_d.shape[:1] + (N_BODIES, 6))
        td[:, 0:12:2] = self.M_1GS * theta_dd[..., None]
        td[:, 1:12:2] = (
            np.einsum("nkij,nj->nki", self.C_dot, t_EE)
            + np.einsum("nkij,nj->nki", self.C, t_EE_dot)
            + self.D1_dot * theta_d[..., None]
            + self.D1 * theta_dd[..., None]
        )
        td[:, EE] = t_EE_dot
        return td

    def project(self, w: np.ndarray) -> np.ndarray:
        """``(T_h T_d)^T w`` for body wrenches ``w (N, 13, 6)``: the joint-space forces (N, 6).

        The wrenches are about the mass centres; moved to the reference points: ``n + r x f``.

        Args:
            w: ``(N, 13, 6)`` body wrenches ``[moment; force]`` (N*m, N) in ``{S}``.

        Returns:
            ``(N, 6)`` joint-space forces, one per crank (N*m): the 6RSS torques of Eq. (36)
            when ``w = M t_dot + W M t - w^W``.
        """
        if self.com_offset is not None:
            w = w.copy()
            w[..., :3] += np.cross(self.com_offset, w[..., 3:])
        crank = np.einsum("ki,nki->nk", self.M_1GS, w[:, 0:12:2])
        coupler = w[:, 1:12:2]
        w_ee = w[:, EE] + np.einsum("nkji,nkj->ni", self.C, coupler)
        return (
            crank
            + np.einsum("nki,nki->nk", self.D1, coupler)
            + np.einsum("nji,nj->ni", self.K, w_ee)
        )


def noc_blocks(
    mech: Mechanism, ck: kinematics.ChainKinematics, with_rates: bool = True
) -> NOCBlocks:
    """The blocks of ``T_h T_d`` (Eqs. 20-23) and, if asked, of ``T_h_dot T_d`` (Eq. 24).

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples.
        with_rates: also compute the time derivatives (``K_dot``, ``C_dot``, ``D1_dot``).

    Returns:
        The ``NOCBlocks`` of the ``N`` samples.
    """
    M_1GS = ck.M_1GS
    K_ = ck.K
    C = ck.C_EE
    D1 = np.einsum("nkij,kj->nki", ck.D_EE, M_1GS)
    offset = com_offsets(mech, ck)
    if not with_rates:
        return NOCBlocks(K_, C, D1, M_1GS, com_offset=offset)
    r = kinematics.chain_rates_dot(mech, ck)
    # K = J_EE^-1 diag(q_GS):  K_dot = J_EE^-1 (diag(q_GS_dot) - J_EE_dot K)
    K_dot = np.linalg.solve(ck.J_EE, np.eye(6) * r["q_GS"][:, None, :] - r["J_EE"] @ K_)
    D1_dot = np.einsum("nkij,kj->nki", r["D_EE"], M_1GS)
    blocks = NOCBlocks(K_, C, D1, M_1GS, K_dot, r["C_EE"], D1_dot)
    if offset is None:
        return blocks
    omega = blocks._reference_twists(ck.theta_d, ck.motion.t_EE)[..., :3]
    return dataclasses.replace(blocks, com_offset=offset, com_offset_dot=np.cross(omega, offset))


def com_offsets(mech: Mechanism, ck: kinematics.ChainKinematics) -> np.ndarray | None:
    """``(N, 13, 3)``: from each body's reference point to its mass centre, in ``{S}``.

    A crank's mass centre ``c`` in ``{C_i}`` lies at ``R_C(theta) c`` from ``G_i``; a coupler's
    at ``(d - L / 2) X_N`` from its midpoint; the end effector's is ``O_M``. None when every
    crank is balanced and every coupler's mass centre at its midpoint (no shift at all).

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples.

    Returns:
        ``(N, 13, 3)`` offsets (m), or None (no general bodies).
    """
    if not mech.general_bodies:
        return None
    N = ck.theta.shape[0]
    r = np.zeros((N, N_BODIES, 3))
    com = mech.crank_com_C
    X_C = ck.GS / mech.crank_radius[:, None]
    Y_C = np.cross(mech.Z_C, X_C)
    r[:, 0:12:2] = com[:, 0:1] * X_C + com[:, 1:2] * Y_C + com[:, 2:3] * mech.Z_C
    L = mech.coupler_length
    r[:, 1:12:2] = ((mech.coupler_com_distance - 0.5 * L) / L)[:, None] * ck.SM
    return r


# ---------------------------------------------------------------------------------------
# Dense matrices of the paper (for reading and for the tests of the block forms)
# ---------------------------------------------------------------------------------------
def T_h(ck: kinematics.ChainKinematics) -> np.ndarray:
    """``(N, 78, 36)``: ``T_h = E_EE J_EE^-1 Q_GS + F_EE`` (Eq. 23).

    Args:
        ck: the chain kinematics of ``N`` samples.

    Returns:
        ``(N, 78, 36)`` dense ``T_h``: 13 body twists per six 6-D joint twists.
    """
    N = ck.theta.shape[0]
    JQ = np.linalg.solve(ck.J_EE, ck.Q_GS)  # J_EE^-1 Q_GS, (N, 6, 36)
    out = np.zeros((N, 78, 36))
    C, D = ck.C_EE, ck.D_EE
    for i in range(6):
        out[:, 12 * i : 12 * i + 6, 6 * i : 6 * i + 6] = np.eye(6)  # crank rows: [0_6 | E_6]
        out[:, 12 * i + 6 : 12 * i + 12] = C[:, i] @ JQ
        out[:, 12 * i + 6 : 12 * i + 12, 6 * i : 6 * i + 6] += D[:, i]
    out[:, 72:] = JQ
    return out


def T_h_dot(mech: Mechanism, ck: kinematics.ChainKinematics) -> np.ndarray:
    """``(N, 78, 36)``: analytic time derivative of ``T_h`` along the motion (Eq. 24).

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples.

    Returns:
        ``(N, 78, 36)`` dense ``T_h_dot``.
    """
    r = kinematics.chain_rates_dot(mech, ck)
    N = ck.theta.shape[0]
    JQ = np.linalg.solve(ck.J_EE, ck.Q_GS)
    Q_GS_dot = np.einsum("nki,nkij->nkj", ck.V_M - ck.V_S, ck.M_2GS) + np.einsum(
        "nki,nkij->nkj", ck.SM, r["M_2GS"]
    )
    JQ_dot = np.linalg.solve(ck.J_EE, kinematics._block_diag_rows(Q_GS_dot) - r["J_EE"] @ JQ)
    out = np.zeros((N, 78, 36))
    for i in range(6):
        out[:, 12 * i + 6 : 12 * i + 12] = r["C_EE"][:, i] @ JQ + ck.C_EE[:, i] @ JQ_dot
        out[:, 12 * i + 6 : 12 * i + 12, 6 * i : 6 * i + 6] += r["D_EE"][:, i]
    out[:, 72:] = JQ_dot
    return out


def block_diag_13(blocks: np.ndarray) -> np.ndarray:
    """``(N, 13, 6, 6)`` -> ``(N, 78, 78)``.

    Args:
        blocks: ``(N, 13, 6, 6)`` one block per body (e.g. ``mass_blocks``).

    Returns:
        ``(N, 78, 78)`` block-diagonal matrices (``M`` or ``W`` of Eqs. 29-30).
    """
    N = blocks.shape[0]
    out = np.zeros((N, 78, 78))
    for b in range(N_BODIES):
        out[:, 6 * b : 6 * b + 6, 6 * b : 6 * b + 6] = blocks[:, b]
    return out


# ---------------------------------------------------------------------------------------
# Newton-Euler of the uncoupled bodies (Eqs. 27-33)
# ---------------------------------------------------------------------------------------
def body_inertias(mech: Mechanism, ck: kinematics.ChainKinematics) -> tuple[np.ndarray, np.ndarray]:
    """Inertia tensors in ``{S}`` about the mass centres ``(N, 13, 3, 3)`` and masses ``(13,)``.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples (crank angles, couplers, EE orientation).

    Returns:
        ``I (N, 13, 3, 3)`` (kg*m^2) and ``m (13,)`` (kg), in the body order.
    """
    N = ck.theta.shape[0]
    I = np.empty((N, N_BODIES, 3, 3))
    c, s = np.cos(ck.theta), np.sin(ck.theta)
    Rz = np.zeros((N, 6, 3, 3))
    Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1], Rz[..., 2, 2] = c, -s, s, c, 1.0
    R_C = mech.R_C0 @ Rz  # crank frames {C_i}
    Ic = np.stack([ch.crank_com_inertia for ch in mech.chains])  # about the mass centres
    I[:, 0:12:2] = R_C @ Ic @ np.swapaxes(R_C, -1, -2)
    x = ck.SM / mech.coupler_length[:, None]  # X_Ni
    It = mech.coupler_transverse_inertia
    I[:, 1:12:2] = It[:, None, None] * (np.eye(3) - x[..., :, None] * x[..., None, :])
    R = ck.motion.R
    I[:, EE] = R @ mech.end_effector.com_inertia @ np.swapaxes(R, -1, -2)
    return I, body_masses(mech)


def mass_blocks(I: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``(N, 13, 6, 6)``: inertia dyads ``diag(I, m E_3)`` (Eq. 29).

    Args:
        I: ``(N, 13, 3, 3)`` inertia tensors about the mass centres (kg*m^2).
        m: ``(13,)`` masses (kg).

    Returns:
        ``(N, 13, 6, 6)`` mass blocks ``M_b``.
    """
    Mb = np.zeros(I.shape[:2] + (6, 6))
    Mb[..., :3, :3] = I
    Mb[..., 3:, 3:] = m[:, None, None] * np.eye(3)
    return Mb


def angular_velocity_blocks(t: np.ndarray) -> np.ndarray:
    """``(N, 13, 6, 6)``: angular velocity dyads ``diag([omega]x, 0)`` (Eq. 30).

    Args:
        t: ``(N, 13, 6)`` body twists ``[omega; v]``.

    Returns:
        ``(N, 13, 6, 6)`` blocks ``W_b``.
    """
    Wb = np.zeros(t.shape[:2] + (6, 6))
    Wb[..., :3, :3] = skew(t[..., :3])
    return Wb


def working_wrenches(
    mech: Mechanism, ck: kinematics.ChainKinematics, bite_force: np.ndarray
) -> np.ndarray:
    """``(N, 13, 6)``: gravity on every body (Eqs. 31-33) and the bite wrench on the end effector.

    The bite wrench is taken about ``O_M``; the actuator wrenches ``M_1GS tau`` are kept apart
    (they are the unknowns).

    Args:
        mech: the mechanism (masses, gravity, bite point).
        ck: the chain kinematics of ``N`` samples.
        bite_force: ``(N, 3)`` bite force on the end effector (N, in ``{S}``).

    Returns:
        ``(N, 13, 6)`` wrenches ``[moment; force]`` (N*m, N), the bite's about ``O_M``.
    """
    N = ck.theta.shape[0]
    m = body_masses(mech)
    w = np.zeros((N, N_BODIES, 6))
    w[..., 3:] = m[:, None] * mech.gravity
    r_b = np.einsum("nij,j->ni", ck.motion.R, mech.end_effector.bite_point)
    w[:, EE, :3] += np.cross(r_b, bite_force)
    w[:, EE, 3:] += bite_force
    return w


def body_masses(mech: Mechanism) -> np.ndarray:
    """``(13,)`` masses in the body order.

    Args:
        mech: the mechanism.

    Returns:
        ``(13,)`` masses (kg): crank, coupler per chain, then the end effector.
    """
    m = np.empty(N_BODIES)
    m[0:12:2] = mech.crank_mass
    m[1:12:2] = mech.coupler_mass
    m[EE] = mech.end_effector.mass
    return m


def inertia_wrenches(I: np.ndarray, m: np.ndarray, t: np.ndarray, t_dot: np.ndarray) -> np.ndarray:
    """``M t_dot + W M t`` per body, ``(N, 13, 6)``: ``[I w_dot + w x I w; m v_dot]``.

    Args:
        I: ``(N, 13, 3, 3)`` inertia tensors about the mass centres (kg*m^2).
        m: ``(13,)`` masses (kg).
        t: ``(N, 13, 6)`` body twists (Eq. 23).
        t_dot: ``(N, 13, 6)`` their rates (Eq. 24).

    Returns:
        ``(N, 13, 6)`` inertia wrenches (N*m, N) about the mass centres.
    """
    w, wd = t[..., :3], t_dot[..., :3]
    Iw = np.einsum("nbij,nbj->nbi", I, w)
    out = np.empty_like(t)
    out[..., :3] = np.einsum("nbij,nbj->nbi", I, wd) + np.cross(w, Iw)
    out[..., 3:] = m[:, None] * t_dot[..., 3:]
    return out


# ---------------------------------------------------------------------------------------
# The projection by T^T body by body (the fast path)
# ---------------------------------------------------------------------------------------
def crank_axial_inertia(mech: Mechanism) -> np.ndarray:
    """``(6,)``: ``Z_C^T I_G Z_C`` about the shaft (constant: the crank turns about ``Z_C``).

    Args:
        mech: the mechanism.

    Returns:
        ``(6,)`` axial inertias of the cranks (kg*m^2).
    """
    return np.array([c.crank_axial_inertia for c in mech.chains])


def crank_gravity_moments(mech: Mechanism, ck: kinematics.ChainKinematics) -> np.ndarray:
    """``(N, 6)``: ``Z_C . (r_c x m g)``, the gravity moment of each crank about its shaft.

    Args:
        mech: the mechanism (crank mass centres ``crank_com_C``).
        ck: the chain kinematics of ``N`` samples.

    Returns:
        ``(N, 6)`` moments (N*m).
    """
    r = mech.crank_com_C[:, 0:1] * ck.GS + mech.crank_com_C[:, 1:2] * kinematics.cross(
        mech.Z_C, ck.GS
    )
    r = r / mech.crank_radius[:, None]  # the part normal to the shaft
    return mech.crank_mass * kinematics.dot(mech.Z_C, kinematics.cross(r, mech.gravity))


def coupler_wrenches(
    mech: Mechanism, ck: kinematics.ChainKinematics
) -> tuple[np.ndarray, np.ndarray]:
    """``M t_dot + W M t - w^G`` of the couplers (moment about ``E_i``, force), ``(N, 6, 3)`` each.

    Kernel ``kernels.dynamics.coupler_wrench``.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples (with the accelerations ``A_S``, ``A_M``).

    Returns:
        ``n_c (N, 6, 3)`` moments about ``E_i`` (N*m) and ``F_c (N, 6, 3)`` forces (N), in
        ``{S}``.
    """
    N = ck.theta.shape[0]
    n_c, F_c = np.empty((N, 6, 3)), np.empty((N, 6, 3))
    pk = pack(mech)
    batch.coupler_wrenches(
        pk.P,
        pk.C,
        np.ascontiguousarray(ck.SM),
        np.ascontiguousarray(ck.A_S),
        np.ascontiguousarray(ck.A_M),
        n_c,
        F_c,
    )
    return n_c, F_c


def prepare(mech: Mechanism) -> ChunkSolver:
    """The chunk solver of the method contract (``rapm_pin.methods``): ``solve`` on ``mech``.

    Args:
        mech: the mechanism.

    Returns:
        ``solve`` with ``mech`` bound (DeNOC builds nothing per mechanism).
    """
    return functools.partial(solve, mech)


def solve(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
    allow_near_singular: bool = False,
    distribution: str = "min-norm",
    weights: ArrayLike | None = None,
    torque_limit: ArrayLike | None = None,
    margin: float = 0.0,
    solver: str = "exact",
) -> MethodResult:
    """DeNOC inverse dynamics, projecting body by body (the method contract, ``rapm_pin.methods``).

    Same equations as ``solve_blocks``; kernels ``kernels.dynamics``.

    RAPM: ``R = J_theta1^T c + A^T W`` (Eq. 37 with ``T = T_h T_d J_theta1`` and
    ``t_EE = A q_EE_dot``), ``tau = (J_theta1^T)^+ R`` (Eq. 38), and the HKP forces from the 6-D
    balance ``J_EE^T diag(1/q_GS) (tau - c) = W - W_hkp lambda``. 6RSS: ``tau = c + K^T W``.
    A ``distribution`` other than ``min-norm`` moves the torques in the null space with the HKP
    sensitivity of that balance (``hkp_sensitivity``, ``rapm_pin.distribution.distribute``).
    With friction: ``solve_with_friction``.

    Args:
        mech: the mechanism.
        x: ``(n, 4)`` task poses ``q_EE = [X, Y, alpha, beta]`` (m, rad; Eq. 6), or ``(n, 6)``
            ``x6`` (Eq. 5) for the counterpart.
        xd: their rates (m/s, rad/s), same shape.
        xdd: their accelerations (m/s^2, rad/s^2), same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
        weights: ``weighted``: 6 positive numbers or an SPD ``(6, 6)`` matrix.
        torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
        margin: HKP margin (N) of ``compressive-hkp``.
        solver: ``"exact"`` or ``"library"`` (``distribution.distribute``).

    Returns:
        ``MethodResult`` (with ``chains`` and, without friction, ``R``).

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).

    Warns:
        NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
    """
    if mech.has_friction:
        return solve_with_friction(
            mech,
            x,
            xd,
            xdd,
            bite_force,
            counterpart=counterpart,
            check=check,
            allow_near_singular=allow_near_singular,
            weights=weights if distribution == "weighted" else None,
            distribution=distribution,
            torque_limit=torque_limit,
            margin=margin,
        )
    f = np.ascontiguousarray(np.atleast_2d(np.asarray(bite_force, dtype=float)))
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
    )
    N, n = ck.theta.shape[0], motion.n
    if ck.gram_chol is not None:
        gram_chol = ck.gram_chol
    else:
        gram_chol = np.empty((N, n, n))
        batch.conditioning(ck.J_theta1, np.empty((N, n, n)), gram_chol, np.empty(N))
    c, W, tau = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6))
    R, lam = np.empty((N, n)), np.empty((N, 2))
    pk = pack(mech)
    batch.denoc(
        pk.P,
        pk.C,
        counterpart,
        motion.R,
        motion.A,
        motion.t_EE,
        motion.t_EE_dot,
        ck.GS,
        ck.r_M,
        ck.SM,
        ck.q_GS,
        ck.J_EE,
        ck.J_theta1,
        ck.theta_dd,
        ck.A_S,
        ck.A_M,
        gram_chol,
        f,
        c,
        W,
        R,
        tau,
        lam,
    )
    z = infeasible = None
    if not counterpart and distribution != "min-norm":
        N2 = null_space_basis(ck.J_theta1)
        d = distribute(
            distribution,
            tau,
            lam,
            N2,
            hkp_sensitivity(mech, ck, N2),
            weights=weights,
            torque_limit=torque_limit,
            margin=margin,
            fallback=True,
            solver=solver,
        )
        tau, lam, z, infeasible = d.tau, d.hkp_force, d.z, d.infeasible
    return _result(
        ck,
        tau,
        None if counterpart else lam,
        np.zeros_like(tau),
        R=R,
        z=z,
        infeasible=infeasible,
    )


def solve_with_friction(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
    allow_near_singular: bool = False,
    weights: ArrayLike | None = None,
    distribution: str = "min-norm",
    torque_limit: ArrayLike | None = None,
    margin: float = 0.0,
) -> MethodResult:
    """DeNOC with HKP and motor friction (issue 16), in one compiled kernel per sample.

    ``tau_dyn = a + sum_k (g_k N_k + mu |N_k| h_k)`` with ``a = c + K^T W``; the normal forces of
    least ``tau_dyn^T W_w tau_dyn`` (``weights`` ``W_w``, default the identity: the minimum
    norm) by the exact quadrant search of ``rapm_pin.friction``, and the motors deliver
    ``tau = tau_dyn + b theta_d + c tanh(theta_d / w)``. The 6RSS gets only the motor friction.
    ``distribution`` (``min-max``, ``bounded``, ``compressive-hkp``, ``min-hkp-load``, with
    ``torque_limit (6,)`` and ``margin``) solves that strategy exactly over the sign quadrants
    instead (``kernels.distribution.distribute_friction``; ``infeasible`` flags the samples
    without a solution, which keep the minimum-norm torques). Works at ``mu = 0`` as well (the
    quadrant route without friction; ``solve`` takes it only for a mechanism with friction).

    Args:
        mech: the mechanism (its ``hkp.friction`` ``mu`` and the chains' motor friction).
        x: ``(n, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(n, 6)`` ``x6`` (Eq. 5) for the
            counterpart.
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs, motor friction only).
        check: run the workspace checks.
        allow_near_singular: warn instead of raising near singularities.
        weights: ``W_w``, 6 positive numbers or an SPD ``(6, 6)`` matrix (None: the identity).
        distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
        torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
        margin: HKP margin (N) of ``compressive-hkp``.

    Returns:
        ``MethodResult`` with ``tau_friction`` and, for the RAPM, ``quadrant`` (and
        ``infeasible`` unless ``min-norm``).

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).

    Warns:
        NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
    """
    f = np.ascontiguousarray(np.atleast_2d(np.asarray(bite_force, dtype=float)))
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
    )
    N = ck.theta.shape[0]
    c, W, tau = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6))
    lam = np.empty((N, 2))
    pk = pack(mech)
    L_T = (
        np.eye(6)
        if weights is None
        else np.ascontiguousarray(np.linalg.cholesky(weight_matrix(weights)).T)
    )
    strategy = STRATEGIES.index(distribution)
    limit = (
        np.zeros(6)
        if torque_limit is None
        else np.broadcast_to(np.asarray(torque_limit, dtype=float), (6,)).copy()
    )
    tau_dyn, tau_friction, quadrant = np.empty((N, 6)), np.empty((N, 6)), np.empty(N, np.int64)
    infeasible = np.zeros(N, dtype=np.bool_)
    batch.denoc_friction(
        pk.P,
        pk.C,
        counterpart,
        motion.R,
        motion.t_EE,
        motion.t_EE_dot,
        ck.GS,
        ck.r_M,
        ck.SM,
        ck.q_GS,
        ck.J_EE,
        ck.theta_d,
        ck.theta_dd,
        ck.A_S,
        ck.A_M,
        f,
        L_T,
        strategy,
        limit,
        float(margin),
        c,
        W,
        tau_dyn,
        tau_friction,
        tau,
        lam,
        quadrant,
        infeasible,
    )
    if counterpart:
        return _result(ck, tau, None, tau_friction)
    return _result(
        ck,
        tau,
        lam,
        tau_friction,
        quadrant=quadrant,
        infeasible=infeasible if distribution != "min-norm" else None,
    )


def _result(ck, tau, hkp, tau_friction, **extra) -> MethodResult:
    """The ``MethodResult`` of a DeNOC solve on the chain kinematics ``ck``."""
    m = ck.motion
    return MethodResult(
        tau=tau,
        hkp_force=hkp,
        theta=ck.theta,
        theta_d=ck.theta_d,
        theta_dd=ck.theta_dd,
        x6=m.x6,
        x6_d=m.x6_d,
        x6_dd=m.x6_dd,
        tau_friction=tau_friction,
        chains=ck,
        **extra,
    )


def hkp_sensitivity(mech: Mechanism, ck: kinematics.ChainKinematics, N2: np.ndarray) -> np.ndarray:
    """``(N, 2, 2)``: change of the HKP forces per unit null-space torque coordinate ``z``.

    With ``tau = tau_min + N2 z``, from ``W_hkp lambda = W - J_EE^T diag(1/q_GS) (tau - c)``.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` RAPM samples.
        N2: ``(N, 6, 2)`` null-space basis of ``J_theta1^T`` (``distribution.null_space_basis``).

    Returns:
        ``(N, 2, 2)`` ``Lambda = d lambda / d z`` (N per unit ``z``).
    """
    B = hkp_wrench_basis(mech, ck.motion)
    Bt = np.swapaxes(B, 1, 2)
    rhs = -(np.swapaxes(ck.J_EE, 1, 2) @ (N2 / ck.q_GS[..., None]))  # (N, 6, 2)
    return np.linalg.solve(Bt @ B, Bt @ rhs)


# ---------------------------------------------------------------------------------------
# The solve with the paper's matrices (Eqs. 34-38)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DeNOCResult:
    """DeNOC solve with the paper's matrices: torques ``tau (N, 6)`` N*m, HKP forces, blocks."""

    tau: np.ndarray  # (N, 6)
    tau_6rss: np.ndarray  # (N, 6): the counterpart's torques on the same 6-D motion
    R: np.ndarray | None  # (N, 4): right-hand side of Eq. (37) (RAPM only)
    hkp_force: np.ndarray | None  # (N, 2)
    chains: kinematics.ChainKinematics
    twists: np.ndarray  # (N, 13, 6)
    twist_rates: np.ndarray  # (N, 13, 6)
    blocks: NOCBlocks


def min_norm_torques(J_theta1: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Eq. (38), ``tau = (J_theta1^T)^+ R`` (the paper writes ``J_theta``; it is ``J_theta1``).

    ``J_theta1`` has full column rank (checked by ``kinematics.check_conditioning``), so
    ``(J^T)^+ = J (J^T J)^-1``.

    Args:
        J_theta1: ``(N, 6, n)`` crank-rate Jacobian ``theta_d = J_theta1 q_EE_dot`` (Eq. 25;
            ``n = 4`` for the RAPM).
        R: ``(N, n)`` right-hand side of Eq. (37).

    Returns:
        ``(N, 6)`` minimum-norm torques (N*m).
    """
    JtJ = np.swapaxes(J_theta1, 1, 2) @ J_theta1
    return np.einsum("nij,nj->ni", J_theta1, np.linalg.solve(JtJ, R[..., None])[..., 0])


def hkp_wrench_basis(mech: Mechanism, motion: kinematics.EEMotion) -> np.ndarray:
    """``(N, 6, 2)``: wrench on the end effector of a unit normal force at each condyle.

    The wrench is taken about ``O_M`` (kernel ``kernels.dynamics.hkp_wrench_basis``).

    Args:
        mech: the mechanism (HKP plane and condyle points).
        motion: the end-effector motion of ``N`` samples (its orientation ``R``).

    Returns:
        ``(N, 6, 2)`` wrenches ``[moment; force]`` per unit normal force (m, 1), columns left
        and right.
    """
    B = np.empty((motion.R.shape[0], 6, 2))
    batch.hkp_wrench_basis(pack(mech).P, np.ascontiguousarray(motion.R), B)
    return B


def hkp_forces(
    mech: Mechanism,
    blocks: NOCBlocks,
    motion: kinematics.EEMotion,
    tau_6rss: np.ndarray,
    tau: np.ndarray,
) -> np.ndarray:
    """Normal forces ``lambda (N, 2)`` with ``K^T W_hkp lambda = tau_6rss - tau``.

    These are the 6-D joint-space equations of the free end effector, closed by the two HKP
    reactions.

    Args:
        mech: the mechanism.
        blocks: the ``NOCBlocks`` of the samples (their ``K``).
        motion: the end-effector motion of ``N`` samples.
        tau_6rss: ``(N, 6)`` torques of the 6RSS counterpart on the same 6-D motion (N*m).
        tau: ``(N, 6)`` RAPM torques (N*m).

    Returns:
        ``(N, 2)`` HKP normal forces (N), left/right, positive along ``+n`` (least squares).
    """
    G = np.swapaxes(blocks.K, 1, 2) @ hkp_wrench_basis(mech, motion)  # (N, 6, 2)
    Gt = np.swapaxes(G, 1, 2)
    return np.linalg.solve(Gt @ G, np.einsum("nij,nj->ni", Gt, tau_6rss - tau)[..., None])[..., 0]


def solve_blocks(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    *,
    counterpart: bool = False,
    check: bool = True,
) -> DeNOCResult:
    """DeNOC inverse dynamics with the paper's matrices (the straightforward form).

    ``T_h T_d`` by blocks, the system twist and its rate (Eqs. 23-24), ``M t_dot + W M t - w^W``
    per body and the projection by ``T^T`` (Eqs. 36-38). Samples of the task motion
    (``x = q_EE``) or, with ``counterpart=True``, of the 6RSS on the 6-D motion
    (``x = [X, Y, Z, alpha, beta, gamma]``).

    Args:
        mech: the mechanism.
        x: ``(n, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(n, 6)`` ``x6`` (Eq. 5).
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        counterpart: the 6RSS on the 6-D motion (no HKPs).
        check: run the workspace checks.

    Returns:
        ``DeNOCResult``: torques, the 6RSS torques, ``R`` and HKP forces (RAPM), the chain
        kinematics, body twists and rates, and the ``NOCBlocks``.

    Raises:
        WorkspaceError: a pose outside the workspace.
    """
    motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
    ck = kinematics.chain_kinematics(mech, motion, check=check)
    blocks = noc_blocks(mech, ck)
    # Eqs. (23)-(24); t_EE and t_EE_dot from the task motion equal K theta_d and the EE rows of
    # Eq. (24) (a test checks that), and are cheaper.
    t = blocks.body_twists(ck.theta_d, motion.t_EE)
    t_dot = blocks.body_twist_rates(ck.theta_d, ck.theta_dd, motion.t_EE, motion.t_EE_dot)
    I, m = body_inertias(mech, ck)
    # Eq. (36): T^T (M t_dot + W M t - w^W) = 0 with the actuator wrenches moved to the left.
    # As T^T = J_theta1^T T_d^T T_h^T, the joint-space forces (T_h T_d)^T(...) are the 6RSS
    # torques, and the RAPM's R of Eq. (37) is J_theta1^T times them. (Eq. (37) as printed
    # groups the velocity terms as (M + W M) T_h_dot T_d theta_d; the physics is
    # M (T_h_dot T_d theta_d + T_h T_d theta_dd) + W M T_h T_d theta_d, which is what is used.)
    w_hat = inertia_wrenches(I, m, t, t_dot) - working_wrenches(
        mech, ck, np.asarray(bite_force, float)
    )
    tau_6rss = blocks.project(w_hat)
    if counterpart:
        return DeNOCResult(tau_6rss, tau_6rss, None, None, ck, t, t_dot, blocks)
    R = np.einsum("nki,nk->ni", ck.J_theta1, tau_6rss)
    tau = min_norm_torques(ck.J_theta1, R)
    lam = hkp_forces(mech, blocks, motion, tau_6rss, tau)
    return DeNOCResult(tau, tau_6rss, R, lam, ck, t, t_dot, blocks)


# ---------------------------------------------------------------------------------------
# Body Jacobians with respect to generalised coordinates (used by the Lagrangian model)
# ---------------------------------------------------------------------------------------
def body_jacobians(blocks: NOCBlocks, J_theta: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``(N, 13, 6, n)``: ``T = T_h T_d J_theta`` (Eq. 26) by body, column by column.

    Args:
        blocks: the ``NOCBlocks`` of ``N`` samples.
        J_theta: ``(N, 6, n)`` crank rates per unit generalised rate.
        A: ``(N, 6, n)`` end-effector twists per unit generalised rate.

    Returns:
        ``(N, 13, 6, n)`` body Jacobians (twists of the mass centres per unit rate).
    """
    n = J_theta.shape[2]
    cols = [blocks.body_twists(J_theta[:, :, j], A[:, :, j]) for j in range(n)]
    return np.stack(cols, -1)


def body_jacobian_rates(
    blocks: NOCBlocks,
    J_theta: np.ndarray,
    J_theta_dot: np.ndarray,
    A: np.ndarray,
    A_dot: np.ndarray,
) -> np.ndarray:
    """``(N, 13, 6, n)``: time derivative of ``T`` along the motion carried by ``blocks``.

    Args:
        blocks: the ``NOCBlocks`` of ``N`` samples, built with rates.
        J_theta: ``(N, 6, n)`` crank rates per unit generalised rate.
        J_theta_dot: ``(N, 6, n)`` its time derivative.
        A: ``(N, 6, n)`` end-effector twists per unit generalised rate.
        A_dot: ``(N, 6, n)`` its time derivative.

    Returns:
        ``(N, 13, 6, n)`` rates of the body Jacobians.
    """
    n = J_theta.shape[2]
    cols = [
        blocks.body_twist_rates(J_theta[:, :, j], J_theta_dot[:, :, j], A[:, :, j], A_dot[:, :, j])
        for j in range(n)
    ]
    return np.stack(cols, -1)


# ---------------------------------------------------------------------------------------
# Joint reactions: loop forces at M_i from the chains' Newton-Euler equations
# ---------------------------------------------------------------------------------------
def loop_forces(mech: Mechanism, ck: kinematics.ChainKinematics, tau: np.ndarray) -> np.ndarray:
    """``(N, 6, 3)``: force of coupler ``i`` on the end effector at ``M_i`` (in ``{S}``).

    Per chain, the coupler's Newton-Euler equations give its end forces up to their axial
    difference (no axial inertia, Eq. 14), which the crank's shaft equation with ``tau_i`` fixes.

    Args:
        mech: the mechanism.
        ck: the chain kinematics of ``N`` samples.
        tau: ``(N, 6)`` torques the chains receive (N*m; motor friction removed).

    Returns:
        ``(N, 6, 3)`` loop forces (N).
    """
    # F_c = f_S + f_M and, about the mass centre S + lam S_iM_i, n_c = L X x u with
    # u = (1 - lam) f_M - lam f_S: f_M = lam F_c + u, f_S = (1 - lam) F_c - u
    n_c, F_c = coupler_wrenches(mech, ck)
    L = mech.coupler_length[:, None]
    lam = mech.coupler_com_distance[:, None] / L
    x = ck.SM / L
    u_perp = (1.0 / L) * kinematics.cross(n_c, x)  # u perpendicular to the rod (today's rounding)
    # crank about its shaft: Izz theta_dd = tau - (Z_C x GS) . f_S + Z_C . (r_c x m g)
    zc_gs = kinematics.cross(mech.Z_C, ck.GS)
    h_ax = crank_axial_inertia(mech) * ck.theta_dd
    if mech.general_bodies:
        h_ax = h_ax - crank_gravity_moments(mech, ck)
    mu = (kinematics.dot(zc_gs, (1.0 - lam) * F_c - u_perp) - (tau - h_ax)) / kinematics.dot(
        zc_gs, x
    )
    f_M = lam * F_c + u_perp + mu[..., None] * x  # force of the end effector on the coupler
    return -f_M
