"""Bad arguments to the closed-loop methods get the package's errors, naming the argument."""

import numpy as np
import pytest
from closed_loop_peers import EPR

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop
from rapm_pin.closed_loop.four_bar import four_bar
from rapm_pin.errors import ArgumentError, InfeasibleMotionError, RapmError


@pytest.fixture(scope="module")
def state():
    """The four-bar and a consistent state ``(q, v, a)``."""
    cm = four_bar()
    q = cm.q_reference
    v = cm.null_space_basis(cm.jacobian(q))[:, 0]
    a, _ = cm.forward_dynamics(q, v, np.array([1.0]))
    return cm, q, v, a


def test_nan_velocity_is_refused_not_answered_with_nan_torques(state):
    cm, q, v, a = state
    bad = v.copy()
    bad[2] = np.nan
    with pytest.raises(
        ArgumentError, match=r"^inverse_dynamics: v: not finite \(nan at index 2\)$"
    ):
        cm.inverse_dynamics(q, bad, a)
    with pytest.raises(
        ArgumentError, match=r"^forward_dynamics: v: not finite \(nan at index 2\)$"
    ):
        cm.forward_dynamics(q, bad, np.array([1.0]))
    A = np.array([a, a])
    A[1, 0] = np.inf
    with pytest.raises(
        ArgumentError, match=r"^inverse_dynamics_samples: A: not finite \(inf at index \(1, 0\)\)$"
    ):
        cm.inverse_dynamics_samples(np.array([q, q]), np.array([v, v]), A)
    assert issubclass(ArgumentError, RapmError)


def test_forward_dynamics_refuses_states_off_the_constraints(state):
    cm, q, v, _ = state
    with pytest.raises(
        InfeasibleMotionError,
        match=r"^constraint 'four-bar loop': the state is off the constraints \(position residual",
    ):
        cm.forward_dynamics(q + np.array([0.0, 0.05, 0.0]), v, np.array([1.0]))
    with pytest.raises(
        InfeasibleMotionError,
        match=r"^constraint 'four-bar loop': the state is off the constraints \(velocity residual",
    ):
        cm.forward_dynamics(q, v + np.array([0.0, 0.3, 0.0]), np.array([1.0]))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q[:2], v, a),
            r"inverse_dynamics: q: shape \(2,\), expected \(3,\)",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, "abc", a),
            r"inverse_dynamics: v: not an array of numbers \(ragged or of <U3 values\)",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, ["0.1", "0", "0"], a),
            r"inverse_dynamics: v: not an array of numbers",
        ),
        (
            lambda cm, q, v, a: cm.forward_dynamics(q, v, [1.0, 2.0]),
            r"forward_dynamics: tau: shape \(2,\), expected \(1,\)",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, v, a, forces=[(999, [0.0, 0.0, 1.0])]),
            r"inverse_dynamics: forces\[0\]: no frame 999 in the model \(ids 0\.\.\d+\)",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, v, a, forces=[(1.5, [0.0, 0.0, 1.0])]),
            r"inverse_dynamics: forces\[0\]: frame id 1.5 is not an integer",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, v, a, forces=[(1, [0.0, 1.0])]),
            r"inverse_dynamics: forces\[0\] force: shape \(2,\), expected \(3,\)",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, v, a, passive=np.zeros(2)),
            r"inverse_dynamics: passive: shape \(2,\), expected \(3,\)",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics(q, v, a, state_tol=-1.0),
            r"inverse_dynamics: state_tol=-1.0: not positive and finite",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics_samples([q, q], [v, v[:2]], [a, a]),
            r"inverse_dynamics_samples: V: not an array of numbers",
        ),
        (
            lambda cm, q, v, a: cm.inverse_dynamics_samples([q, q], [v], [a, a]),
            r"inverse_dynamics_samples: V: shape \(1, 3\), expected \(2, 3\)",
        ),
        (
            lambda cm, q, v, a: cm.project_configuration(q, max_iter=0),
            r"project_configuration: max_iter=0: not a positive integer",
        ),
        (
            lambda cm, q, v, a: cm.project_configuration(q, fixed=[7]),
            r"project_configuration: fixed: not velocity indices 0\.\.2",
        ),
        (
            lambda cm, q, v, a: cm.project_configuration([np.nan, 0, 0]),
            r"project_configuration: q_guess: not finite \(nan at index 0\)",
        ),
        (
            lambda cm, q, v, a: cm.jacobian(q, out=np.zeros((2, 3))),
            r"jacobian: out: expected a \(3, 3\) array",
        ),
        (
            lambda cm, q, v, a: cm.residual(None),
            r"residual: q: not an array of numbers \(ragged or of object values\)",
        ),
        (
            lambda cm, q, v, a: cm.mass_matrix(q[None]),
            r"mass_matrix: q: shape \(1, 3\), expected \(3,\)",
        ),
        (
            lambda cm, q, v, a: cm.null_space_basis(np.zeros((2, 3))),
            r"null_space_basis: J: shape \(2, 3\), expected \(3, 3\)",
        ),
    ],
)
def test_bad_arguments_name_the_method_and_argument(state, call, message):
    cm, q, v, a = state
    with pytest.raises(ArgumentError, match="^" + message):
        call(cm, q, v, a)


def test_non_unit_quaternions_are_refused():
    cm = load_closed_loop(EPR / "5bar_linkage_iso6d")
    q = cm.project_configuration(cm.q_reference)
    ball = cm.model.joints[cm.model.getJointId("part_4_part_6_rev2")]
    q_bad = q.copy()
    q_bad[ball.idx_q : ball.idx_q + 4] *= 1.1
    with pytest.raises(
        ArgumentError, match=r"^inverse_dynamics: q: a quaternion of the configuration does not"
    ):
        cm.inverse_dynamics(q_bad, np.zeros(cm.model.nv), np.zeros(cm.model.nv))
    np.testing.assert_allclose(cm.project_configuration(q_bad), q, atol=1e-12)  # normalized


def test_batch_arguments_are_checked():
    src = load_closed_loop(EPR / "5bar_linkage_iso3d")
    cm = ConstrainedModel(src.model, src.constraints, src.actuated, task=src.actuated)
    Q = np.array([src.project_configuration(src.q_reference)] * 3)
    with pytest.raises(
        ArgumentError, match=r"^batch_inverse_dynamics: V_task: shape \(2, 2\), expected \(3, 2\)"
    ):
        cm.batch_inverse_dynamics(Q, np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(
        ArgumentError,
        match=r"^batch_inverse_dynamics: forces\[0\] force: shape \(3,\), expected \(3, 3\)",
    ):
        cm.batch_inverse_dynamics(Q, np.zeros((3, 2)), np.zeros((3, 2)), [(1, np.zeros(3))])
    tau = cm.batch_inverse_dynamics(Q, np.zeros((3, 2)), np.zeros((3, 2)))[0]
    assert tau.shape == (3, 2) and np.all(np.isfinite(tau))
