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

from ..friction import coupled_normal_forces, motor_friction_power
from . import checks, dynamics, online
from .jit import runtime_kernel
from .layout import B_VISC, C_COUL, MU, W_COUL

#: status: the HKP friction makes the normal forces ambiguous (``mu |D|_inf >= 1``); distinct
#: from the workspace statuses of ``online``
FRICTION_AMBIGUOUS = 100


@runtime_kernel
def forward_dynamics_friction(work, q, qd, tau, bite, qdd, hkp):
    """Task accelerations ``qdd (4,)`` and HKP forces ``hkp (2,)`` with friction.

    The same arguments as ``online.forward_dynamics`` (its scratch: the ``plant_*`` fields of
    the workspace; rows of ``plant_rows`` hold ``theta, theta_d``, the motor friction, the
    torques after it, a probe's torques and a vector; ``D`` is left in ``plant_D``). Returns a
    status of ``online`` (the workspace checks at ``q``) or ``FRICTION_AMBIGUOUS``.
    """
    rows, g, h, Lm, dqdd = (
        work.plant_rows,
        work.plant_g,
        work.plant_h,
        work.plant_Lm,
        work.plant_dqdd,
    )
    v4, n2, D, u = work.plant_v4, work.plant_n2, work.plant_D, work.plant_u
    theta, theta_d, tau_f, tau_eff, tau_k, y = rows[0], rows[1], rows[2], rows[3], rows[4], rows[5]
    P, C = work.P, work.C
    online.crank_state(work, q, qd, theta, theta_d)
    dynamics.motor_friction(C, theta_d, tau_f)
    for i in range(6):
        tau_eff[i] = tau[i] - tau_f[i]
    status = online.forward_dynamics(work, q, qd, tau_eff, bite, qdd, hkp)
    mu = P[MU]
    if status != online.OK or mu == 0.0:
        return status
    x6, R, J_EE, q_GS, J_theta1 = work.x6, work.R, work.J_EE, work.q_GS, work.J_theta1
    c, W, B = work.c, work.W, work.B
    LU, piv = work.LU, work.piv  # the friction search's LU scratch
    dynamics.lu_factor_transpose(J_EE, LU, piv)
    dynamics.friction_basis(P, x6, R, work.t_EE, q_GS, B, LU, piv, y, u, g, h)
    checks.cholesky(work.M, Lm)  # M: the task-space mass matrix that forward_dynamics solved with
    for k in range(2):
        for j in range(4):  # generalised force of the unit torque change -h_k
            s = 0.0
            for i in range(6):
                s -= J_theta1[i, j] * h[i, k]
            dqdd[k, j] = s
        checks.cholesky_solve(Lm, dqdd[k])
        for j in range(4):
            v4[j] = qdd[j] + dqdd[k, j]
        online._generalised_forces(work, qd, v4, bite, work.Rr)
        for i in range(6):
            tau_k[i] = tau_eff[i] - h[i, k]
        dynamics.hkp_forces(P, x6, R, J_EE, q_GS, c, tau_k, W, B, n2[2])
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


@runtime_kernel
def friction_record(work, q, qd, hkp, out):
    """Friction powers and forces ``out (5,)`` at the task state ``q, qd`` (``Plant``'s record).

    The powers (W) dissipated at the left and right HKP, ``mu |N_k| u_k . v_k``, and in the
    motors (``friction.motor_friction_power``), then ``|T_L|, |T_R|`` (N); ``hkp (2,)``: the
    normal forces. Returns the loop residual of ``online.crank_state`` (NaN off the workspace).
    """
    rows, u = work.plant_rows, work.plant_u
    theta, theta_d, y = rows[0], rows[1], rows[5]
    res = online.crank_state(work, q, qd, theta, theta_d)
    P, C = work.P, work.C
    out[2] = motor_friction_power(theta_d, C[:, B_VISC], C[:, C_COUL], C[:, W_COUL])
    mu = P[MU]
    t_EE, R = work.t_EE, work.R
    for k in range(2):
        out[k] = out[3 + k] = 0.0
        if mu == 0.0:
            continue
        dynamics.condyle_slip(P, R, t_EE, k, y, u)
        magnitude = mu * abs(hkp[k])
        out[k] = magnitude * (u[0] * y[0] + u[1] * y[1] + u[2] * y[2])
        out[3 + k] = magnitude * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) ** 0.5
    return res
