"""``kinematics.task``: parasitic motions (Eq. 5), the 6-D pose, the twist Jacobian, points."""

import numpy as np
import pytest
from conftest import assert_rel, central_difference, random_feasible_poses, time_derivative

from rapm_pin import kinematics
from rapm_pin.trajectory import reference_trajectory_at

# interior instants of the reference chew (ramp, opening, closing, biting)
T_CHECK = np.array([0.13, 0.41, 0.9, 1.37, 2.2, 3.71, 4.6])


def _motion(mech, t):
    tr = reference_trajectory_at(np.atleast_1d(t))
    return kinematics.ee_motion(mech, tr.q, tr.qd, tr.qdd)


def test_parasitic_single_sample_and_home(mech):
    Z, g = kinematics.parasitic(mech, np.array([0.001, 0.0005, 0.01, 0.05]))
    assert np.ndim(Z) == 0 and np.ndim(g) == 0
    Z, g = kinematics.parasitic(mech, np.zeros(4))
    assert abs(Z) < 1e-15 and g == 0.0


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


@pytest.mark.parametrize("counterpart", [False, True])
def test_twist_jacobian_against_finite_differences(mech, counterpart):
    q = random_feasible_poses(mech, 10, seed=3)
    x = kinematics.full_pose(mech, q) if counterpart else q
    m = kinematics.ee_motion(mech, x, counterpart=counterpart)
    dR = central_difference(
        lambda y: kinematics.ee_motion(mech, y, counterpart=counterpart).R, x, 1e-5
    )  # (N,3,3,n)
    W = np.einsum("nijk,nlj->nkil", dR, m.R)  # dR/dq_k R^T = [w_k]x
    omega = np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], -1)  # (N,n,3)
    dp = central_difference(
        lambda y: kinematics.ee_motion(mech, y, counterpart=counterpart).p, x, 1e-5
    )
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


def test_against_golden_data(mech, traj, golden):
    m = kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd)
    assert_rel(m.x6[:, 2], golden["Z"], 1e-10, "Z")
    assert_rel(m.x6[:, 5], golden["gamma"], 1e-10, "gamma")
    assert_rel(m.x6_d[:, 2], golden["Z_d"], 1e-10, "Z_d")
    assert_rel(m.x6_dd[:, 5], golden["gamma_dd"], 1e-10, "gamma_dd")


def test_incisor_position_matches_pose(mech):
    q = random_feasible_poses(mech, 5, seed=5)
    x6 = kinematics.full_pose(mech, q)
    R = kinematics.rotation_xyz(x6[:, 3], x6[:, 4], x6[:, 5])
    np.testing.assert_allclose(
        kinematics.incisor_position(mech, q), x6[:, :3] + R @ mech.end_effector.incisor, atol=1e-16
    )
    assert kinematics.incisor_position(mech, q[0]).shape == (3,)
