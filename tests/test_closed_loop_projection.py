"""Closure and completion (``closed_loop.projection``): any joint type, refusals that say why."""

import numpy as np
import pinocchio as pin
import pytest
from closed_loop_peers import load_all, pinocchio_residual

from rapm_pin.closed_loop import ConstrainedModel
from rapm_pin.closed_loop.four_bar import four_bar, four_bar_model
from rapm_pin.errors import ClosureError, ConstraintModelError


@pytest.fixture(scope="module")
def models():
    return load_all()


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


def test_projection_that_cannot_close_names_the_worst_constraint():
    model, loop = four_bar_model()
    loop.joint2_placement = pin.SE3(np.eye(3), np.array([-5.0, 0.0, 0.0]))  # out of reach
    cm = ConstrainedModel(model, [loop], ["link_B1"])
    with pytest.raises(
        ClosureError, match=r"constraint 'four-bar loop': the loops do not close"
    ) as err:
        cm.project_configuration(np.array([1.2, 1.5, 1.7]))
    assert err.value.residual > 1.0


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


def test_cassie_closes_from_pinocchios_neutral_configuration(models):
    """``pin.neutral`` leaves the Achilles loops 0.4 m open; the projection still closes them."""
    cm = models["cassie"]
    q0 = pin.neutral(cm.model)
    assert np.abs(cm.residual(q0)).max() > 0.3
    q = cm.project_configuration(q0)
    assert pinocchio_residual(cm, q) < 1e-10 and cm.rank(q) == 10
