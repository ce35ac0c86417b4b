"""``kinematics.fk``: forward kinematics from crank angles (Gauss-Newton, least squares)."""

import numpy as np
import pytest
from conftest import random_feasible_poses

import rapm_pin as rp
from rapm_pin import kinematics


def test_single_sample_shape(mech):
    theta = kinematics.inverse_kinematics(mech, np.array([0.001, 0.0005, 0.01, 0.05]))
    assert kinematics.forward_kinematics(mech, theta).shape == (4,)


def test_round_trips(mech):
    q = random_feasible_poses(mech, 200, seed=1)
    theta = kinematics.inverse_kinematics(mech, q)
    q_back = kinematics.forward_kinematics(mech, theta)
    assert np.max(np.abs(q_back - q)) < 1e-10
    theta_back = kinematics.inverse_kinematics(mech, q_back)
    assert np.max(np.abs(theta_back - theta)) < 1e-10


def test_warm_start_and_info(mech, traj):
    theta = kinematics.inverse_kinematics(mech, traj.q[::50])
    q, info = kinematics.forward_kinematics(mech, theta, q0=traj.q[::50], return_info=True)
    assert np.all(info["iterations"] <= 2)
    assert np.max(info["residual"]) < 1e-13
    np.testing.assert_allclose(q, traj.q[::50], atol=1e-12)


def test_unreachable(mech):
    with pytest.raises(
        rp.WorkspaceError,
        match=r"sample 1: forward kinematics (did not converge|leaves a loop residual)",
    ):
        kinematics.forward_kinematics(mech, np.array([[0.0] * 6, [2.0, -2.0, 1.5, 0.0, 3.0, 0.0]]))
