import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from conftest import random_feasible_poses

from rapm_pin import kinematics
from rapm_pin.urdf import reference_urdf_path, urdf_string


def test_checked_in_urdf_is_regenerated_identically(mech):
    assert reference_urdf_path().read_text() == urdf_string(mech)


def _expected_frames(mech, q):
    """Every named point of the URDF, from the kinematics module: name -> (N, 3)."""
    m = kinematics.ee_motion(mech, q)
    ck = kinematics.chain_kinematics(mech, m)
    out = {
        "mandible": m.p,
        "condyle_L": kinematics.point_position(m, mech.hkp.condyle_left),
        "condyle_R": kinematics.point_position(m, mech.hkp.condyle_right),
        "incisor": kinematics.point_position(m, mech.end_effector.incisor),
        "bite_point": kinematics.point_position(m, mech.end_effector.bite_point),
    }
    for k, c in enumerate(mech.chains):
        S = mech.G[k] + ck.GS[:, k]
        out[f"{c.name}_crank"] = np.broadcast_to(mech.G[k], S.shape)
        out[f"{c.name}_u"] = S
        out[f"{c.name}_coupler"] = S
        out[f"{c.name}_M_coupler"] = S + ck.SM[:, k]
        out[f"{c.name}_M_ee"] = m.p + ck.r_M[:, k]
    return out, m, ck


@pytest.fixture(scope="module")
def poses(mech):
    return random_feasible_poses(mech, 50, seed=11)


def test_pinocchio_frames_match_kinematics(mech, poses):
    model = pin.buildModelFromUrdf(str(reference_urdf_path()))
    data = model.createData()
    assert model.nq == model.nv == 24
    values = kinematics.tree_joint_values(mech, poses)
    expected, m, ck = _expected_frames(mech, poses)
    worst = 0.0
    for n in range(len(poses)):
        qt = np.zeros(model.nq)
        for name, v in values.items():
            qt[model.joints[model.getJointId(name)].idx_q] = v[n]
        pin.framesForwardKinematics(model, data, qt)
        for fname, pos in expected.items():
            worst = max(
                worst,
                np.max(np.abs(data.oMf[model.getFrameId(fname, pin.BODY)].translation - pos[n])),
            )
        np.testing.assert_allclose(
            data.oMf[model.getFrameId("mandible", pin.BODY)].rotation, m.R[n], atol=1e-12
        )
        # crank frame X axis points from G to S
        Rc = data.oMf[model.getFrameId(f"{mech.chain_names[0]}_crank", pin.BODY)].rotation
        np.testing.assert_allclose(Rc[:, 0] * mech.crank_radius[0], ck.GS[n, 0], atol=1e-12)
    assert worst < 1e-9


def test_yourdfpy_frames_match_kinematics(mech, poses):
    robot = yourdfpy.URDF.load(
        str(reference_urdf_path()), load_meshes=False, build_scene_graph=True
    )
    values = kinematics.tree_joint_values(mech, poses)
    expected, _, _ = _expected_frames(mech, poses)
    worst = 0.0
    for n in range(len(poses)):
        robot.update_cfg({name: float(v[n]) for name, v in values.items()})
        for fname, pos in expected.items():
            worst = max(worst, np.max(np.abs(robot.get_transform(fname)[:3, 3] - pos[n])))
    assert worst < 1e-9


def test_inertias_in_the_urdf(mech):
    model = pin.buildModelFromUrdf(str(reference_urdf_path()))
    total = sum(model.inertias[i].mass for i in range(model.njoints))
    expected = mech.end_effector.mass + float(np.sum(mech.crank_mass) + np.sum(mech.coupler_mass))
    assert total == pytest.approx(expected, rel=1e-14)
    jid = model.getJointId("RZ")
    np.testing.assert_allclose(
        model.inertias[jid].inertia, mech.end_effector.com_inertia, rtol=1e-14
    )
