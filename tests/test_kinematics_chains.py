"""``kinematics.chains``: closed-form inverse kinematics, the chain matrices and their rates."""

import numpy as np
import pytest
from conftest import assert_rel, central_difference, random_feasible_poses, time_derivative

from rapm_pin import kinematics
from rapm_pin.trajectory import reference_trajectory_at

# interior instants of the reference chew (ramp, opening, closing, biting)
T_CHECK = np.array([0.13, 0.41, 0.9, 1.37, 2.2, 3.71, 4.6])


def _chains(mech, t):
    tr = reference_trajectory_at(np.atleast_1d(t))
    return kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, tr.q, tr.qd, tr.qdd))


def test_inverse_kinematics_single_and_batch(mech):
    q = np.array([0.001, 0.0005, 0.01, 0.05])
    assert kinematics.inverse_kinematics(mech, q).shape == (6,)
    assert kinematics.inverse_kinematics(mech, q[None]).shape == (1, 6)
    with pytest.raises(ValueError, match=r"q must have shape \(4,\) or \(N, 4\), got \(3,\)"):
        kinematics.inverse_kinematics(mech, q[:3])


def test_home_is_zero(mech):
    np.testing.assert_allclose(kinematics.inverse_kinematics(mech, np.zeros(4)), 0.0, atol=1e-14)


def test_J_theta1_against_finite_differences(mech):
    q = random_feasible_poses(mech, 20, seed=4)
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
    fd = central_difference(lambda x: kinematics.inverse_kinematics(mech, x), q, 1e-5)
    assert_rel(ck.J_theta1, fd, 1e-7, "J_theta1")
    # Eq. (19)-(20): J_EE t_EE = Q_GS T_d theta_d, with Q_GS T_d the diagonal q_GS
    np.testing.assert_allclose(ck.Q_GS @ ck.T_d, np.eye(6) * ck.q_GS[:, None, :], atol=1e-18)
    np.testing.assert_allclose(ck.K @ ck.J_theta1, ck.motion.A, atol=1e-12)


def test_chain_rates_against_time_finite_differences(mech):
    ck = _chains(mech, T_CHECK)
    assert_rel(
        ck.theta_d, time_derivative(lambda t: _chains(mech, t).theta, T_CHECK), 1e-7, "theta_d"
    )
    assert_rel(
        ck.theta_dd, time_derivative(lambda t: _chains(mech, t).theta_d, T_CHECK), 1e-7, "theta_dd"
    )
    rates = kinematics.chain_rates_dot(mech, ck)
    for name in ("M_2GS", "A_EE", "B_SM", "C_EE", "D_EE", "q_GS", "J_EE"):
        fd = time_derivative(lambda t: getattr(_chains(mech, t), name), T_CHECK)
        assert_rel(rates[name], fd, 1e-7, name + "_dot")
    fd = time_derivative(lambda t: _chains(mech, t).J_theta1, T_CHECK)
    assert_rel(kinematics.J_theta1_dot(mech, ck, rates), fd, 1e-7, "J_theta1_dot")


def test_coupler_velocities_are_rigid(mech):
    ck = _chains(mech, T_CHECK)
    # Eq. (17): equal projections of V_S and V_M on S_iM_i
    lhs = np.einsum("nki,nki->nk", ck.SM, ck.V_S)
    rhs = np.einsum("nki,nki->nk", ck.SM, ck.V_M)
    assert_rel(lhs, rhs, 1e-12, "Eq. 17")


def test_against_golden_data(mech, traj, golden):
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd))
    assert_rel(ck.theta, golden["theta"], 1e-10, "theta")
    assert_rel(ck.theta_d, golden["theta_d"], 1e-10, "theta_d")
    assert_rel(ck.theta_dd, golden["theta_dd"], 1e-10, "theta_dd")
