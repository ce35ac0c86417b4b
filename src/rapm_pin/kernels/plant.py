"""The lean plant with friction: DeNOC forward dynamics with HKP and motor friction (issue 25).

``forward_dynamics_friction`` extends ``online.forward_dynamics`` (the task-space mass matrix
from the DeNOC at probe accelerations) by the friction model of ``rapm_pin.friction``, solved as
the Pinocchio plant (``simulation.Plant``) does: the motors lose ``b theta_d + c tanh(theta_d /
w)``; a wrench ``w`` on the end effector acts as the crank torques ``-K^T w``
(``K^T = diag(q_GS) J_EE^-T``, Eq. 20), so the tangential force ``T_k = -mu |N_k| u_k`` at condyle
``k`` is the torque change ``-mu |N_k| h_k`` (``h_k`` of ``dynamics.friction_basis``, the same
torques the inverse dynamics adds). The dynamics is affine in the torques, so
``N = N0 + mu D |N|`` with ``D[:, k]`` the change of the normal forces per unit ``|N_k|``;
``friction.coupled_normal_forces`` solves it exactly on the sign quadrants with the uniqueness
check ``mu |D|_inf < 1``. Kernels allocate nothing and never raise.
"""

from __future__ import annotations

from numba import njit

from ..friction import coupled_normal_forces, motor_friction_power
from . import checks, dynamics, online
from .layout import B_VISC, C_COUL, MU, W_COUL

#: status: the HKP friction makes the normal forces ambiguous (``mu |D|_inf >= 1``); distinct
#: from the workspace statuses of ``online``
FRICTION_AMBIGUOUS = 100


def new_scratch():
    """The preallocated scratch of ``forward_dynamics_friction`` (a tuple of arrays).

    Returns:
        ``(v6 (6, 6), g (6, 2), h (6, 2), Lm (4, 4), dqdd (2, 4), v4 (4,), n2 (3, 2), D (2, 2),
        u (3,))``.
    """
    import numpy as np

    return (
        np.zeros((6, 6)),
        np.zeros((6, 2)),
        np.zeros((6, 2)),
        np.zeros((4, 4)),
        np.zeros((2, 4)),
        np.zeros(4),
        np.zeros((3, 2)),
        np.zeros((2, 2)),
        np.zeros(3),
    )


@njit(cache=True, error_model="numpy")
def forward_dynamics_friction(
    P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, scratch, q, qd, tau, bite, qdd, hkp
):
    """Task accelerations ``qdd (4,)`` and HKP forces ``hkp (2,)`` with friction.

    The same arguments as ``online.forward_dynamics`` plus ``scratch`` (``new_scratch()``; rows
    of its ``(6, 6)`` array hold ``theta, theta_d``, the motor friction, the torques after it,
    a probe's torques and a vector; ``D`` is left in ``scratch[7]``). Returns a status of
    ``online`` (the workspace checks at ``q``) or ``FRICTION_AMBIGUOUS``.
    """
    v6, g, h, Lm, dqdd, v4, n2, D, u = scratch
    theta, theta_d, tau_f, tau_eff, tau_k, y = v6[0], v6[1], v6[2], v6[3], v6[4], v6[5]
    online.crank_state(P, C, ws, w22, w33, w44, w63, w64, w66, wd, q, qd, theta, theta_d)
    dynamics.motor_friction(C, theta_d, tau_f)
    for i in range(6):
        tau_eff[i] = tau[i] - tau_f[i]
    status = online.forward_dynamics(
        P, C, opts, ws, w22, w33, w44, w63, w64, w66, wd, flags, q, qd, tau_eff, bite, qdd, hkp
    )
    mu = P[MU]
    if status != online.OK or mu == 0.0:
        return status
    v = online._views(ws, w22, w33, w44, w63, w64, w66, wd)
    t_EE, R, A, q_GS, J_EE, J_theta1 = v[3], v[5], v[8], v[16], v[26], v[27]
    c, W, Rr, B, M = v[40], v[41], v[42], v[43], v[45]
    LU = w66[4]  # the friction search's LU scratch (unused by the frictionless kernels)
    piv = online._friction_views(ws, w64, w66, wd)[16]
    dynamics.lu_factor_transpose(J_EE, LU, piv)
    dynamics.friction_basis(P, v[0], R, t_EE, q_GS, B, LU, piv, y, u, g, h)
    checks.cholesky(M, Lm)  # M: the task-space mass matrix that forward_dynamics solved with
    for k in range(2):
        for j in range(4):  # generalised force of the unit torque change -h_k
            s = 0.0
            for i in range(6):
                s -= J_theta1[i, j] * h[i, k]
            dqdd[k, j] = s
        checks.cholesky_solve(Lm, dqdd[k])
        for j in range(4):
            v4[j] = qdd[j] + dqdd[k, j]
        online._generalised_forces(
            P, C, qd, v4, bite, v[6], v[9], v[11], v[12], v[1], v[2], t_EE, v[4], v[7], v[10],
            R, v[19], v[20], v[21], q_GS, J_theta1, A, v[17], v[18], v[22], v[23], v[24], v[25],
            c, W, Rr,
        )  # fmt: skip
        for i in range(6):
            tau_k[i] = tau_eff[i] - h[i, k]
        dynamics.hkp_forces(P, v[0], R, J_EE, q_GS, c, tau_k, W, B, n2[2])
        D[0, k] = mu * (n2[2, 0] - hkp[0])
        D[1, k] = mu * (n2[2, 1] - hkp[1])
    n2[0, 0], n2[0, 1] = hkp[0], hkp[1]
    if coupled_normal_forces(n2[0], D, n2[1]) != 0:
        return FRICTION_AMBIGUOUS
    for k in range(2):
        magnitude = mu * abs(n2[1, k])
        for j in range(4):
            qdd[j] += magnitude * dqdd[k, j]
    hkp[0], hkp[1] = n2[1, 0], n2[1, 1]
    return online.OK


@njit(cache=True, error_model="numpy")
def friction_record(P, C, ws, w22, w33, w44, w63, w64, w66, wd, scratch, q, qd, hkp, out):
    """Friction powers and forces ``out (5,)`` at the task state ``q, qd`` (``Plant``'s record).

    The powers (W) dissipated at the left and right HKP, ``mu |N_k| u_k . v_k``, and in the
    motors (``friction.motor_friction_power``), then ``|T_L|, |T_R|`` (N); ``hkp (2,)``: the
    normal forces. Returns the loop residual of ``online.crank_state`` (NaN off the workspace).
    """
    v6, u = scratch[0], scratch[8]
    theta, theta_d, y = v6[0], v6[1], v6[5]
    res = online.crank_state(P, C, ws, w22, w33, w44, w63, w64, w66, wd, q, qd, theta, theta_d)
    out[2] = motor_friction_power(theta_d, C[:, B_VISC], C[:, C_COUL], C[:, W_COUL])
    mu = P[MU]
    v = online._views(ws, w22, w33, w44, w63, w64, w66, wd)
    t_EE, R = v[3], v[5]
    for k in range(2):
        out[k] = out[3 + k] = 0.0
        if mu == 0.0:
            continue
        dynamics.condyle_slip(P, R, t_EE, k, y, u)
        magnitude = mu * abs(hkp[k])
        out[k] = magnitude * (u[0] * y[0] + u[1] * y[1] + u[2] * y[2])
        out[3 + k] = magnitude * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) ** 0.5
    return res
