import numpy as np
import pinocchio as pin
import pytest
from conftest import assert_rel, random_feasible_poses

import rapm_pin as rp
from rapm_pin import denoc, kinematics
from rapm_pin.pinocchio_model import PinocchioRAPM


@pytest.fixture(scope="module")
def pmodel(mech):
    return PinocchioRAPM.from_mechanism(mech)


@pytest.fixture(scope="module")
def pin_sols(mech, traj):
    return {
        cp: rp.inverse_dynamics(mech, traj, method="pinocchio", counterpart=cp)
        for cp in (False, True)
    }


@pytest.fixture(scope="module")
def denoc_sols(mech, traj):
    return {
        cp: rp.inverse_dynamics(mech, traj, method="denoc", counterpart=cp) for cp in (False, True)
    }


@pytest.mark.parametrize("counterpart", [False, True])
def test_pinocchio_layer_agrees_with_denoc(pin_sols, denoc_sols, counterpart):
    p, d = pin_sols[counterpart], denoc_sols[counterpart]
    assert_rel(p.tau, d.tau, 1e-12, "tau")  # the generic closed_loop layer vs the DeNOC
    for name in ("theta", "theta_d", "theta_dd"):
        assert_rel(getattr(p, name), getattr(d, name), 1e-8, name)
    if not counterpart:
        assert_rel(p.hkp_force, d.hkp_force, 1e-12, "hkp")
    assert p.loop_forces.shape == (len(p.t), 6, 3)


def test_loop_forces_agree_with_the_chain_equations(mech, traj, pin_sols):
    r = denoc.solve(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    assert_rel(
        pin_sols[False].loop_forces, denoc.loop_forces(mech, r.chains, r.tau), 1e-8, "loop forces"
    )


def test_state_completion_residuals(pmodel, mech, traj):
    res = pmodel.inverse_dynamics(
        traj.q[::97], traj.qd[::97], traj.qdd[::97], traj.bite_force[::97]
    )
    assert res.residuals["position"] < 1e-12
    assert res.residuals["velocity"] < 1e-12
    assert res.residuals["acceleration"] < 1e-9
    assert res.residuals["dynamics"] < 1e-9


def test_constraint_jacobian_against_finite_differences(pmodel, mech):
    q = random_feasible_poses(mech, 1, seed=21)
    cm = pmodel.rapm
    qt = pmodel.seed_configuration(q)[0]
    J = cm.jacobian(qt)
    h = 1e-6
    fd = np.column_stack(
        [(cm.residual(qt + h * e) - cm.residual(qt - h * e)) / (2 * h) for e in np.eye(24)]
    )
    assert J.shape == (20, 24)
    assert_rel(J, fd, 1e-7, "J_c")


def test_drift_against_finite_differences(pmodel, mech, traj):
    cm = pmodel.rapm
    n = 2345
    st = cm.complete_state(pmodel.seed_configuration(traj.q[n : n + 1])[0], traj.qd[n], traj.qdd[n])
    h = 1e-6
    Jdot_v = (cm.jacobian(st.q + h * st.v) @ st.v - cm.jacobian(st.q - h * st.v) @ st.v) / (2 * h)
    assert_rel(cm.drift(st.q, st.v), Jdot_v, 1e-6, "drift")


def test_loop_frames_agree_with_kinematics(pmodel, mech):
    q = random_feasible_poses(mech, 30, seed=22)
    model, data = pmodel.model, pmodel.model.createData()
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
    for n, qt in enumerate(pmodel.seed_configuration(q)):
        assert np.max(np.abs(pmodel.rapm.residual(qt))) < 1e-14
        pin.framesForwardKinematics(model, data, qt)
        for k, c in enumerate(mech.chains):
            tip = data.oMf[model.getFrameId(f"{c.name}_M_coupler", pin.BODY)].translation
            np.testing.assert_allclose(tip, mech.G[k] + ck.GS[n, k] + ck.SM[n, k], atol=1e-14)


def test_forward_dynamics_reproduces_the_task_acceleration(pmodel, mech, traj):
    for cp in (False, True):
        cm = pmodel.free if cp else pmodel.rapm
        for n in (120, 777, 2100, 3999):
            if cp:
                m = kinematics.ee_motion(
                    mech, traj.q[n : n + 1], traj.qd[n : n + 1], traj.qdd[n : n + 1]
                )
                x, xd, xdd = m.x6, m.x6_d, m.x6_dd
            else:
                x, xd, xdd = traj.q[n : n + 1], traj.qd[n : n + 1], traj.qdd[n : n + 1]
            r = pmodel.inverse_dynamics(x, xd, xdd, traj.bite_force[n : n + 1], counterpart=cp)
            st = cm.complete_state(pmodel.seed_configuration(x, counterpart=cp)[0], xd[0], xdd[0])
            a, lam = pmodel.forward_dynamics(
                st.q, st.v, r.tau[0], traj.bite_force[n], counterpart=cp
            )
            assert_rel(a[cm.task_v], xdd[0], 1e-8, f"qdd_EE (counterpart={cp}, sample {n})")
            assert_rel(a, st.a, 1e-8, "tree accelerations")
            if not cp:
                assert_rel(lam[-2:], r.hkp_force[0], 1e-8, "HKP forces")


# ---------------------------------------------------------------------------------------
# The generic layer on other mechanisms
# ---------------------------------------------------------------------------------------
def _rod_inertia(m, length):
    return pin.Inertia(
        m, np.array([length / 2, 0, 0]), np.diag([0.0, m * length**2 / 12, m * length**2 / 12])
    )


def test_parallelogram_four_bar_with_two_motors():
    """Hand-derived: a parallelogram whose coupler only translates, driven by both cranks.

    Both cranks turn by phi, so tau_1 + tau_2 = (2 m l^2/3 + m_c l^2) phi_dd + (m + m_c) g l
    cos(phi), and the minimum-norm split is half each.
    """
    from rapm_pin.closed_loop import ConstrainedModel

    l, d, m, mc, g = 0.3, 0.5, 1.2, 0.7, 9.81
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -g, 0.0])
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "crank1")
    model.appendBodyToJoint(j1, _rod_inertia(m, l), pin.SE3.Identity())
    jc = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([l, 0, 0])), "coupler")
    model.appendBodyToJoint(jc, _rod_inertia(mc, d), pin.SE3.Identity())
    j2 = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([d, 0, 0])), "crank2")
    model.appendBodyToJoint(j2, _rod_inertia(m, l), pin.SE3.Identity())
    loop = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D,
        model,
        jc,
        pin.SE3(np.eye(3), np.array([d, 0, 0])),
        j2,
        pin.SE3(np.eye(3), np.array([l, 0, 0])),
        pin.LOCAL_WORLD_ALIGNED,
    )
    cm = ConstrainedModel(model, [loop], ["crank1", "crank2"])
    rng = np.random.default_rng(3)
    for _ in range(5):
        phi, phid, phidd = rng.uniform(-2, 2, 3)
        q = np.array([phi, -phi, phi])
        v = np.array([phid, -phid, phid])
        a = np.array([phidd, -phidd, phidd])
        assert np.max(np.abs(cm.residual(q))) < 1e-15
        J, drift = cm.jacobian_and_drift(q, v)
        assert np.max(np.abs(J @ a + drift)) < 1e-12
        r = cm.inverse_dynamics(q, v, a)
        tau, res = r.tau, r.residual
        total = (2 * m * l**2 / 3 + mc * l**2) * phidd + (m + mc) * g * l * np.cos(phi)
        np.testing.assert_allclose(tau, [total / 2, total / 2], rtol=1e-12, atol=1e-12)
        assert res < 1e-12
        a_fd, _ = cm.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(a_fd, a, rtol=1e-9, atol=1e-9)


def _erd_urdf(relative):
    from importlib.metadata import distribution

    return str(
        distribution("example-robot-data").locate_file(
            f"cmeel.prefix/share/example-robot-data/robots/{relative}"
        )
    )


@pytest.fixture(scope="module")
def panda():
    return pin.buildModelFromUrdf(_erd_urdf("panda_description/urdf/panda.urdf"))


def test_generic_layer_reduces_to_rnea_without_constraints(panda):
    from rapm_pin.closed_loop import ConstrainedModel

    names = [panda.names[j] for j in range(1, panda.njoints)]
    cm = ConstrainedModel(panda, [], names)
    rng = np.random.default_rng(4)
    data = panda.createData()
    for _ in range(5):
        q = pin.randomConfiguration(panda)
        v, a = rng.standard_normal(panda.nv), rng.standard_normal(panda.nv)
        r = cm.inverse_dynamics(q, v, a)
        tau, lam = r.tau, r.lam
        np.testing.assert_allclose(tau, pin.rnea(panda, data, q, v, a), rtol=1e-12, atol=1e-12)
        assert lam.size == 0


def test_generic_layer_with_the_hand_welded_to_the_world(panda):
    from rapm_pin.closed_loop import ConstrainedModel

    data = panda.createData()
    q0 = pin.neutral(panda)
    q0[:7] = [0.3, -0.4, 0.2, -1.9, 0.1, 1.6, 0.5]
    hand = panda.getFrameId("panda_hand")
    frame = panda.frames[hand]
    pin.framesForwardKinematics(panda, data, q0)
    weld = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_6D,
        panda,
        frame.parentJoint,
        frame.placement,
        0,
        data.oMf[hand].copy(),
        pin.LOCAL,
    )
    names = [panda.names[j] for j in range(1, panda.njoints)]
    cm = ConstrainedModel(panda, [weld], names)
    assert np.max(np.abs(cm.residual(q0))) < 1e-12
    J = cm.jacobian(q0)
    N = cm.null_space_basis(J)
    assert N.shape == (panda.nv, panda.nv - 6)
    rng = np.random.default_rng(5)
    v = N @ rng.standard_normal(N.shape[1])
    drift = cm.drift(q0, v)
    a = N @ rng.standard_normal(N.shape[1]) - np.linalg.pinv(J) @ drift
    r = cm.inverse_dynamics(q0, v, a)
    tau, lam, res = r.tau, r.lam, r.residual
    assert res < 1e-10
    a_fd, lam_fd = cm.forward_dynamics(q0, v, tau)
    np.testing.assert_allclose(a_fd, a, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(lam_fd, lam, rtol=1e-8, atol=1e-8)
    # the minimum-norm torques are orthogonal to the internal (null-space) torques
    SN = N[cm.actuated_v]
    assert np.linalg.norm(tau) <= np.linalg.norm(pin.rnea(panda, data, q0, v, a)) + 1e-12
    assert np.allclose(tau, SN @ np.linalg.lstsq(SN, tau, rcond=None)[0], atol=1e-10)


def test_the_tree_parsed_once_per_mechanism_is_copied_to_each_model(mech):
    """``build_model`` reuses the parse of a mechanism's URDF but never shares the model."""
    from rapm_pin.pinocchio_model import build_model
    from rapm_pin.urdf import urdf_string

    first, second = build_model(mech), build_model(mech)
    assert first is not second
    first.gravity.linear = np.array([0.0, 0.0, 1.0])  # an edit of one stays in it
    assert_rel(second.gravity.linear, mech.gravity, 0.0, "gravity of the other model")
    fresh = pin.buildModelFromXML(urdf_string(mech))
    assert second.names.tolist() == fresh.names.tolist()
    assert_rel(second.jointPlacements[5].homogeneous, fresh.jointPlacements[5].homogeneous, 0.0, "")
    other = mech.with_friction(friction=0.1, friction_velocity=1e-3)  # another object: parsed
    assert build_model(other).nq == second.nq


@pytest.mark.parametrize("counterpart", [False, True])
def test_the_one_pass_seeds_are_those_of_the_chain_kinematics(pmodel, mech, traj, counterpart):
    # kernels.batch.tree_seeds against the seeds built from the whole chain kinematics
    x = rp.solve.task_motion_6d(mech, traj)[0] if counterpart else traj.q
    ck, full = pmodel._seeded(x, counterpart, True, chains=True)
    none, fast = pmodel._seeded(x, counterpart, True, chains=False)
    assert ck is not None and none is None
    np.testing.assert_array_equal(fast, full)
    # and the seeds close the loops of the tree: Pinocchio's own residual of the constraints
    assert max(np.abs(pmodel.free.residual(q)).max() for q in fast[::250]) < 1e-12


def test_the_one_pass_seeds_hand_a_flagged_sample_to_the_path_that_names_it(
    pmodel, mech, traj, monkeypatch
):
    q = traj.q[1000:1100].copy()
    q[7, 0] = 0.2  # far outside the HKP range: condyle out of range at sample 7
    with pytest.raises(rp.WorkspaceError) as want:
        pmodel._seeded(q, False, True, chains=True)
    with pytest.raises(rp.WorkspaceError) as got:
        pmodel._seeded(q, False, True, chains=False)
    assert str(got.value) == str(want.value) and got.value.sample == 7
    # a condition number at the limit: the same warning on both routes, the same seeds
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", 45.0)  # the chew's cond ~ 51
    caught = {}
    for chains in (True, False):
        with pytest.warns(rp.NearSingularWarning) as record:
            caught[chains] = pmodel._seeded(traj.q[:200], False, True, True, chains=chains)[1]
        assert len(record) == 1
        caught[f"message {chains}"] = str(record[0].message)
    assert caught["message True"] == caught["message False"]
    np.testing.assert_array_equal(caught[True], caught[False])
