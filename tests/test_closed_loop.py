"""The generic closed-loop layer on models written by others and on Pinocchio's four-bar.

Models in tests/data/peer_models: closure as Pinocchio evaluates it, forward dynamics against
``pin.constraintDynamics`` and ``J a + drift = 0``, inverse dynamics returning the torques.
"""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop
from rapm_pin.closed_loop.four_bar import four_bar, four_bar_model
from rapm_pin.errors import (
    ClosureError,
    ConstraintModelError,
    InfeasibleMotionError,
    SingularDynamicsError,
)

PEERS = Path(__file__).parent / "data" / "peer_models"
EPR = PEERS / "example_parallel_robots"
CASSIE = PEERS / "mujoco_menagerie" / "cassie_dyn.xml"

#: rows, independent rows, mobility, motors (as published)
EXPECTED = {
    "four_bar": (3, 2, 1, 1),
    "5bar_linkage": (6, 3, 3, 2),
    "5bar_linkage_iso3d": (3, 3, 2, 2),
    "robot_delta": (18, 9, 5, 2),
    "digit_like": (18, 18, 9, 6),
    "cassie": (12, 10, 22, 10),
}


def load(name: str) -> ConstrainedModel:
    if name == "four_bar":
        return four_bar()
    if name == "cassie":
        return load_closed_loop(CASSIE)
    return load_closed_loop(EPR / name)


@pytest.fixture(scope="module")
def models():
    return {name: load(name) for name in EXPECTED}


def pinocchio_residual(cm: ConstrainedModel, q: np.ndarray) -> float:
    """Largest constraint violation as Pinocchio's ``RigidConstraintData`` reports it."""
    data = cm.model.createData()
    pin.forwardKinematics(cm.model, data, q)
    worst = 0.0
    for c in cm.constraints:
        cd = c.createData()
        c.calc(cm.model, data, cd)
        if c.type == pin.ContactType.CONTACT_3D:
            worst = max(worst, np.abs(cd.c1Mc2.translation).max())
        else:
            worst = max(worst, np.abs(pin.log6(cd.c1Mc2).vector).max())
    return worst


def random_state(cm: ConstrainedModel, rng, spread: float = 0.05):
    """A closed configuration, a consistent velocity and the motion basis ``N``.

    The configuration is closed by ``project_configuration`` from a random guess near the
    reference, a random consistent velocity and the orthonormal motion basis ``N``.
    """
    q0 = cm.project_configuration(cm.q_reference)
    q = cm.project_configuration(
        pin.integrate(cm.model, q0, spread * rng.standard_normal(cm.model.nv))
    )
    J = cm.jacobian(q)
    N = cm.null_space_basis(J) if cm.task_v is None else None
    v = N @ rng.standard_normal(N.shape[1])
    return q, v, J, N


def static_scale(cm: ConstrainedModel, q: np.ndarray) -> float:
    """Size of the gravity torques at the motors.

    Random torques of this size give accelerations of order one (the 5-bar's closure bodies
    weigh 654,498 kg each).
    """
    g = cm.bias(q, np.zeros(cm.model.nv), np.zeros(cm.model.nv))
    return max(1.0, float(np.abs(g[cm.actuated_v]).max()))


def constraint_dynamics(cm: ConstrainedModel, q, v, tau):
    """``pin.constraintDynamics`` with proximal settings; ``(a, converged)``."""
    models = pin.StdVec_RigidConstraintModel()
    datas = pin.StdVec_RigidConstraintData()
    for c in cm.constraints:
        models.append(c)
        datas.append(c.createData())
    data = cm.model.createData()
    pin.initConstraintDynamics(cm.model, data, models, datas)
    prox = pin.ProximalSettings(1e-12, 1e-10, 1e-8, 200)
    full = np.zeros(cm.model.nv)
    full[cm.actuated_v] = tau
    a = pin.constraintDynamics(cm.model, data, q, v, full, models, datas, prox)
    return a, prox.iter < 200


@pytest.mark.parametrize("name", list(EXPECTED))
def test_rows_rank_mobility_and_names(models, name):
    cm = models[name]
    rows, rank, mobility, motors = EXPECTED[name]
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility, len(cm.actuated)) == EXPECTED[name]
    assert all(cm.names) and len(set(cm.names)) == len(cm.names)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_projection_velocity_forward_and_inverse_dynamics(models, name):
    """Closure, forward dynamics against Pinocchio, inverse dynamics returning the torques.

    Closure to 1e-10 as Pinocchio evaluates it; our forward dynamics agrees with
    ``pin.constraintDynamics`` and satisfies ``J a + drift = 0``; our inverse dynamics returns
    the random motor torques (unique: mobility >= motors) to 1e-8.
    """
    cm = models[name]
    rng = np.random.default_rng(11)
    for _ in range(3):
        q, v, J, N = random_state(cm, rng)
        assert pinocchio_residual(cm, q) < 1e-10
        assert np.abs(J @ v).max() < 1e-10 * (1 + np.abs(v).max())
        tau = static_scale(cm, q) * rng.standard_normal(len(cm.actuated_v))
        a, lam = cm.forward_dynamics(q, v, tau)
        assert np.all(np.isfinite(a)) and np.all(np.isfinite(lam))
        drift = cm.drift(q, v)
        assert np.abs(J @ a + drift).max() < 1e-9 * (1 + np.abs(a).max())
        a_pin, converged = constraint_dynamics(cm, q, v, tau)
        if converged:
            np.testing.assert_allclose(a_pin, a, rtol=0, atol=1e-8 * np.abs(a).max())
        result = cm.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(result.tau, tau, rtol=0, atol=1e-8 * np.abs(tau).max())
        assert result.residual < 1e-8 * (1 + np.abs(cm.mass_matrix(q) @ a).max())
        assert (
            result.rank == EXPECTED[name][1] and result.minimum_norm_rows == cm.n_rows - result.rank
        )
        assert set(result.constraint_forces) == set(cm.names)


def test_pinocchio_constraint_dynamics_converges_on_full_rank_models(models):
    rng = np.random.default_rng(3)
    for name in ("5bar_linkage_iso3d", "digit_like"):
        cm = models[name]
        q, v, _, _ = random_state(cm, rng)
        assert constraint_dynamics(cm, q, v, rng.standard_normal(len(cm.actuated_v)))[1], name


def test_redundant_four_bar_torques_replay_to_the_accelerations():
    cm = four_bar(actuated=("link_B1", "link_B2"))
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, v, J, N = random_state(cm, rng)
        a = N @ rng.standard_normal(N.shape[1]) - np.linalg.pinv(J) @ cm.drift(q, v)
        result = cm.inverse_dynamics(q, v, a)
        assert result.internal == 1 and result.rank == 2 and result.minimum_norm_rows == 1
        a_fd, _ = cm.forward_dynamics(q, v, result.tau)
        np.testing.assert_allclose(a_fd, a, rtol=0, atol=1e-9 * np.abs(a).max())
        # minimum norm: no component along the internal torques (S N)^T t = 0
        SN = N[cm.actuated_v]
        internal = np.linalg.svd(SN.T)[2][-1]
        assert abs(internal @ result.tau) < 1e-9 * np.linalg.norm(result.tau)


def _massless_delta(armature: float) -> ConstrainedModel:
    """The Delta with exactly massless closure bodies and ``armature`` on passive joints.

    As the issue describes it (the published file gives them 6.5 mg and 1.6e-11 kg m^2).
    """
    cm = load_closed_loop(EPR / "robot_delta")
    model = cm.model
    for j in range(1, model.njoints):
        if model.names[j].startswith("closedloop"):
            model.inertias[j] = pin.Inertia.Zero()
        if model.names[j] not in cm.actuated:
            joint = model.joints[j]
            model.armature[joint.idx_v : joint.idx_v + joint.nv] = armature
    cm.data = model.createData()
    return cm


def test_massless_delta_forward_dynamics_says_why_and_armature_fixes_it():
    rng = np.random.default_rng(8)
    cm = _massless_delta(0.0)
    q, v, _, _ = random_state(cm, rng)
    with pytest.raises(SingularDynamicsError, match=r"closedloop.*move without inertia.*armature"):
        cm.forward_dynamics(q, v, np.ones(2))
    cm = _massless_delta(1e-6)  # kg m^2 on every passive joint
    tau = rng.standard_normal(2)
    a, _ = cm.forward_dynamics(q, v, tau)
    assert np.abs(cm.jacobian(q) @ a + cm.drift(q, v)).max() < 1e-9 * np.abs(a).max()
    np.testing.assert_allclose(
        cm.inverse_dynamics(q, v, a).tau, tau, rtol=0, atol=1e-8 * np.abs(tau).max()
    )


def test_cassie_random_accelerations_are_infeasible(models):
    cm = models["cassie"]
    rng = np.random.default_rng(9)
    q, v, J, N = random_state(cm, rng)
    a = N @ rng.standard_normal(N.shape[1]) - np.linalg.pinv(J) @ cm.drift(q, v)
    with pytest.raises(
        InfeasibleMotionError, match="cannot produce this motion: 22 directions"
    ) as err:
        cm.inverse_dynamics(q, v, a)
    assert err.value.residual > 1.0


def test_a_state_off_the_constraints_is_refused_with_the_constraint_name(models):
    cm = models["cassie"]
    q, v, _, _ = random_state(cm, np.random.default_rng(2))
    with pytest.raises(
        InfeasibleMotionError,
        match=r"constraint 'connect .*': the state is off the constraints \(velocity",
    ):
        cm.inverse_dynamics(q, v + 0.1, np.zeros(cm.model.nv))


def test_cassie_completion_with_a_floating_base_and_ball_joints_in_the_task(models):
    """Cassie's completion with nq != nv.

    The task holds the free-flyer (7 q, 6 v), the dependent joints the Achilles ball
    joints (their spin about the rod is left at the minimum-norm rate); no NaN, and the
    completion reports its residuals.
    """
    src = models["cassie"]
    task = ["cassie-pelvis_free"] + [
        f"{side}-{j}"
        for side in ("left", "right")
        for j in ("hip-roll", "hip-yaw", "hip-pitch", "knee", "shin", "heel-spring", "plantar-rod")
    ]
    cm = ConstrainedModel(src.model, src.constraints, src.actuated, task)
    rng = np.random.default_rng(4)
    q0 = cm.project_configuration(src.q_reference)
    guess = pin.integrate(cm.model, q0, 0.02 * rng.standard_normal(cm.model.nv))
    st = cm.complete_state(guess, rng.standard_normal(20), rng.standard_normal(20))
    for x in (st.q, st.v, st.a):
        assert np.all(np.isfinite(x))
    assert set(st.residuals) == {"position", "velocity", "acceleration"}
    assert st.residuals["position"] < 1e-12 and st.residuals["velocity"] < 1e-10
    assert st.residuals["acceleration"] < 1e-8
    # the task coordinates are kept: the tangent difference vanishes on them
    assert np.abs(pin.difference(cm.model, guess, st.q)[cm.task_v]).max() < 1e-14
    assert pinocchio_residual(cm, st.q) < 1e-10


def test_a_task_that_does_not_parametrise_the_motion_is_refused(models):
    src = models["cassie"]
    task = ["cassie-pelvis_free"] + [
        f"{side}-{j}"
        for side in ("left", "right")
        for j in (
            "hip-roll",
            "hip-yaw",
            "hip-pitch",
            "knee",
            "shin",
            "foot",
            "foot-crank",
            "plantar-rod",
        )
    ]
    cm = ConstrainedModel(src.model, src.constraints, src.actuated, task)  # the plantar loops held
    with pytest.raises(
        ConstraintModelError,
        match=r"task joints \['cassie-pelvis_free', .*not independent "
        r"coordinates of the motion here \(the other joints resolve 6 of the 10",
    ):
        cm.complete_state(src.project_configuration(src.q_reference), np.zeros(22), np.zeros(22))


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


def test_nq_differs_from_nv_without_nan(models):
    cm = models["cassie"]
    rng = np.random.default_rng(6)
    q, v, J, N = random_state(cm, rng, spread=0.1)
    r, Jr = cm.residual_jacobian(q)
    a, lam = cm.forward_dynamics(q, v, rng.standard_normal(10))
    for x in (q, v, J, r, Jr, a, lam):
        assert np.all(np.isfinite(x))
    assert np.linalg.norm(q[3:7]) == pytest.approx(1.0, abs=1e-14)


def test_projection_that_cannot_close_names_the_worst_constraint():
    model, loop = four_bar_model()
    loop.joint2_placement = pin.SE3(np.eye(3), np.array([-5.0, 0.0, 0.0]))  # out of reach
    cm = ConstrainedModel(model, [loop], ["link_B1"])
    with pytest.raises(
        ClosureError, match=r"constraint 'four-bar loop': the loops do not close"
    ) as err:
        cm.project_configuration(np.array([1.2, 1.5, 1.7]))
    assert err.value.residual > 1.0


def test_passive_torques_enter_both_directions(models):
    """Springs and dampers given to forward dynamics are balanced by inverse dynamics."""
    cm = models["cassie"]
    rng = np.random.default_rng(12)
    q, v, J, N = random_state(cm, rng, spread=0.1)
    passive = cm.passive_torques(q, v)
    assert np.abs(passive).max() > 1.0  # the shin and heel springs are loaded
    tau = rng.standard_normal(len(cm.actuated_v))
    a, _ = cm.forward_dynamics(q, v, tau, passive=passive)
    np.testing.assert_allclose(
        cm.inverse_dynamics(q, v, a, passive=passive).tau, tau, rtol=0, atol=1e-8
    )
    with pytest.raises(InfeasibleMotionError):  # without the springs the motion is not the same
        cm.inverse_dynamics(q, v, a)


def test_external_point_force_round_trip():
    """A world-frame force at a point of the coupler: forward then inverse dynamics."""
    model, loop = four_bar_model()
    coupler = model.getJointId("link_A2")
    point = pin.Frame(
        "mid",
        coupler,
        model.getFrameId("link_A2"),
        pin.SE3(np.eye(3), np.array([0.4, 0.0, 0.0])),
        pin.OP_FRAME,
    )
    frame = model.addFrame(point)
    cm = ConstrainedModel(model, [loop], ["link_B1"])
    q = cm.project_configuration(np.array([1.2, 1.5, 1.7]))
    N = cm.null_space_basis(cm.jacobian(q))
    v = N[:, 0] * 0.7
    force = [(frame, np.array([3.0, 0.0, -20.0]))]
    a, _ = cm.forward_dynamics(q, v, np.array([1.5]), force)
    assert cm.inverse_dynamics(q, v, a, force).tau == pytest.approx([1.5], rel=1e-10)
    assert cm.inverse_dynamics(q, v, a).tau != pytest.approx([1.5], rel=1e-3)


def test_four_bar_completion_with_a_dependent_row():
    """3 rows of rank 2 resolved by 2 other joints.

    The completed state satisfies all 3 rows; the task basis spans the orthonormal one's motion.
    """
    base = four_bar()
    cm = ConstrainedModel(base.model, base.constraints, base.actuated, task=["link_B1"])
    st = cm.complete_state(base.q_reference + 0.01, np.array([0.8]), np.array([-1.5]))
    assert st.q[0] == base.q_reference[0] + 0.01  # the task joint is held
    assert max(st.residuals.values()) < 1e-12
    assert pinocchio_residual(cm, st.q) < 1e-12
    N_task = cm.null_space_basis(st.J)
    N_orth = base.null_space_basis(st.J)
    assert N_task.shape == N_orth.shape == (3, 1)
    np.testing.assert_allclose(
        np.abs(N_task[:, 0] / np.linalg.norm(N_task)), np.abs(N_orth[:, 0]), atol=1e-12
    )


def test_samples_batch_returns_the_torques_and_names_the_bad_sample(models):
    cm = models["digit_like"]
    rng = np.random.default_rng(13)
    states = [random_state(cm, rng) for _ in range(4)]
    Q = np.array([s[0] for s in states])
    V = np.array([s[1] for s in states])
    T = rng.standard_normal((4, len(cm.actuated_v)))
    A = np.array([cm.forward_dynamics(q, v, t)[0] for q, v, t in zip(Q, V, T)])
    batch = cm.inverse_dynamics_samples(Q, V, A)
    np.testing.assert_allclose(batch.tau, T, rtol=0, atol=1e-8 * np.abs(T).max())
    assert batch.constraint_forces[cm.names[1]].shape == (4, 6)
    assert list(batch.rank) == [18] * 4 and list(batch.internal) == [0] * 4
    A[2] += states[2][3] @ rng.standard_normal(states[2][3].shape[1])  # an unpowered motion
    with pytest.raises(InfeasibleMotionError, match="^sample 2: the actuators cannot produce"):
        cm.inverse_dynamics_samples(Q, V, A)


def test_cassie_closes_from_pinocchios_neutral_configuration(models):
    """``pin.neutral`` leaves the Achilles loops 0.4 m open; the projection still closes them."""
    cm = models["cassie"]
    q0 = pin.neutral(cm.model)
    assert np.abs(cm.residual(q0)).max() > 0.3
    q = cm.project_configuration(q0)
    assert pinocchio_residual(cm, q) < 1e-10 and cm.rank(q) == 10
