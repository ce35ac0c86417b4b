"""The projected regressor from the DeNOC side: Newton-Euler of each body, linear in its parameters.

For a body with frame origin ``O``, rotation ``R`` (body to ``{S}``), angular velocity ``omega``,
angular acceleration ``omega_dot`` and the classical acceleration ``a_O`` of ``O``, the
Newton-Euler wrench about ``O`` (the inertia wrench minus gravity, Eqs. 27-33 moved to the frame
origin) is, in body coordinates (subscript ``l``) and with ``h = m c``,

    f_l = m (a_l - g_l) + omega_dot_l x h + omega_l x (omega_l x h)
    n_l = I_O omega_dot_l + omega_l x I_O omega_l + h x (a_l - g_l),

linear in ``(m, h, I_O)``. Its generalised force on the task rates is ``J_omega^T n + J_O^T f``,
with ``J_omega``, ``J_O`` the Jacobians of the body's angular velocity and of the velocity of
``O`` with respect to ``q_EE_dot``. The body motions come from the kinematics
(``ee_motion``/``chain_kinematics``): the crank turns about its shaft (``O = G_i`` fixed), the
coupler's angular velocity is Eq. (14) (no spin) with ``O = S_i``, the mandible moves with
``t_EE`` (``O = O_M``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import kinematics
from ..mechanism import Mechanism
from ..spatial import skew
from .parameters import friction_speeds, parameter_layout
from .regressor import ProjectedRegressor, friction_columns

# symmetric basis matrices of I_xx, I_xy, I_yy, I_xz, I_yz, I_zz (Pinocchio's order)
_PAIRS = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))
_INERTIA_BASIS = np.zeros((6, 3, 3))
for _p, (_i, _j) in enumerate(_PAIRS):
    _INERTIA_BASIS[_p, _i, _j] = _INERTIA_BASIS[_p, _j, _i] = 1.0


def body_wrench_regressor(
    R: np.ndarray, omega: np.ndarray, omega_dot: np.ndarray, a_O: np.ndarray, gravity: np.ndarray
) -> np.ndarray:
    """``(..., 6, 10)``: Newton-Euler wrench ``[moment about O; force]`` per parameter.

    In body coordinates, one column for each of the ten parameters (Pinocchio's order).

    Args:
        R: ``(..., 3, 3)`` body rotation (body to ``{S}``).
        omega: ``(..., 3)`` angular velocity in ``{S}``.
        omega_dot: ``(..., 3)`` angular acceleration in ``{S}``.
        a_O: ``(..., 3)`` classical acceleration of the frame origin in ``{S}``.
        gravity: ``(3,)`` gravity in ``{S}``.

    Returns:
        The columns in body coordinates (rotate with ``R`` for ``{S}``).
    """
    Rt = np.swapaxes(R, -1, -2)
    w = np.einsum("...ij,...j->...i", Rt, omega)
    wd = np.einsum("...ij,...j->...i", Rt, omega_dot)
    a = np.einsum("...ij,...j->...i", Rt, a_O - gravity)
    out = np.zeros(w.shape[:-1] + (6, 10))
    out[..., 3:, 0] = a
    eye = np.eye(3)
    for k in range(3):
        e = np.broadcast_to(eye[k], w.shape)
        out[..., 3:, 1 + k] = kinematics.cross(wd, e) + kinematics.cross(w, kinematics.cross(w, e))
        out[..., :3, 1 + k] = kinematics.cross(e, a)
    for p in range(6):
        Bw = w @ _INERTIA_BASIS[p]  # B symmetric
        out[..., :3, 4 + p] = wd @ _INERTIA_BASIS[p] + kinematics.cross(w, Bw)
    return out


def _project(R, J_omega, J_O, columns) -> np.ndarray:
    """``J_omega^T R n_l + J_O^T R f_l`` for the columns ``(..., 6, c)``: ``(..., n, c)``."""
    Jw_l = np.swapaxes(R, -1, -2) @ J_omega
    out = np.swapaxes(Jw_l, -1, -2) @ columns[..., :3, :]
    if J_O is not None:
        out = out + np.swapaxes(np.swapaxes(R, -1, -2) @ J_O, -1, -2) @ columns[..., 3:, :]
    return out


def _frame_from_axis(x: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotations whose first column is the unit vector ``x``.

    Any spin about ``x`` does: the coupler's parameters do not depend on it.
    """
    ref = np.where(np.abs(x[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    y = kinematics.cross(x, ref)
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    return np.stack([x, y, kinematics.cross(x, y)], -1)


def inertial_regressor(mech: Mechanism, ck: kinematics.ChainKinematics) -> np.ndarray:
    """``(N, 4, P_inertial)``: the body columns of ``Y`` on the motion of ``ck``.

    ``ck`` must carry rates and accelerations, e.g.
    ``chain_kinematics(mech, ee_motion(mech, q, qd, qdd))``.

    Args:
        mech: the mechanism (its layout of ``pi``).
        ck: the chain kinematics of ``N`` samples.

    Returns:
        ``(N, 4, P_inertial)``: ``Y`` restricted to the inertial parameters.
    """
    lay = parameter_layout(mech)
    motion = ck.motion
    N, n = motion.A.shape[0], motion.A.shape[2]
    Y = np.zeros((N, n, lay.viscous[0]))
    g = np.asarray(mech.gravity, float)
    A = motion.A
    # velocity of M_i per unit task rate: v + omega x r_M
    J_VM = A[:, None, 3:, :] - skew(ck.r_M) @ A[:, None, :3, :]  # (N, 6, 3, n)
    zc_gs = kinematics.cross(mech.Z_C, ck.GS)  # velocity of S_i per unit theta_d
    J_th = ck.J_theta1  # (N, 6, n)
    c, s = np.cos(ck.theta), np.sin(ck.theta)
    Rz = np.zeros((N, 6, 3, 3))
    Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1], Rz[..., 2, 2] = c, -s, s, c, 1.0
    L2 = (mech.coupler_length**2)[:, None]

    # cranks: frame {C_i} at G_i, omega = Z_C theta_d, G_i fixed
    R_C = mech.R_C0 @ Rz
    Zc = np.broadcast_to(mech.Z_C, ck.theta.shape + (3,))
    cols = body_wrench_regressor(
        R_C, Zc * ck.theta_d[..., None], Zc * ck.theta_dd[..., None], np.zeros_like(Zc), g
    )
    J_w = Zc[..., :, None] * J_th[..., None, :]
    crank = _project(R_C, J_w, None, cols)  # (N, 6, n, 10)

    # couplers: frame at S_i with X along S_i M_i, Eq. (14)
    x = ck.SM / mech.coupler_length[:, None]
    R_N = _frame_from_axis(x)
    omega = kinematics.cross(ck.SM, ck.V_M - ck.V_S) / L2
    omega_d = kinematics.cross(ck.SM, ck.A_M - ck.A_S) / L2
    cols = body_wrench_regressor(R_N, omega, omega_d, ck.A_S, g)
    J_VS = zc_gs[..., :, None] * J_th[..., None, :]
    J_w = skew(ck.SM) @ (J_VM - J_VS) / (mech.coupler_length**2)[:, None, None]
    full = _project(R_N, J_w, J_VS, cols)  # (N, 6, n, 10)
    coupler = np.stack(
        [full[..., 0], full[..., 1], full[..., 6] + full[..., 9]], -1
    )  # m, mc_x, I_t

    for k in range(mech.n_chains):
        Y[:, :, lay.crank[k]] = crank[:, k]
        Y[:, :, lay.coupler[k]] = coupler[:, k]

    # mandible: frame {M} at O_M, twist t_EE = A q_EE_dot
    cols = body_wrench_regressor(
        motion.R, motion.t_EE[:, :3], motion.t_EE_dot[:, :3], motion.t_EE_dot[:, 3:], g
    )
    Y[:, :, lay.mandible] = _project(motion.R, A[:, :3], A[:, 3:], cols)
    return Y


def bite_term(mech: Mechanism, motion: kinematics.EEMotion, bite_force: ArrayLike) -> np.ndarray:
    """``(N, n)``: ``-A^T [r_b x f; f]``, the known part of the projected torques.

    ``f`` is the food's force on the mandible at the bite point.

    Args:
        mech: the mechanism (its bite point).
        motion: the end-effector motion of ``N`` samples.
        bite_force: ``f`` ``(N, 3)`` or ``(3,)`` (N, in ``{S}``).

    Returns:
        ``(N, n)`` (N, N*m).
    """
    f = np.broadcast_to(np.asarray(bite_force, float), motion.p.shape)
    r_b = np.einsum("nij,j->ni", motion.R, mech.end_effector.bite_point)
    w = np.concatenate([kinematics.cross(r_b, f), f], -1)
    return -np.einsum("nji,nj->ni", motion.A, w)


def denoc_regressor(
    mech: Mechanism,
    q: ArrayLike,
    qd: ArrayLike | None,
    qdd: ArrayLike | None,
    bite_force: ArrayLike | None = None,
    *,
    w: ArrayLike | None = None,
    check: bool = True,
    allow_near_singular: bool = False,
) -> ProjectedRegressor:
    """The projected regressor from the kinematics and Newton-Euler per body.

    Args:
        mech: the mechanism (geometry; its inertial values are not used).
        q: ``(N, 4)`` task poses ``q_EE = [X, Y, alpha, beta]`` (m, rad).
        qd: ``(N, 4)`` their rates.
        qdd: ``(N, 4)`` their accelerations.
        bite_force: ``(N, 3)`` force of the food on the mandible (N, in ``{S}``), default none.
        w: regularisation speeds of the Coulomb friction (scalar or ``(6,)``, rad/s).
        check: run the workspace checks of ``chain_kinematics``.
        allow_near_singular: accept near-singular samples with a warning.

    Returns:
        ``ProjectedRegressor`` with ``J_theta1^T tau = Y pi + known``.

    Raises:
        WorkspaceError: a sample is outside the workspace (``check``).
    """
    w = friction_speeds(mech, w)
    motion = kinematics.ee_motion(mech, q, qd, qdd)
    ck = kinematics.chain_kinematics(
        mech, motion, check=check, allow_near_singular=allow_near_singular
    )
    N = motion.A.shape[0]
    f = np.zeros((N, 3)) if bite_force is None else np.atleast_2d(np.asarray(bite_force, float))
    Y = np.concatenate(
        [inertial_regressor(mech, ck), friction_columns(ck.J_theta1, ck.theta_d, w)], -1
    )
    return ProjectedRegressor(Y, bite_term(mech, motion, f), ck.J_theta1, ck.theta_d)
