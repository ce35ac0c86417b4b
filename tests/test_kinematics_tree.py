"""``kinematics.tree``: the coupler frames and the URDF joint values (frames: ``test_urdf``)."""

import numpy as np
from conftest import random_feasible_poses

from rapm_pin import kinematics


def test_coupler_angles_rebuild_the_coupler_directions(mech):
    q = random_feasible_poses(mech, 10, seed=9)
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
    b, g = np.moveaxis(kinematics.coupler_angles(ck), -1, 0)
    rebuilt = np.stack([np.cos(b) * np.cos(g), np.sin(g), -np.sin(b) * np.cos(g)], -1)
    np.testing.assert_allclose(rebuilt, kinematics.coupler_directions(ck), atol=1e-14)
    np.testing.assert_allclose(
        np.linalg.norm(kinematics.coupler_directions(ck), axis=-1), 1.0, atol=1e-14
    )


def test_tree_joint_values_from_task_and_6d_poses_agree(mech):
    q = random_feasible_poses(mech, 10, seed=10)
    values = kinematics.tree_joint_values(mech, q)
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
    x6 = kinematics.full_pose(mech, q)
    for k, joint in enumerate(("PX", "PY", "PZ", "RX", "RY", "RZ")):
        np.testing.assert_array_equal(values[joint], x6[:, k])
    for k, c in enumerate(mech.chains):
        np.testing.assert_array_equal(values[f"{c.name}_crank"], ck.theta[:, k])
    six = kinematics.tree_joint_values(mech, x6, counterpart=True)
    assert six.keys() == values.keys()
    for name in values:
        np.testing.assert_allclose(six[name], values[name], rtol=0, atol=1e-14, err_msg=name)
