"""Constraint rows of every kind and frame against Pinocchio and finite differences.

``closed_loop.constraints`` and the stacked rows of ``closed_loop.rows``.
"""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop
from rapm_pin.errors import ConstraintModelError

PEERS = Path(__file__).parent / "data" / "peer_models"
DELTA = PEERS / "example_parallel_robots" / "robot_delta"
CASSIE = PEERS / "mujoco_menagerie" / "cassie_dyn.xml"

TYPES = [pin.ContactType.CONTACT_3D, pin.ContactType.CONTACT_6D]
FRAMES = [pin.LOCAL, pin.LOCAL_WORLD_ALIGNED]


def _between_moving_joints(model, ctype, frame):
    """A constraint between two moving bodies at arbitrary placements (an open loop)."""
    rng = np.random.default_rng(0)
    j1, j2 = model.getJointId("free2_rod1"), model.getJointId("free1_rod2")
    p1 = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3) * 0.05)
    p2 = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3) * 0.05)
    c = pin.RigidConstraintModel(ctype, model, j1, p1, j2, p2, frame)
    c.name = "test"
    return c


def _random_q(model, rng):
    return pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))


@pytest.fixture(scope="module")
def delta_tree():
    return pin.buildModelFromUrdf(str(DELTA / "robot.urdf"))


@pytest.mark.parametrize("ctype", TYPES)
@pytest.mark.parametrize("frame", FRAMES)
def test_rows_equal_pinocchio_constraint_jacobian(delta_tree, ctype, frame):
    c = _between_moving_joints(delta_tree, ctype, frame)
    cm = ConstrainedModel(delta_tree, [c], ["mot1_rod1"])
    data = delta_tree.createData()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = _random_q(delta_tree, rng)
        J = cm.jacobian(q)
        J_frames = cm.rows[0].frame_jacobian(cm.model, cm.data)  # our derivation (used for WORLD)
        pin.computeJointJacobians(delta_tree, data, q)
        cd = c.createData()
        c.calc(delta_tree, data, cd)
        J_pin = pin.getConstraintJacobian(delta_tree, data, c, cd)
        np.testing.assert_allclose(J, J_pin, rtol=0, atol=1e-14)
        np.testing.assert_allclose(J_frames, J_pin, rtol=0, atol=1e-14)
        # the residual vanishes exactly when Pinocchio's c1Mc2 is the identity
        r = cm.residual(q)
        if ctype == pin.ContactType.CONTACT_3D:
            np.testing.assert_allclose(
                np.linalg.norm(r), np.linalg.norm(cd.c1Mc2.translation), rtol=1e-13
            )
        else:
            np.testing.assert_allclose(r, pin.log6(cd.c1Mc2).vector, rtol=0, atol=1e-14)


def _fd(cm, q, v, h=1e-6):
    """Central differences along ``v`` with ``pin.integrate``: residual and ``J v``."""
    qp, qm = pin.integrate(cm.model, q, h * v), pin.integrate(cm.model, q, -h * v)
    return (cm.residual(qp) - cm.residual(qm)) / (2 * h), (
        cm.jacobian(qp) @ v - cm.jacobian(qm) @ v
    ) / (2 * h)


@pytest.mark.parametrize("ctype", TYPES)
@pytest.mark.parametrize("frame", FRAMES + [pin.WORLD])
def test_residual_jacobian_and_drift_against_finite_differences(delta_tree, ctype, frame):
    c = _between_moving_joints(delta_tree, ctype, pin.LOCAL)
    c.reference_frame = frame  # Pinocchio's constructor refuses WORLD; the attribute takes it
    cm = ConstrainedModel(delta_tree, [c], ["mot1_rod1"])
    rng = np.random.default_rng(2)
    q = _random_q(delta_tree, rng)
    v = rng.standard_normal(delta_tree.nv)
    d_res, d_Jv = _fd(cm, q, v)
    r, Jr = cm.residual_jacobian(q)
    np.testing.assert_allclose(Jr @ v, d_res, rtol=0, atol=1e-7 * np.abs(d_res).max())
    drift = cm.drift(q, v)
    np.testing.assert_allclose(drift, d_Jv, rtol=0, atol=1e-6 * np.abs(d_Jv).max())


def test_world_rows_are_the_relative_twist_at_the_world_origin(delta_tree):
    c = _between_moving_joints(delta_tree, pin.ContactType.CONTACT_6D, pin.LOCAL)
    local = ConstrainedModel(delta_tree, [c], [])
    c_world = pin.RigidConstraintModel(c)
    c_world.reference_frame = pin.WORLD
    world = ConstrainedModel(delta_tree, [c_world], [])
    q = _random_q(delta_tree, np.random.default_rng(4))
    J_local = local.jacobian(q)
    oMc1 = local.data.oMf[local.rows[0].frames[0]]
    np.testing.assert_allclose(world.jacobian(q), oMc1.toActionMatrix() @ J_local, atol=1e-14)


def test_rows_on_ball_and_free_flyer_joints_against_finite_differences():
    cm = load_closed_loop(CASSIE)
    rng = np.random.default_rng(3)
    q = pin.integrate(cm.model, cm.q_reference, 0.3 * rng.standard_normal(cm.model.nv))
    v = rng.standard_normal(cm.model.nv)
    d_res, d_Jv = _fd(cm, q, v)
    r, Jr = cm.residual_jacobian(q)
    np.testing.assert_allclose(Jr @ v, d_res, rtol=0, atol=1e-7 * np.abs(d_res).max())
    np.testing.assert_allclose(cm.drift(q, v), d_Jv, rtol=0, atol=1e-6 * np.abs(d_Jv).max())


def test_unsupported_constraint_errors_name_the_constraint(delta_tree):
    c = _between_moving_joints(delta_tree, pin.ContactType.CONTACT_3D, pin.LOCAL)
    c.name = "knee loop"
    c.desired_contact_placement = pin.SE3(np.eye(3), np.ones(3))
    with pytest.raises(
        ConstraintModelError, match="constraint 'knee loop': a desired contact placement"
    ):
        ConstrainedModel(delta_tree, [c], [])
    with pytest.raises(ConstraintModelError, match="actuated joints: no joint named 'nope'"):
        ConstrainedModel(delta_tree, [], ["nope"])


def test_pinocchio_4_anchor_constraints_convert_to_the_same_rows():
    model, anchors = pin.buildModelAndConstraintsFromMJCF(str(CASSIE))[:2]
    assert {type(c).__name__ for c in anchors} == {"PointAnchorConstraintModel"}
    converted = ConstrainedModel(model, list(anchors), [])
    legacy = ConstrainedModel(*pin.buildModelAndLegacyConstraintsFromMJCF(str(CASSIE)))
    q = pin.integrate(
        model,
        model.referenceConfigurations["home"],
        np.random.default_rng(5).standard_normal(model.nv) * 0.1,
    )
    np.testing.assert_allclose(converted.jacobian(q), legacy.jacobian(q), rtol=0, atol=1e-15)
    np.testing.assert_allclose(converted.residual(q), legacy.residual(q), rtol=0, atol=1e-15)


def test_a_model_holding_old_constraint_frames_gets_fresh_ones():
    """F3: a repeated constraint name on ``cm.model`` (holding the old frames) is a new one.

    The new anchor 0.05 m away gives a 0.05 m residual, and no model passed in changes.
    """
    from rapm_pin.closed_loop.four_bar import four_bar

    cm = four_bar()
    c = cm.constraints[0]
    moved = pin.SE3(np.eye(3), c.joint1_placement.translation + np.array([0.05, 0.0, 0.0]))
    c2 = pin.RigidConstraintModel(
        c.type, cm.model, c.joint1_id, moved, c.joint2_id, c.joint2_placement, c.reference_frame
    )
    c2.name = c.name
    n_frames = cm.model.nframes
    cm2 = ConstrainedModel(cm.model, [c2], cm.actuated)
    assert cm.model.nframes == n_frames  # the model passed in is not touched
    q = cm.project_configuration(cm.q_reference)
    assert np.linalg.norm(cm.residual(q)) < 1e-12
    assert np.linalg.norm(cm2.residual(q)) == pytest.approx(0.05, rel=1e-12)
    placed = cm2.data.oMf[cm2.rows[0].frames[0]].translation
    expected = cm2.data.oMi[c.joint1_id].act(moved.translation)
    np.testing.assert_allclose(placed, expected, atol=1e-15)


def test_a_tree_not_numbered_depth_first_is_refused():
    """Two branches added in turn: Pinocchio's crba is then not rnea's mass matrix."""
    model = pin.Model()
    inertia = pin.Inertia.FromSphere(1.0, 0.1)
    for name, parent in (("a", 0), ("b", 0), ("c", 1)):
        placement = pin.SE3(np.eye(3), np.array([0.3, 0.1, 0.0]))
        jid = model.addJoint(parent, pin.JointModelRY(), placement, name)
        model.appendBodyToJoint(jid, inertia, pin.SE3(np.eye(3), np.array([0.2, 0, 0])))
    data, q, a = model.createData(), np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, 3.0])
    zero = np.zeros(3)
    Ma = pin.rnea(model, data, q, zero, a) - pin.rnea(model, data, q, zero, zero)
    assert np.abs(pin.crba(model, data, q) @ a - Ma).max() > 1e-3  # why it is refused
    with pytest.raises(ConstraintModelError, match="joint 'a': the tree's joints are not numbered"):
        ConstrainedModel(model)
