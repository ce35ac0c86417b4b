"""Inverse dynamics (``closed_loop.inverse``): minimum norm, round trips, infeasible motions."""

import numpy as np
import pinocchio as pin
import pytest
from closed_loop_peers import load_all, random_state

from rapm_pin.closed_loop import ConstrainedModel
from rapm_pin.closed_loop.four_bar import four_bar, four_bar_model
from rapm_pin.errors import InfeasibleMotionError


@pytest.fixture(scope="module")
def models():
    return load_all()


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
    with pytest.raises(InfeasibleMotionError, match="^sample 2: the actuators cannot produce") as e:
        cm.inverse_dynamics_samples(Q, V, A)
    # the batch is a chunk: its index moves once, keeping the class and the residual
    assert e.value.sample == 2 and e.value.residual > 0
    later = e.value.shifted(3000).with_time(np.arange(4000) * 1e-3)
    assert type(later) is InfeasibleMotionError and later.sample == 3002
    assert later.residual == e.value.residual
    assert str(later).startswith("sample 3002 (t = 3.002 s): the actuators cannot produce")
    with pytest.raises(InfeasibleMotionError) as one:  # one state: no index, nothing to shift
        cm.inverse_dynamics(Q[2], V[2], A[2])
    assert one.value.sample is None and one.value.shifted(5) is one.value
