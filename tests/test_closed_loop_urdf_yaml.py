"""URDF + YAML as the authors of example-parallel-robots load it (``closed_loop.urdf_yaml``)."""

import numpy as np
import pinocchio as pin
import pytest
from closed_loop_peers import EPR

from rapm_pin.closed_loop import load_closed_loop
from rapm_pin.closed_loop.urdf_yaml import revolute_triples
from rapm_pin.errors import ConstraintModelError

DELTA = EPR / "robot_delta"

#: as the authors' ``completeRobotLoader`` (with ``simplifyModel``) gives them: nq, nv, ball
#: joints, rows, independent rows, mobility, motors
AUTHORS = {
    "5bar_linkage": (6, 6, 0, 6, 3, 3, 2),
    "5bar_linkage_iso3d": (5, 5, 0, 3, 3, 2, 2),
    "5bar_linkage_iso6d": (9, 8, 1, 6, 6, 2, 2),
    "5bar_linkage_iso6d_spherical": (9, 8, 1, 6, 6, 2, 2),
    "robot_delta": (14, 14, 0, 18, 9, 5, 2),
    "digit_like": (33, 27, 6, 18, 18, 9, 6),
}


def _masses(model: pin.Model) -> float:
    return sum(model.inertias[j].mass for j in range(1, model.njoints))


@pytest.mark.parametrize("name", list(AUTHORS))
def test_models_load_as_their_authors_load_them(name):
    cm = load_closed_loop(EPR / name)
    nq, nv, balls, rows, rank, mobility, motors = AUTHORS[name]
    shapes = [cm.model.joints[j].shortname() for j in range(1, cm.model.njoints)]
    assert (cm.model.nq, cm.model.nv, shapes.count("JointModelSpherical")) == (nq, nv, balls)
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility, len(cm.actuated)) == (
        rows,
        rank,
        mobility,
        motors,
    )
    # no massless intermediate body is left, and the moving mass is the URDF's
    raw = pin.buildModelFromUrdf(str(EPR / name / "robot.urdf"))
    assert _masses(cm.model) == pytest.approx(_masses(raw), rel=1e-12)
    assert revolute_triples(cm.model) == []
    if not name.endswith("_spherical"):  # there the ball comes from the YAML
        assert len(revolute_triples(raw)) == balls


def _ball_configuration(raw: pin.Model, new: pin.Model, q_raw: np.ndarray) -> np.ndarray:
    """The collapsed model's ``q`` at the raw model's ``q``: each ball the triple's rotation."""
    data = raw.createData()
    pin.forwardKinematics(raw, data, q_raw)
    q = pin.neutral(new)
    for j in range(1, new.njoints):
        joint, name = new.joints[j], new.names[j]
        old = raw.getJointId(name)
        if joint.shortname() != "JointModelSpherical":
            q[joint.idx_q] = q_raw[raw.joints[old].idx_q]
            continue
        first = old - 2  # the triple's first joint; its parent is the ball's parent
        rel = data.oMi[raw.parents[first]].actInv(data.oMi[old])
        rotation = new.jointPlacements[j].actInv(rel)
        assert np.abs(rotation.translation).max() < 1e-12  # the three axes meet at one point
        q[joint.idx_q : joint.idx_q + 4] = pin.Quaternion(rotation.rotation).coeffs()
    return q


@pytest.mark.parametrize("name", ["5bar_linkage_iso6d", "digit_like"])
def test_ball_joints_are_the_same_mechanism_as_the_triples(name):
    """Frame placements and kinetic energy of the revolute-triple tree are the ball tree's."""
    raw = pin.buildModelFromUrdf(str(EPR / name / "robot.urdf"))
    new = load_closed_loop(EPR / name).model
    rng = np.random.default_rng(3)
    raw_data, new_data = raw.createData(), new.createData()
    for _ in range(5):
        q_raw = rng.uniform(-1, 1, raw.nq)
        v_raw = rng.standard_normal(raw.nv)
        q = _ball_configuration(raw, new, q_raw)
        pin.forwardKinematics(raw, raw_data, q_raw, v_raw)
        pin.updateFramePlacements(raw, raw_data)
        pin.framesForwardKinematics(new, new_data, q)
        for f in new.frames:  # (those of the frozen intermediate bodies moved with them)
            old = raw.frames[raw.getFrameId(f.name)] if raw.existFrame(f.name) else None
            if old is not None and new.existJointName(raw.names[old.parentJoint]):
                expected = raw_data.oMf[raw.getFrameId(f.name)]
                got = new_data.oMf[new.getFrameId(f.name)]
                np.testing.assert_allclose(got.homogeneous, expected.homogeneous, atol=1e-12)
        # the ball's rate: the relative angular velocity of the triple's last body, local axes
        v = np.zeros(new.nv)
        for j in range(1, new.njoints):
            joint, old = new.joints[j], raw.getJointId(new.names[j])
            if joint.shortname() != "JointModelSpherical":
                v[joint.idx_v] = v_raw[raw.joints[old].idx_v]
                continue
            parent = raw.parents[old - 2]
            rel = raw_data.oMi[old].actInv(raw_data.oMi[parent])
            w = raw_data.v[old] - rel.act(raw_data.v[parent])
            v[joint.idx_v : joint.idx_v + 3] = w.angular
        energy_raw = pin.computeKineticEnergy(raw, raw_data, q_raw, v_raw)
        energy_new = pin.computeKineticEnergy(new, new_data, q, v)
        assert energy_new == pytest.approx(energy_raw, rel=1e-12)


def _folder(tmp_path, yaml_text: str, source=DELTA):
    folder = tmp_path / "robot"
    folder.mkdir(exist_ok=True)
    (folder / "robot.urdf").write_text((source / "robot.urdf").read_text())
    (folder / "robot.yaml").write_text(yaml_text)
    return folder


def test_ujoint_becomes_one_universal_joint(tmp_path):
    ujoint = "joint_name: ['free2_rod1']\njoint_type: ['UJOINT_ZY']\n"
    text = (DELTA / "robot.yaml").read_text() + ujoint
    cm = load_closed_loop(_folder(tmp_path, text))
    joint = cm.model.joints[cm.model.getJointId("free2_rod1")]
    assert joint.shortname() == "JointModelUniversal" and cm.model.nv == 15
    # the first axis is the joint frame's z, the second its (moved) y
    data = cm.model.createData()
    pin.computeJointJacobians(cm.model, data, pin.neutral(cm.model))
    S = pin.getJointJacobian(cm.model, data, cm.model.getJointId("free2_rod1"), pin.LOCAL)
    np.testing.assert_allclose(
        S[3:, joint.idx_v : joint.idx_v + 2], [[0, 0], [0, 1], [1, 0]], atol=1e-15
    )


def test_a_motor_frozen_by_fixed_is_reported(tmp_path):
    text = (DELTA / "robot.yaml").read_text() + "joint_name: ['mot1_rod1']\njoint_type: ['FIXED']\n"
    with pytest.warns(UserWarning, match=r"motor\(s\) \['mot1_rod1'\] are frozen by joint_type"):
        cm = load_closed_loop(_folder(tmp_path, text))
    assert cm.actuated == ("mot1_rod2",) and cm.frozen_motors == ("mot1_rod1",)
    assert not cm.model.existJointName("mot1_rod1") and cm.model.nv == 13


def test_free_flyer_root_on_request():
    fixed = load_closed_loop(EPR / "5bar_linkage_iso6d")
    floating = load_closed_loop(EPR / "5bar_linkage_iso6d", free_flyer=True)
    assert floating.model.joints[1].shortname() == "JointModelFreeFlyer"
    assert (floating.model.nq, floating.model.nv) == (fixed.model.nq + 7, fixed.model.nv + 6)
    assert floating.mobility == fixed.mobility + 6
    with pytest.raises(ConstraintModelError, match="free_flyer is for URDF"):
        load_closed_loop(EPR.parent / "mujoco_menagerie" / "cassie_dyn.xml", free_flyer=True)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            "joint_name: ['free2_rod1']\njoint_type: ['BALL']\n",
            r"robot.yaml: joint_type\[0\] = 'BALL' \(SPHERICAL, FIXED or UJOINT_ab",
        ),
        (
            "joint_name: ['free2_rod1']\njoint_type: ['UJOINT_ZZ']\n",
            r"joint_type\[0\] = 'UJOINT_ZZ'",
        ),
        ("joint_name: ['nowhere']\njoint_type: ['FIXED']\n", "joint_name: no joint 'nowhere'"),
        ("joint_name: ['a', 'b']\njoint_type: ['FIXED']\n", "'joint_name' and 'joint_type' differ"),
        ("joint_name: free2_rod1\njoint_type: FIXED\n", "field 'joint_name' is not a list"),
        ("joint_name: [3]\njoint_type: ['FIXED']\n", r"joint_name\[0\] = 3 is not a name"),
    ],
)
def test_malformed_joint_types_name_the_field(tmp_path, extra, message):
    folder = _folder(tmp_path, (DELTA / "robot.yaml").read_text() + extra)
    with pytest.raises(ConstraintModelError, match=message):
        load_closed_loop(folder)


def test_malformed_files_raise_the_package_error(tmp_path):
    folder = _folder(tmp_path, "closed_loop: [[a, b]\n")
    with pytest.raises(ConstraintModelError, match="robot.yaml: not valid YAML"):
        load_closed_loop(folder)
    folder = _folder(tmp_path, (DELTA / "robot.yaml").read_text())
    (folder / "robot.urdf").write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ConstraintModelError, match="robot.urdf: not a URDF Pinocchio can read"):
        load_closed_loop(folder)
    folder = _folder(tmp_path, "closed_loop: [['closedloop1_A']]\nname_mot: []\n")
    with pytest.raises(ConstraintModelError, match=r"closed_loop\[0\] is not a pair"):
        load_closed_loop(folder)


def test_a_motor_inside_a_triple_is_refused(tmp_path):
    source = EPR / "5bar_linkage_iso6d"
    text = (
        "closed_loop: [['closedloop6D_1B', 'closedloop6D_1A']]\nname_mot: ['part_4_part_6_rev0']\n"
    )
    with pytest.raises(ConstraintModelError, match="'part_4_part_6_rev0' is one of the revolute"):
        load_closed_loop(_folder(tmp_path, text, source))


def test_the_two_published_ball_joint_files_are_one_mechanism():
    """5bar_linkage_iso6d written with a revolute triple and with a YAML ``SPHERICAL`` joint.

    Two files, two routes of the loader (triple collapse, ``joint_type``). The ball's frame of the
    second file is turned by its ``rpy``: a closed state of the first, the ball's rotation
    expressed in that frame, is a closed state of the second, with the same effector pose and
    the same torques for the same motion.
    """
    triple = load_closed_loop(EPR / "5bar_linkage_iso6d")
    ball = load_closed_loop(EPR / "5bar_linkage_iso6d_spherical")
    j_t = triple.model.getJointId("part_4_part_6_rev2")
    j_b = ball.model.getJointId("spherical_free3")
    turn = ball.model.jointPlacements[j_b].rotation.T @ triple.model.jointPlacements[j_t].rotation
    rng = np.random.default_rng(11)
    q0 = triple.project_configuration(triple.q_reference)
    for _ in range(4):
        q_t = triple.project_configuration(
            pin.integrate(triple.model, q0, 0.05 * rng.standard_normal(8))
        )
        v_t = triple.null_space_basis(triple.jacobian(q_t)) @ rng.standard_normal(2)
        tau = rng.standard_normal(2)
        a_t, _ = triple.forward_dynamics(q_t, v_t, tau)
        q_b, v_b, a_b = np.empty(9), np.empty(8), np.empty(8)
        for j in range(1, ball.model.njoints):  # the same coordinates, the ball's turned
            jb, jt = (
                ball.model.joints[j],
                triple.model.joints[
                    triple.model.getJointId(
                        "part_4_part_6_rev2" if j == j_b else ball.model.names[j]
                    )
                ],
            )
            if j != j_b:
                q_b[jb.idx_q], v_b[jb.idx_v], a_b[jb.idx_v] = (
                    q_t[jt.idx_q],
                    v_t[jt.idx_v],
                    a_t[jt.idx_v],
                )
                continue
            rotation = pin.Quaternion(q_t[jt.idx_q : jt.idx_q + 4]).toRotationMatrix()
            q_b[jb.idx_q : jb.idx_q + 4] = pin.Quaternion(turn @ rotation).coeffs()
            # the ball's rates are in its moving frame, the same body in both files
            v_b[jb.idx_v : jb.idx_v + 3] = v_t[jt.idx_v : jt.idx_v + 3]
            a_b[jb.idx_v : jb.idx_v + 3] = a_t[jt.idx_v : jt.idx_v + 3]
        assert np.abs(ball.residual(q_b)).max() < 1e-12
        poses = []
        for cm, q in ((triple, q_t), (ball, q_b)):
            data = cm.model.createData()
            pin.framesForwardKinematics(cm.model, data, q)
            poses.append(data.oMf[cm.model.getFrameId("effector")].homogeneous)
        np.testing.assert_allclose(poses[1], poses[0], atol=1e-12)
        np.testing.assert_allclose(ball.inverse_dynamics(q_b, v_b, a_b).tau, tau, atol=1e-8)
