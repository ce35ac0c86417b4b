"""The thirteen bodies of the DeNOC and their NOC in blocks (Eqs. 21-33 of the paper).

Bodies in the paper's order: ``crank_1, coupler_1, ..., crank_6, coupler_6, EE``. The system
twist is ``t = T_h T_d theta_d`` (Eqs. 22-23); ``T_h T_d`` has, per chain ``i``, the crank block
``M_1GS_i e_i^T`` and the coupler block ``C_EE_i K + D_EE_i M_1GS_i e_i^T``, and the
end-effector block ``K = J_EE^-1 Q_GS T_d``. The dense matrices (``T_h``, ``T_h_dot``, ``M``,
``W``) are here for reading the code next to the paper; the per-body inertias, wrenches and
Jacobians serve the dense solve, the Lagrangian model and the identification regressor.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import kinematics
from ..kernels import batch
from ..kernels.params import pack
from ..mechanism import Mechanism
from ..spatial import skew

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
    JQ_dot = np.linalg.solve(ck.J_EE, kinematics.block_diag_rows(Q_GS_dot) - r["J_EE"] @ JQ)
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
