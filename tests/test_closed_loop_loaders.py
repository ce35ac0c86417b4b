"""Closed-loop model files (``closed_loop.loaders``): URDF + YAML and MJCF, and their errors."""

import re

import numpy as np
import pinocchio as pin
import pytest
from closed_loop_peers import CASSIE, EPR, load_all

from rapm_pin.closed_loop import load_closed_loop
from rapm_pin.errors import ConstraintModelError

DELTA = EPR / "robot_delta"

WELD_MJCF = """<mujoco model="weld_chain">
  <worldbody>
    <body name="b1" pos="0.5 0 0">
      <inertial pos="0.3 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <joint name="j1" type="hinge" axis="0 1 0"/>
      <body name="b2" pos="0.6 0 0">
        <inertial pos="0.5 0 0" mass="2" diaginertia="0.02 0.02 0.02"/>
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <body name="b3" pos="1.0 0 0">
          <inertial pos="0.3 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
          <joint name="j3" type="hinge" axis="0 1 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality><weld name="tip" body1="b3" body2="b1"/></equality>
  <actuator><motor name="m1" joint="j1" gear="3"/></actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def models():
    return load_all()


def test_cassie_springs_and_gears_come_from_the_file(models):
    cm = models["cassie"]
    shin = cm.model.joints[cm.model.getJointId("left-shin")]
    heel = cm.model.joints[cm.model.getJointId("right-heel-spring")]
    assert cm.stiffness[shin.idx_v] == 1500 and cm.stiffness[heel.idx_v] == 1250
    assert np.count_nonzero(cm.stiffness) == 4
    assert list(cm.gear) == [25, 25, 16, 16, 50] * 2
    q = cm.project_configuration(cm.q_reference)
    q_bent = q.copy()
    q_bent[shin.idx_q] += 0.01
    tau = cm.passive_torques(q_bent, np.zeros(cm.model.nv))
    assert tau[shin.idx_v] == pytest.approx(-1500 * (q_bent[shin.idx_q] - 0.0), rel=1e-12)


def test_constraint_names_come_from_the_files():
    cassie = load_closed_loop(CASSIE)
    assert cassie.names == (  # the file's (MuJoCo's) order
        "connect left-plantar-rod-left-foot",
        "connect left-achilles-rod-left-heel-spring",
        "connect right-plantar-rod-right-foot",
        "connect right-achilles-rod-right-heel-spring",
    )
    assert load_closed_loop(DELTA).names[0] == "closedloop1_A=closedloop1_B"


def _write(tmp_path, text, name="robot.xml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_mjcf_second_top_level_body_is_a_second_tree(tmp_path):
    """A free box beside Cassie: MuJoCo's second tree, kept (nv + 6), checked at load."""
    text = (
        CASSIE.read_text()
        .replace(
            "  </worldbody>",
            '    <body name="box"><inertial pos="0 0 0" '
            'mass="1" diaginertia="1 1 1"/><freejoint/></body>\n  </worldbody>',
        )
        .replace("<keyframe>", "<!--")
        .replace("</keyframe>", "-->")
    )
    cm = load_closed_loop(_write(tmp_path, text))
    assert (cm.model.nq, cm.model.nv, cm.mobility) == (42, 38, 28)
    box = cm.model.frames[cm.model.getFrameId("box", pin.BODY)]
    assert cm.model.inertias[box.parentJoint].mass == 1.0


def test_mjcf_what_cannot_be_represented_is_refused_or_dropped(tmp_path):
    text = CASSIE.read_text().replace(
        "<equality>",
        '<tendon><fixed name="shins"><joint joint="left-shin" coef="1"/></fixed>'
        '</tendon>\n  <equality>\n    <tendon name="tie" tendon1="shins"/>',
    )
    text = re.sub(r'(<motor name="left-foot" +)joint="left-foot"', r'\1site="s"', text)
    text = text.replace('<joint name="left-foot"', '<site name="s"/><joint name="left-foot"')
    path = _write(tmp_path, text)
    with pytest.raises(
        ConstraintModelError,
        match=r"cannot be represented: equality 'tie' \(tendon\): no rigid-row equivalent; "
        r"actuator 'left-foot': site transmission \(only hinge/slide joints, fixed tendons\)",
    ):
        load_closed_loop(path)
    with pytest.warns(UserWarning, match="dropped equality 'tie'"):
        cm = load_closed_loop(path, strict=False)
    assert len(cm.actuators) == 9 and "left-foot" not in cm.actuators
    assert cm.mujoco.dropped[0].startswith("equality 'tie'")


def test_yaml_errors_name_the_file_and_field(tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    (folder / "robot.urdf").write_text((DELTA / "robot.urdf").read_text())
    (folder / "robot.yaml").write_text(
        "closed_loop: [['closedloop1_A', 'nowhere']]\ntype: ['6d']\nname_mot: ['mot1_rod1']\n"
    )
    with pytest.raises(
        ConstraintModelError, match=r"robot.yaml: closed_loop\[0\]: no frame 'nowhere'"
    ):
        load_closed_loop(folder)
    (folder / "robot.yaml").write_text("closed_loop: []\nname_mot: []\nspeed: 3\n")
    with pytest.raises(
        ConstraintModelError, match=r"robot.yaml: unsupported field\(s\) \['speed'\]"
    ):
        load_closed_loop(folder)
    (folder / "robot.yaml").write_text(
        "closed_loop: [['closedloop1_A', 'closedloop1_B']]\ntype: ['2d']\nname_mot: []\n"
    )
    with pytest.raises(ConstraintModelError, match=r"type\[0\] = '2d' \(3d or 6d\)"):
        load_closed_loop(folder)


def test_yaml_spherical_joint_type_is_applied(tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    (folder / "robot.urdf").write_text((DELTA / "robot.urdf").read_text())
    (folder / "robot.yaml").write_text(
        (DELTA / "robot.yaml").read_text()
        + "joint_name: ['free2_rod1']\njoint_type: ['SPHERICAL']\n"
    )
    cm = load_closed_loop(folder)
    assert cm.model.nq == cm.model.nv + 1
    assert cm.model.joints[cm.model.getJointId("free2_rod1")].shortname() == "JointModelSpherical"


def test_mjcf_weld_between_moving_bodies(tmp_path):
    """A weld of b3 to its grand-parent b1 locks j2 and j3 (6 rows of rank 2) and leaves j1."""
    cm = load_closed_loop(_write(tmp_path, WELD_MJCF))
    assert cm.names == ("tip",) and cm.constraints[0].type == pin.ContactType.CONTACT_6D
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility) == (6, 2, 1)
    assert list(cm.gear) == [3.0] and cm.actuated == ("j1",)
    q = cm.project_configuration(np.array([0.3, 0.2, -0.1]))
    np.testing.assert_allclose(q[1:], [0.0, 0.0], atol=1e-12)  # the welded relative pose
    a, _ = cm.forward_dynamics(q, np.array([0.5, 0.0, 0.0]), np.array([1.0]))
    np.testing.assert_allclose(cm.inverse_dynamics(q, np.array([0.5, 0.0, 0.0]), a).tau, [1.0])


def test_mjcf_gravity_option_and_geom_inertia(tmp_path):
    text = WELD_MJCF.replace("<worldbody>", '<option gravity="0 0 -1.62"/>\n  <worldbody>')
    cm = load_closed_loop(_write(tmp_path, text))
    np.testing.assert_allclose(cm.model.gravity.linear, [0, 0, -1.62])
    text = WELD_MJCF.replace(
        '<inertial pos="0.3 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>\n      <joint name="j1"',
        '<geom type="sphere" size="0.1" pos="0.3 0 0"/>\n      <joint name="j1"',
    )
    cm = load_closed_loop(_write(tmp_path, text))  # MuJoCo's inertia of the geom
    inertia = cm.model.inertias[cm.model.getJointId("j1")]
    assert inertia.mass == pytest.approx(1000 * 4 / 3 * np.pi * 0.1**3, rel=1e-12)
    np.testing.assert_allclose(inertia.lever, [0.3, 0, 0], atol=1e-15)


def test_yaml_fixed_joint_type_freezes_the_joint(tmp_path):
    folder = tmp_path / "robot"
    folder.mkdir()
    (folder / "robot.urdf").write_text((DELTA / "robot.urdf").read_text())
    (folder / "robot.yaml").write_text(
        (DELTA / "robot.yaml").read_text() + "joint_name: ['free1_rod3']\njoint_type: ['FIXED']\n"
    )
    cm = load_closed_loop(folder)
    assert cm.model.nv == 13 and not cm.model.existJointName("free1_rod3")
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility) == (18, 9, 4)
