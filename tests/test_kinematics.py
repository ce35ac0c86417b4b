import numpy as np
import pytest
from conftest import assert_rel, central_difference, random_feasible_poses, time_derivative

import rapm_pin as rp
from rapm_pin import kinematics
from rapm_pin.trajectory import reference_trajectory_at

# interior instants of the reference chew (ramp, opening, closing, biting)
T_CHECK = np.array([0.13, 0.41, 0.9, 1.37, 2.2, 3.71, 4.6])


def _motion(mech, t):
    tr = reference_trajectory_at(np.atleast_1d(t))
    return kinematics.ee_motion(mech, tr.q, tr.qd, tr.qdd)


def _chains(mech, t):
    return kinematics.chain_kinematics(mech, _motion(mech, t))


def test_shapes_single_and_batch(mech):
    q = np.array([0.001, 0.0005, 0.01, 0.05])
    th = kinematics.inverse_kinematics(mech, q)
    assert th.shape == (6,)
    assert kinematics.inverse_kinematics(mech, q[None]).shape == (1, 6)
    Z, g = kinematics.parasitic(mech, q)
    assert np.ndim(Z) == 0 and np.ndim(g) == 0
    assert kinematics.forward_kinematics(mech, th).shape == (4,)
    with pytest.raises(ValueError, match=r"q must have shape \(4,\) or \(N, 4\), got \(3,\)"):
        kinematics.inverse_kinematics(mech, q[:3])


def test_home_is_zero(mech):
    np.testing.assert_allclose(kinematics.inverse_kinematics(mech, np.zeros(4)), 0.0, atol=1e-14)
    Z, g = kinematics.parasitic(mech, np.zeros(4))
    assert abs(Z) < 1e-15 and g == 0.0


def test_round_trips(mech):
    q = random_feasible_poses(mech, 200, seed=1)
    theta = kinematics.inverse_kinematics(mech, q)
    q_back = kinematics.forward_kinematics(mech, theta)
    assert np.max(np.abs(q_back - q)) < 1e-10
    theta_back = kinematics.inverse_kinematics(mech, q_back)
    assert np.max(np.abs(theta_back - theta)) < 1e-10


def test_forward_kinematics_warm_start_and_info(mech, traj):
    theta = kinematics.inverse_kinematics(mech, traj.q[::50])
    q, info = kinematics.forward_kinematics(mech, theta, q0=traj.q[::50], return_info=True)
    assert np.all(info["iterations"] <= 2)
    assert np.max(info["residual"]) < 1e-13
    np.testing.assert_allclose(q, traj.q[::50], atol=1e-12)


def test_forward_kinematics_unreachable(mech):
    with pytest.raises(
        rp.WorkspaceError,
        match=r"sample 1: forward kinematics (did not converge|leaves a loop residual)",
    ):
        kinematics.forward_kinematics(mech, np.array([[0.0] * 6, [2.0, -2.0, 1.5, 0.0, 3.0, 0.0]]))


def test_condyles_stay_on_plane(mech, traj):
    m = kinematics.ee_motion(mech, traj.q)
    for T in mech.hkp.condyles:
        P = kinematics.point_position(m, T)
        off = P[:, 2] - (mech.hkp.p1 * P[:, 0] + mech.hkp.p2)
        assert np.max(np.abs(off)) < 1e-12
        assert np.all((P[:, 0] >= mech.hkp.x_range[0]) & (P[:, 0] <= mech.hkp.x_range[1]))


def test_parasitic_derivatives_against_finite_differences(mech):
    q = random_feasible_poses(mech, 20, seed=2)
    par = kinematics.parasitic_derivatives(mech, q)
    Zq = central_difference(lambda x: kinematics.parasitic_derivatives(mech, x).Z, q, 1e-4)
    gq = central_difference(lambda x: kinematics.parasitic_derivatives(mech, x).gamma, q, 1e-4)
    assert_rel(par.Z_q, Zq, 1e-7, "Z_q")
    assert_rel(par.gamma_q, gq, 1e-7, "gamma_q")
    Zqq = central_difference(lambda x: kinematics.parasitic_derivatives(mech, x).Z_q, q, 1e-4)
    gqq = central_difference(lambda x: kinematics.parasitic_derivatives(mech, x).gamma_q, q, 1e-4)
    assert_rel(par.Z_qq, Zqq, 1e-7, "Z_qq")
    assert_rel(par.gamma_qq, gqq, 1e-7, "gamma_qq")


@pytest.mark.parametrize("six_dof", [False, True])
def test_twist_jacobian_against_finite_differences(mech, six_dof):
    q = random_feasible_poses(mech, 10, seed=3)
    x = kinematics.full_pose(mech, q) if six_dof else q
    m = kinematics.ee_motion(mech, x, six_dof=six_dof)
    dR = central_difference(
        lambda y: kinematics.ee_motion(mech, y, six_dof=six_dof).R, x, 1e-5
    )  # (N,3,3,n)
    W = np.einsum("nijk,nlj->nkil", dR, m.R)  # dR/dq_k R^T = [w_k]x
    omega = np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], -1)  # (N,n,3)
    dp = central_difference(lambda y: kinematics.ee_motion(mech, y, six_dof=six_dof).p, x, 1e-5)
    assert_rel(m.A[:, :3], np.swapaxes(omega, 1, 2), 1e-7, "A omega rows")
    assert_rel(m.A[:, 3:], dp, 1e-7, "A v rows")


def test_task_motion_time_derivatives(mech):
    m = _motion(mech, T_CHECK)
    assert_rel(m.A_dot, time_derivative(lambda t: _motion(mech, t).A, T_CHECK), 1e-7, "A_dot")
    assert_rel(
        m.t_EE_dot, time_derivative(lambda t: _motion(mech, t).t_EE, T_CHECK), 1e-7, "t_EE_dot"
    )
    assert_rel(m.x6_d, time_derivative(lambda t: _motion(mech, t).x6, T_CHECK), 1e-7, "x6_d")
    assert_rel(m.x6_dd, time_derivative(lambda t: _motion(mech, t).x6_d, T_CHECK), 1e-7, "x6_dd")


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
    m = kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd)
    ck = kinematics.chain_kinematics(mech, m)
    assert_rel(m.x6[:, 2], golden["Z"], 1e-10, "Z")
    assert_rel(m.x6[:, 5], golden["gamma"], 1e-10, "gamma")
    assert_rel(m.x6_d[:, 2], golden["Z_d"], 1e-10, "Z_d")
    assert_rel(m.x6_dd[:, 5], golden["gamma_dd"], 1e-10, "gamma_dd")
    assert_rel(ck.theta, golden["theta"], 1e-10, "theta")
    assert_rel(ck.theta_d, golden["theta_d"], 1e-10, "theta_d")
    assert_rel(ck.theta_dd, golden["theta_dd"], 1e-10, "theta_dd")


def test_workspace_errors(mech):
    q = np.zeros((3, 4))
    q[2, 0] = 0.05  # far beyond what the couplers reach
    with pytest.raises(rp.WorkspaceError, match=r"^sample 2: chain \w+: no real crank solution"):
        kinematics.inverse_kinematics(mech, q)
    q = np.zeros((2, 4))
    q[1, 0] = -0.003  # condyles pushed behind x_range
    with pytest.raises(
        rp.WorkspaceError,
        match=r"^sample 1: left condyle at X = -0\.029 m, Y = 0\.072 m is outside hkp\.x_range",
    ):
        kinematics.inverse_kinematics(mech, q)
    J = np.tile(np.eye(6), (3, 1, 1))
    Jt = np.tile(np.eye(6)[:, :4], (3, 1, 1))
    Jt[2, :, 3] = Jt[2, :, 2]
    with pytest.raises(
        rp.WorkspaceError, match=r"^sample 7: all chains: J_theta1 is singular \(cond = "
    ):
        kinematics.check_conditioning(mech, J, Jt, sample_offset=5)


def test_incisor_position_matches_pose(mech):
    q = random_feasible_poses(mech, 5, seed=5)
    x6 = kinematics.full_pose(mech, q)
    R = kinematics.rotation_xyz(x6[:, 3], x6[:, 4], x6[:, 5])
    np.testing.assert_allclose(
        kinematics.incisor_position(mech, q), x6[:, :3] + R @ mech.end_effector.incisor, atol=1e-16
    )


def test_coupler_angles_rebuild_the_coupler_directions(mech):
    q = random_feasible_poses(mech, 10, seed=9)
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
    b, g = np.moveaxis(kinematics.coupler_angles(ck), -1, 0)
    rebuilt = np.stack([np.cos(b) * np.cos(g), np.sin(g), -np.sin(b) * np.cos(g)], -1)
    np.testing.assert_allclose(rebuilt, kinematics.coupler_directions(ck), atol=1e-14)
    np.testing.assert_allclose(
        np.linalg.norm(kinematics.coupler_directions(ck), axis=-1), 1.0, atol=1e-14
    )
