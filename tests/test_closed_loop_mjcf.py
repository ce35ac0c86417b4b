"""MJCF through MuJoCo's compiler (``closed_loop.mjcf``): every model checked against MuJoCo."""

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from closed_loop_peers import CASSIE, PEERS, constraint_dynamics, static_scale

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop, mjcf
from rapm_pin.errors import ConstraintModelError

REPRO = PEERS / "repro"
ROBOTIQ = PEERS / "mujoco_menagerie" / "robotiq_2f85" / "2f85.xml"
OWN = Path(__file__).parent / "data" / "mjcf"
FILES = {
    "robotiq_2f85": ROBOTIQ,
    "cassie": CASSIE,
    "five_bar_classes": OWN / "five_bar_classes.xml",
    "site_connect": OWN / "site_connect.xml",
    "weld_relpose": OWN / "weld_relpose.xml",
    "site_weld": OWN / "site_weld.xml",
    "joint_polycoef": OWN / "joint_polycoef.xml",
    "connect_joint_pos": REPRO / "connect_joint_pos.xml",
}
#: nq, nv, rows, independent rows, mobility, actuators
EXPECTED = {
    "robotiq_2f85": (8, 8, 7, 5, 3, 1),
    "cassie": (35, 32, 12, 10, 22, 10),
    "five_bar_classes": (4, 4, 3, 2, 2, 2),
    "site_connect": (6, 5, 3, 3, 2, 2),
    "weld_relpose": (4, 4, 6, 3, 1, 2),
    "site_weld": (8, 7, 6, 6, 1, 1),
    "joint_polycoef": (4, 4, 4, 3, 1, 1),
    "connect_joint_pos": (3, 3, 3, 2, 1, 1),
}
PIN_JOINT = {0: "FreeFlyer", 1: "Spherical", 2: "P", 3: "R"}  # MuJoCo type -> Pinocchio name


@pytest.fixture(scope="module")
def models():
    return {name: load_closed_loop(path) for name, path in FILES.items()}


def mujoco_data(cm, q, v=None):
    """MuJoCo's data at a Pinocchio state (``mj_forward``)."""
    ref = cm.mujoco
    data = mujoco.MjData(ref.model)
    data.qpos[:] = ref.qpos(q)
    data.qvel[:] = 0.0 if v is None else ref.velocity_map(q) @ v
    mujoco.mj_forward(ref.model, data)
    return data


def mujoco_force(cm, q, v, a):
    """MuJoCo's ``M qacc + qfrc_bias - qfrc_passive`` in Pinocchio's coordinates."""
    ref = cm.mujoco
    data = mujoco_data(cm, q, v)
    M = np.zeros((ref.model.nv, ref.model.nv))
    mujoco.mj_fullM(ref.model, data, M)
    T = ref.velocity_map(q)
    return T.T @ (M @ ref.qacc(q, v, a) + data.qfrc_bias - data.qfrc_passive)


def mujoco_equality_residual(cm, q):
    data = mujoco_data(cm, q)
    return data.efc_pos[data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]


@pytest.mark.parametrize("name", list(FILES))
def test_loads_as_published_and_agrees_with_mujoco_on_the_structure(models, name):
    cm = models[name]
    m = cm.mujoco.model
    nq, nv, rows, rank, mobility, n_act = EXPECTED[name]
    assert (cm.model.nq, cm.model.nv) == (m.nq, m.nv) == (nq, nv)
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility, len(cm.actuators)) == (
        rows,
        rank,
        mobility,
        n_act,
    )
    for j in range(m.njnt):
        joint = cm.model.joints[cm.model.getJointId(mjcf.joint_name(m, j))]
        assert PIN_JOINT[int(m.jnt_type[j])] in joint.shortname()
    moving = sum(m.body_mass[b] for b in range(1, m.nbody) if m.body_weldid[b] != 0)
    pin_moving = sum(cm.model.inertias[j].mass for j in range(1, cm.model.njoints))
    assert pin_moving == pytest.approx(moving, rel=1e-12)
    assert len(cm.names) == m.neq
    assert cm.actuators == tuple(
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or f"actuator {i}"
        for i in range(m.nu)
    )
    worst = mjcf.check_against_mujoco(cm)  # what the loader checked, at the same points
    assert max(worst.values()) < 1e-13


@pytest.mark.parametrize("name", list(FILES))
def test_random_consistent_motions_reproduce_mujoco(models, name):
    """Forward dynamics of random torques, then inverse dynamics, against MuJoCo's forces.

    The closure found by ``project_configuration`` closes MuJoCo's equality rows; the
    inverse dynamics returns the torques and ``S^T tau + J_c^T lambda`` is MuJoCo's ``M qacc +
    qfrc_bias - qfrc_passive``; ``pin.constraintDynamics`` gives the same accelerations.
    """
    cm = models[name]
    rng = np.random.default_rng(21)
    q0 = cm.project_configuration(cm.q_reference)
    for _ in range(3):
        q = cm.project_configuration(
            pin.integrate(cm.model, q0, 0.05 * rng.standard_normal(cm.model.nv))
        )
        assert np.abs(mujoco_equality_residual(cm, q)).max() < 1e-10
        J = cm.jacobian(q)
        N = cm.null_space_basis(J)
        v = N @ rng.standard_normal(N.shape[1])
        passive = cm.passive_torques(q, v)
        tau = static_scale(cm, q) * rng.standard_normal(len(cm.actuators))
        a, _ = cm.forward_dynamics(q, v, tau, passive=passive)
        assert np.abs(J @ a + cm.drift(q, v)).max() < 1e-9 * (1 + np.abs(a).max())
        if not cm.couplings:
            a_pin, _ = constraint_dynamics(cm, q, v, tau, passive)  # proximal: rank deficient
            np.testing.assert_allclose(a_pin, a, rtol=0, atol=1e-8 * (1 + np.abs(a).max()))
        result = cm.inverse_dynamics(q, v, a, passive=passive)
        # the same generalised force on the motions; the same torques unless redundant
        SN = cm.actuation_matrix.T @ N
        gap = SN.T @ (result.tau - tau)
        assert np.abs(gap).max() < 1e-8 * np.abs(tau).max() * (1 + np.abs(SN).max())
        if result.internal == 0:
            np.testing.assert_allclose(result.tau, tau, rtol=0, atol=1e-8 * np.abs(tau).max())
        b = mujoco_force(cm, q, v, a)
        gap = b - cm.actuation_matrix @ result.tau - J.T @ result.lam
        assert np.abs(gap).max() < 1e-8 * (1 + np.abs(b).max())


def test_f1_connect_on_a_body_whose_hinge_is_offset(models):
    """F1: the loop is closed at the connect anchor, not at the hinge; all three joints move."""
    cm = models["connect_joint_pos"]
    q = cm.q_reference
    assert np.abs(cm.residual(q)).max() < 1e-15  # MuJoCo's loop is closed at qpos0
    motion = cm.null_space_basis(cm.jacobian(q))[:, 0]
    assert np.all(np.abs(motion) > 0.2 * np.abs(motion).max())
    # a model closed at the hinge (the old loader's model) is caught by the check
    broken = load_closed_loop(FILES["connect_joint_pos"])
    follower = broken.model.getJointId("follower")
    broken.model.jointPlacements[follower] = pin.SE3(np.eye(3), np.array([0, 0.1, 0.1]))
    broken.data = broken.model.createData()
    with pytest.raises(ConstraintModelError, match="body 'follower': position: differs from"):
        mjcf.check_against_mujoco(broken)


def test_f2_fixed_top_level_body_keeps_its_pose():
    """F2: a base rotated 90 deg about x turns the hinge axis vertical: no gravity torque."""
    cm = load_closed_loop(REPRO / "toplevel_quat.xml")
    for angle in (0.0, 0.4, -1.2):
        q = np.array([angle])
        g = cm.bias(q, np.zeros(1), np.zeros(1))
        np.testing.assert_allclose(g, mujoco_force(cm, q, np.zeros(1), np.zeros(1)), atol=1e-15)
        assert abs(g[0]) < 1e-15
    cm.model.jointPlacements[1] = pin.SE3.Identity()  # the pose dropped, as before
    cm.data = cm.model.createData()
    with pytest.raises(ConstraintModelError, match="body 'link': position: differs from MuJoCo"):
        mjcf.check_against_mujoco(cm)


def test_malformed_files_name_the_file_and_element(tmp_path):
    with pytest.raises(
        ConstraintModelError,
        match=r"bad_class.xml: MuJoCo cannot compile it: XML Error: unknown default class "
        r"name 'collision' Element 'geom', line 6",
    ):
        load_closed_loop(REPRO / "bad_class.xml")
    text = (OWN / "site_connect.xml").read_text().replace('site2="coupler_tip"', 'site2="nowhere"')
    path = tmp_path / "undefined_site.xml"
    path.write_text(text)
    for _ in range(2):  # the second load in one process used to crash the interpreter
        with pytest.raises(ConstraintModelError, match=r"undefined_site.xml: MuJoCo .*'nowhere'"):
            load_closed_loop(path)
    path.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ConstraintModelError, match="MuJoCo cannot compile it: XML parse error"):
        load_closed_loop(path)


def test_the_mujoco_model_passed_in_is_not_modified():
    m = mjcf.compile_mjcf(ROBOTIQ)
    fields = ("body_pos", "body_quat", "jnt_pos", "qpos0", "eq_data", "actuator_gear", "body_mass")
    before = {f: getattr(m, f).copy() for f in fields}
    cm = mjcf.from_mujoco(m, source=ROBOTIQ)
    cm.model.jointPlacements[1] = pin.SE3.Identity()
    for f in fields:
        np.testing.assert_array_equal(getattr(m, f), before[f])
    assert cm.mujoco.model is m


def test_robotiq_tendon_actuator_and_coupling(models):
    """The tendon ``split`` drives both drivers with half the actuator force each."""
    cm = models["robotiq_2f85"]
    A = cm.actuation_matrix
    for joint in ("right_driver_joint", "left_driver_joint"):
        assert A[cm.model.joints[cm.model.getJointId(joint)].idx_v, 0] == 0.5
    assert np.count_nonzero(A) == 2
    coupling = cm.couplings[0]
    assert (coupling.joint1, coupling.joint2) == ("right_driver_joint", "left_driver_joint")
    assert coupling.polycoef == (0.0, 1.0, 0.0, 0.0, 0.0)
    # the position-like actuator: the control that produces a force, MuJoCo's affine map
    q, v = cm.q_reference, np.zeros(cm.model.nv)
    ctrl = cm.mujoco.actuator_controls(cm, np.array([1.5]), q, v)
    data = mujoco_data(cm, q, v)
    data.ctrl[:] = ctrl
    mujoco.mj_forward(cm.mujoco.model, data)
    assert data.actuator_force[0] == pytest.approx(1.5, rel=1e-12)


def test_weld_relpose_is_kept_and_closed(models):
    """The explicit relpose does not hold at qpos0; the projection closes MuJoCo's rows."""
    cm = models["weld_relpose"]
    q0 = cm.model.referenceConfigurations["qpos0"]
    assert np.abs(mujoco_equality_residual(cm, q0)).max() > 0.01
    q = cm.project_configuration(q0)
    assert np.abs(mujoco_equality_residual(cm, q)).max() < 1e-12


def test_polynomial_coupling_rows(models):
    """``second - 0.2 = poly(crank)``: residual, its derivative and the drift by differences."""
    cm = models["joint_polycoef"]
    c = np.polynomial.polynomial.Polynomial([0.05, 0.8, 0.3, -0.2, 0.0])
    crank, second = (cm.model.joints[cm.model.getJointId(n)].idx_q for n in ("crank", "second"))
    q = cm.project_configuration(cm.q_reference)
    assert q[second] - 0.2 == pytest.approx(c(q[crank]), abs=1e-13)
    row = cm.slices["gear"]
    v = cm.null_space_basis(cm.jacobian(q)) @ np.array([0.7])
    J = cm.jacobian(q)[row]
    assert J[0, crank] == pytest.approx(-c.deriv()(q[crank]), rel=1e-14)
    assert cm.drift(q, v)[row][0] == pytest.approx(-c.deriv(2)(q[crank]) * v[crank] ** 2)


def test_actuation_matrix_in_the_batch_equals_the_per_sample_path():
    """Two tendon-like actuators on the 3-D 5-bar's motors: batch and per-sample agree."""
    src = load_closed_loop(PEERS / "example_parallel_robots" / "5bar_linkage_iso3d")
    cm = ConstrainedModel(src.model, src.constraints, src.actuated, task=src.actuated)
    S = cm.actuation_matrix
    cm.set_actuation(["sum", "difference"], S @ np.array([[0.5, 1.0], [0.5, -1.0]]))
    rng = np.random.default_rng(8)
    q0 = src.project_configuration(src.q_reference)
    Q = np.array(
        [pin.integrate(cm.model, q0, 0.05 * rng.standard_normal(cm.model.nv)) for _ in range(4)]
    )
    V_t, A_t = rng.standard_normal((4, 2)), rng.standard_normal((4, 2))
    tau, lam, Qc, V, A, res = cm.batch_inverse_dynamics(Q, V_t, A_t, tol=1e-12)
    assert res["dynamics"] < 1e-9
    for n in range(4):
        ref = cm.inverse_dynamics(Qc[n], V[n], A[n])
        np.testing.assert_allclose(tau[n], ref.tau, rtol=1e-10, atol=1e-12)
        joint_torques = src.inverse_dynamics(Qc[n], V[n], A[n]).tau  # the motors' own torques
        np.testing.assert_allclose(cm.actuation_matrix[src.actuated_v] @ tau[n], joint_torques)
        a, _ = cm.forward_dynamics(Qc[n], V[n], tau[n])
        np.testing.assert_allclose(a, A[n], rtol=0, atol=1e-9 * (1 + np.abs(A[n]).max()))
    with pytest.raises(ConstraintModelError, match=r"actuation_matrix: shape \(2, 2\)"):
        cm.set_actuation(["a", "b"], np.eye(2))


def test_contact_pairs_are_refused_or_dropped_with_a_warning(tmp_path):
    text = (
        (OWN / "five_bar_classes.xml")
        .read_text()
        .replace(
            "  <equality>",
            '  <contact><pair geom1="g1" geom2="g2"/></contact>\n  <equality>',
        )
    )
    text = text.replace(
        '<geom fromto="0 0 0 0 0 0.1"/>', '<geom name="g1" fromto="0 0 0 0 0 0.1"/>', 1
    )
    text = text.replace(
        '<geom fromto="0 0 0 -0.05 0 0.08"/>', '<geom name="g2" fromto="0 0 0 -0.05 0 0.08"/>'
    )
    path = tmp_path / "pair.xml"
    path.write_text(text)
    with pytest.raises(ConstraintModelError, match=r"pair.xml: cannot be represented: 1 explicit"):
        load_closed_loop(path)
    with pytest.warns(UserWarning, match=r"pair.xml: dropped 1 explicit <contact><pair>"):
        cm = load_closed_loop(path, strict=False)
    assert cm.mobility == 2 and cm.mujoco.dropped


@pytest.mark.parametrize("name", ["site_connect", "site_weld", "robotiq_2f85"])
def test_named_sites_are_frames_at_mujocos_site_poses(models, name):
    """Each named site is an OP_FRAME whose placement is MuJoCo's site_xpos / site_xmat."""
    cm = models[name]
    m = cm.mujoco.model
    rng = np.random.default_rng(5)
    q = pin.integrate(cm.model, cm.q_reference, 0.2 * rng.standard_normal(cm.model.nv))
    data = mujoco_data(cm, q)
    pdata = cm.model.createData()
    pin.framesForwardKinematics(cm.model, pdata, q)
    named = [k for k in range(m.nsite) if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, k)]
    assert named
    for k in named:
        fid = cm.model.getFrameId(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, k))
        assert cm.model.frames[fid].type == pin.OP_FRAME
        np.testing.assert_allclose(pdata.oMf[fid].translation, data.site_xpos[k], atol=1e-14)
        np.testing.assert_allclose(
            pdata.oMf[fid].rotation, data.site_xmat[k].reshape(3, 3), atol=1e-14
        )


PENDULUM = """<mujoco>{option}<worldbody>
  <body name="link" pos="0 0 1"><joint name="hinge" axis="0 1 0" {joint}/>
    <geom size="0.05" pos="0.2 0 0" mass="1"/>
    <body name="tip" pos="0.4 0 0"><joint name="elbow" axis="0 1 0" {joint}/>
      <geom size="0.05" mass="1"/></body></body>
</worldbody>{equality}</mujoco>"""


def write_mjcf(tmp_path, name, option="", joint="", equality="", body=PENDULUM):
    path = tmp_path / name
    path.write_text(body.format(option=option, joint=joint, equality=equality))
    return path


def test_one_dof_model_with_a_connect_on_its_hinge_axis(tmp_path):
    """With nv = 1 Pinocchio returns Jacobians as vectors; MuJoCo drops a zero-Jacobian row."""
    one_dof = """<mujoco><worldbody><body name="link"><joint name="hinge" axis="0 1 0"/>
      <geom size="0.05" pos="0.2 0 0" mass="1"/></body></worldbody>
      <equality><connect body1="link" anchor="{anchor}"/></equality></mujoco>"""
    on_axis = tmp_path / "on_axis.xml"
    on_axis.write_text(one_dof.format(anchor="0 0 0"))
    cm = load_closed_loop(on_axis)  # the anchor never moves: 3 rows, rank 0
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility) == (3, 0, 1)
    q, v = cm.q_reference, np.zeros(1)
    assert cm.jacobian(q).shape == (3, 1) and not cm.jacobian(q).any()
    a, lam = cm.forward_dynamics(q, v, np.zeros(0))  # a free pendulum, as in MuJoCo
    data = mujoco_data(cm, q)
    assert a[0] == pytest.approx(data.qacc[0], rel=1e-12) and a[0] != 0
    off_axis = tmp_path / "off_axis.xml"
    off_axis.write_text(one_dof.format(anchor="0.2 0 0"))
    cm = load_closed_loop(off_axis)  # the anchor is held: locked
    assert (cm.n_independent_rows, cm.mobility) == (1, 0)
    J = cm.jacobian(cm.q_reference)
    np.testing.assert_allclose(J[:, 0], [0.0, 0.0, -0.2], atol=1e-15)  # d/dq of R_y(q) (0.2,0,0)


def test_disabled_gravity_springs_and_dampers_follow_mujoco(tmp_path):
    """``<option><flag gravity/spring/damper="disable"/>``: MuJoCo's dynamics has none of them."""
    path = write_mjcf(
        tmp_path,
        "flags.xml",
        option='<option><flag gravity="disable" spring="disable" damper="disable"/></option>',
        joint='stiffness="3" damping="0.5" springref="0.3"',
    )
    cm = load_closed_loop(path)  # used to be refused: "M a + h: differs from MuJoCo's"
    q, v = np.array([0.4, -0.2]), np.array([1.0, 2.0])
    assert not cm.model.gravity.linear.any()
    np.testing.assert_array_equal(cm.passive_torques(q, v), np.zeros(2))
    np.testing.assert_allclose(
        cm.bias(q, np.zeros(2), np.zeros(2)), mujoco_force(cm, q, np.zeros(2), np.zeros(2))
    )
    assert np.abs(cm.bias(q, np.zeros(2), np.zeros(2))).max() < 1e-15


def test_disabled_equalities_are_left_out_with_a_warning(tmp_path):
    """``<flag equality="disable"/>`` (or ``constraint``): MuJoCo has no loop, nor do we."""
    equality = '<equality><connect body1="tip" anchor="0 0 0.3"/></equality>'
    for flag in ("equality", "constraint"):
        path = write_mjcf(
            tmp_path,
            f"{flag}_off.xml",
            option=f'<option><flag {flag}="disable"/></option>',
            equality=equality,
        )
        with pytest.warns(UserWarning, match=rf'<flag {flag}="disable"/>: the 1 equality'):
            cm = load_closed_loop(path)
        assert (cm.n_rows, cm.mobility) == (0, 2)
        assert mujoco_data(cm, cm.q_reference).nefc == 0
    cm = load_closed_loop(write_mjcf(tmp_path, "on.xml", equality=equality))
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility) == (3, 2, 0)


def test_a_urdf_named_xml_is_refused(tmp_path):
    """MuJoCo would import it by its own URDF rules; the URDF loader is the folder form."""
    path = tmp_path / "robot.xml"
    path.write_text(
        '<robot name="r"><link name="base"/><link name="arm"><inertial><mass value="1"/>'
        '<inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        '<joint name="j" type="continuous"><parent link="base"/><child link="arm"/>'
        '<axis xyz="0 1 0"/></joint></robot>'
    )
    assert mujoco.MjModel.from_xml_path(str(path)).njnt == 1  # MuJoCo itself takes it
    with pytest.raises(ConstraintModelError, match=r"robot.xml: a URDF \(<robot>\), not MJCF"):
        load_closed_loop(path)


def test_force_and_control_limits_are_reported(models):
    """MuJoCo clamps ``forcerange``/``ctrlrange``: a force beyond them is said so."""
    cm = models["robotiq_2f85"]
    ref = cm.mujoco
    (lo, hi), (_, ctrl_hi) = ref.model.actuator_forcerange[0], ref.model.actuator_ctrlrange[0]
    q, v = cm.q_reference, np.zeros(cm.model.nv)
    assert ref.limits_exceeded(np.array([0.5 * (lo + hi)])) == []
    beyond = np.array([hi + 1.0])
    assert ref.limits_exceeded(beyond) == [
        f"actuator 'fingers_actuator': force {hi + 1.0:.6g} outside forcerange [{lo:g}, {hi:g}]"
    ]
    with pytest.warns(UserWarning, match=r"MuJoCo clamps .*force .* outside forcerange"):
        ctrl = ref.actuator_controls(cm, beyond, q, v)
    data = mujoco_data(cm, q, v)
    data.ctrl[:] = ctrl
    mujoco.mj_forward(ref.model, data)
    assert data.actuator_force[0] == pytest.approx(hi)  # clamped: not the force asked for
    pulling = np.array([lo - 1.0])  # a negative force needs a control below ctrlrange's 0
    with pytest.warns(UserWarning, match=r"force .* outside forcerange .* ctrl .* outside ctrl"):
        ctrl = ref.actuator_controls(cm, pulling, q, v)
    assert ctrl[0] < 0 <= ctrl_hi


def test_keyframes_in_the_files_order_and_qpos0_kept(tmp_path):
    """``q_reference`` is the first keyframe of the file; no keyframe replaces ``qpos0``."""
    body = PENDULUM.replace(
        "</mujoco>",
        '<keyframe><key name="zeta" qpos="0.3 0.2"/><key name="alpha" qpos="-0.1 0.4"/>'
        "</keyframe></mujoco>",
    )
    cm = load_closed_loop(write_mjcf(tmp_path, "keys.xml", body=body))
    np.testing.assert_array_equal(cm.q_reference, [0.3, 0.2])  # not alphabetical order
    np.testing.assert_array_equal(cm.model.referenceConfigurations["qpos0"], [0.0, 0.0])
    path = write_mjcf(tmp_path, "key_qpos0.xml", body=body.replace('"alpha"', '"qpos0"'))
    with pytest.raises(ConstraintModelError, match=r"key_qpos0.xml: keyframe 'qpos0': the name"):
        load_closed_loop(path)


def test_disabled_actuation_is_said(tmp_path):
    body = PENDULUM.replace("</mujoco>", '<actuator><motor joint="hinge"/></actuator></mujoco>')
    option = '<option><flag actuation="disable"/></option>'
    path = write_mjcf(tmp_path, "no_actuation.xml", option=option, body=body)
    with pytest.warns(UserWarning, match=r"actuation=\"disable\"/>: MuJoCo's actuators exert no"):
        cm = load_closed_loop(path)
    assert cm.actuators == ("actuator 0",)


def test_actuator_and_tendon_armature(tmp_path):
    """MuJoCo adds ``armature s s^T`` to ``M``: on one joint it is joint armature."""
    body = PENDULUM.replace(
        "</mujoco>",
        '<tendon><fixed name="both"><joint joint="hinge" coef="1"/>'
        '<joint joint="elbow" coef="-0.5"/></fixed>'
        '<fixed name="elbow_only" armature="0.3"><joint joint="elbow" coef="2"/></fixed></tendon>'
        '<actuator><motor name="shoulder" joint="hinge" gear="3" armature="0.2"/>'
        '<motor name="pair" tendon="both" gear="2"/></actuator></mujoco>',
    )
    cm = load_closed_loop(write_mjcf(tmp_path, "armature.xml", body=body))
    np.testing.assert_allclose(cm.model.armature, [0.2 * 3**2, 0.3 * 2**2])  # was a mismatch
    M = np.zeros((2, 2))
    data = mujoco_data(cm, cm.q_reference)
    mujoco.mj_fullM(cm.mujoco.model, data, M)
    np.testing.assert_allclose(cm.mass_matrix(cm.q_reference), M, rtol=1e-13)
    several = write_mjcf(
        tmp_path, "several.xml", body=body.replace('gear="2"/>', 'gear="2" armature="0.1"/>')
    )
    with pytest.raises(
        ConstraintModelError,
        match=r"several.xml: cannot be represented: actuator 'pair': armature moved by several",
    ):
        load_closed_loop(several)
    with pytest.warns(UserWarning, match="dropped actuator 'pair': armature"):
        cm = load_closed_loop(several, strict=False)
    assert cm.mujoco.compared is not cm.mujoco.model
    assert cm.mujoco.model.actuator_armature[1] == 0.1  # the user's model is not modified


def test_strict_false_drops_passive_forces_and_checks_the_rest(tmp_path):
    """Dropped tendon springs and gravcomp used to fail the check they were dropped from."""
    body = PENDULUM.replace('<body name="link"', '<body name="link" gravcomp="1"').replace(
        "</mujoco>",
        '<tendon><fixed name="spring" stiffness="2" springlength="0.1">'
        '<joint joint="hinge" coef="1"/></fixed></tendon></mujoco>',
    )
    path = write_mjcf(tmp_path, "passive.xml", body=body)
    with pytest.raises(ConstraintModelError, match="gravcomp; tendon 'spring': stiffness"):
        load_closed_loop(path)
    with pytest.warns(UserWarning, match="dropped body 'link': gravcomp; tendon 'spring'"):
        cm = load_closed_loop(path, strict=False)
    q, v = np.array([0.3, -0.4]), np.zeros(2)
    np.testing.assert_array_equal(cm.passive_torques(q, v), np.zeros(2))
    assert max(mjcf.check_against_mujoco(cm).values()) < 1e-13
    # the built model is still compared: a wrong mass is caught
    cm.model.inertias[1].mass *= 2
    cm.data = cm.model.createData()
    with pytest.raises(ConstraintModelError, match="mass matrix: differs from MuJoCo's"):
        mjcf.check_against_mujoco(cm)


def test_joint_actuator_force_range_is_reported(tmp_path):
    """``actuatorfrcrange`` clamps a joint's total actuator force (two motors on one joint)."""
    body = PENDULUM.replace(
        "</mujoco>",
        '<actuator><motor joint="hinge" gear="3"/><motor joint="hinge"/></actuator></mujoco>',
    )
    path = write_mjcf(tmp_path, "actfrc.xml", joint='actuatorfrcrange="-1 1"', body=body)
    ref = load_closed_loop(path).mujoco
    assert ref.limits_exceeded(np.array([0.3, 0.1])) == []
    tau = np.array([0.3, 0.2])  # 1.1 N*m on the hinge
    assert ref.limits_exceeded(tau) == [
        "joint 'hinge': actuator force 1.1 outside actuatorfrcrange [-1, 1]"
    ]
    data = mujoco.MjData(ref.model)
    data.ctrl[:] = tau
    mujoco.mj_forward(ref.model, data)
    assert data.qfrc_actuator[0] == pytest.approx(1.0)  # MuJoCo's clamp


def test_a_missing_file_is_named_as_missing(tmp_path):
    with pytest.raises(ConstraintModelError, match=r"robot.xml: no such file or directory"):
        load_closed_loop(tmp_path / "robot.xml")


def test_a_model_too_large_for_pinocchio_is_a_package_error(tmp_path, monkeypatch):
    """pinocchio.Data grows as nv^3 (1800 DOF: MemoryError); the loader names the size."""

    def out_of_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(mjcf, "ConstrainedModel", out_of_memory)
    with pytest.raises(ConstraintModelError, match=r"big.xml: 2 degrees of freedom: too large"):
        load_closed_loop(write_mjcf(tmp_path, "big.xml"))
