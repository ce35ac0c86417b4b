"""The tolerances of the generic layer (``closed_loop.rank.Tolerances``), on CAD-rounded data."""

import numpy as np
import pinocchio as pin
import pytest

from rapm_pin.closed_loop import ConstrainedModel, Tolerances
from rapm_pin.closed_loop.four_bar import four_bar
from rapm_pin.errors import ClosureError, ConstraintModelError

MOTORS = ["leg0_j0", "leg1_j0", "leg2_j0"]


def spherical_manipulator(decimals: int | None = None) -> tuple[pin.Model, list]:
    """An Agile-Eye-like 3-RRR spherical parallel manipulator, turned by a random rotation.

    Three legs of three hinges whose axes all pass through the origin (mutually orthogonal at
    the home pose); leg 0 carries the platform, legs 1 and 2 are welded to it. Exactly built,
    the 12 weld rows have rank 6 (the linear rows follow from the angular ones about the
    centre): mobility 3. ``decimals``: positions and axes rounded as a CAD export would.
    """
    rng = np.random.default_rng(1)
    turn = pin.exp3(rng.standard_normal(3))
    e = np.eye(3)
    rounded = (lambda x: x) if decimals is None else (lambda x: np.round(x, decimals))
    model, ends = pin.Model(), []
    for i, axes in enumerate([(e[0], e[1], e[2]), (e[1], e[2], e[0]), (e[2], e[0], e[1])]):
        axes = [turn @ a for a in axes]
        parent, origin = 0, np.zeros(3)
        for k, (axis, radius) in enumerate(zip(axes, (0.10, 0.12, 0.08))):
            point = radius * axis
            axis = rounded(axis) / np.linalg.norm(rounded(axis))
            placement = pin.SE3(np.eye(3), rounded(point - origin))
            jid = model.addJoint(
                parent, pin.JointModelRevoluteUnaligned(axis), placement, f"leg{i}_j{k}"
            )
            mass = 0.3 if k < 2 else (1.0 if i == 0 else 0.05)
            model.appendBodyToJoint(jid, pin.Inertia.FromSphere(mass, 0.02), pin.SE3.Identity())
            parent, origin = jid, point
        ends.append((jid, origin))
    platform, platform_origin = ends[0]
    welds = []
    for i in (1, 2):
        jid, origin = ends[i]
        anchor = pin.SE3(np.eye(3), rounded(origin - platform_origin))
        weld = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D, model, jid, pin.SE3.Identity(), platform, anchor, pin.LOCAL
        )
        weld.name = f"weld {i}"
        welds.append(weld)
    return model, welds


def _state(cm, rng):
    q = cm.project_configuration(pin.neutral(cm.model))
    q = cm.project_configuration(pin.integrate(cm.model, q, 0.1 * rng.standard_normal(cm.model.nv)))
    N = cm.null_space_basis(cm.jacobian(q))
    return q, N @ rng.standard_normal(N.shape[1])


@pytest.mark.parametrize("decimals", [None, 6, 5])
def test_cad_rounded_spherical_manipulator_keeps_its_mobility(decimals):
    cm = ConstrainedModel(*spherical_manipulator(decimals), MOTORS)
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility) == (12, 6, 3)
    q, v = _state(cm, np.random.default_rng(0))
    # the weld residual left is the rounding's inconsistency, in the dependent rows' directions
    assert np.abs(cm.residual(q)).max() <= cm.tolerances.dependent_tol
    tau = np.array([0.1, -0.2, 0.3])
    a, _ = cm.forward_dynamics(q, v, tau)
    result = cm.inverse_dynamics(q, v, a)
    np.testing.assert_allclose(result.tau, tau, rtol=0, atol=1e-8)
    assert (result.rank, result.mobility) == (6, 3)


def test_rounded_and_exact_manipulators_have_the_same_dynamics():
    """Rounding to 1 um changes the forward dynamics by about that much, not by a mechanism."""
    exact = ConstrainedModel(*spherical_manipulator(None), MOTORS)
    rounded = ConstrainedModel(*spherical_manipulator(6), MOTORS)
    q, v = _state(exact, np.random.default_rng(2))
    q_r = rounded.project_configuration(q)
    N = rounded.null_space_basis(rounded.jacobian(q_r))
    v_r = N @ np.linalg.lstsq(N, v, rcond=None)[0]
    tau = np.array([0.2, 0.1, -0.3])
    a, _ = exact.forward_dynamics(q, v, tau)
    a_r, _ = rounded.forward_dynamics(q_r, v_r, tau)
    assert np.abs(a_r - a).max() < 1e-3 * np.abs(a).max()


def test_the_old_tight_rank_tolerance_locks_the_rounded_manipulator():
    """With ``rank_rtol=1e-9`` the rounding's singular values (~4e-7) count as rows: locked."""
    model, welds = spherical_manipulator(6)
    default = ConstrainedModel(model, welds, MOTORS)
    tight = ConstrainedModel(model, welds, MOTORS, rank_rtol=1e-9)
    q = default.project_configuration(pin.neutral(model))
    assert (default.rank(q), tight.rank(q)) == (6, 9)  # nv = 9: no motion left
    with pytest.raises(ClosureError, match="the loops do not close"):
        tight.project_configuration(pin.neutral(model))
    assert ConstrainedModel(*spherical_manipulator(None), MOTORS, rank_rtol=1e-9).mobility == 3


def test_defaults_follow_the_model_size():
    cm = four_bar()
    L = cm.tolerances.length_scale
    # at the neutral configuration the links lie along x: from the fixed pivot at -0.5 m to the
    # closure frame at 0.5 + 0.6 + 1.0 + 0.6 = 2.7 m
    assert L == pytest.approx(3.2, rel=1e-12)
    assert cm.tolerances.dependent_tol == pytest.approx(10 * 1e-5 * L)
    assert cm.tolerances.closure_tol == pytest.approx(1e-12 * L)
    tight = ConstrainedModel(cm.model, cm.constraints, cm.actuated, closure_tol=1e-14)
    assert tight.tolerances.closure_tol == 1e-14
    base = Tolerances(state_tol=1e-6)
    assert ConstrainedModel(cm.model, cm.constraints, tolerances=base).tolerances.state_tol == 1e-6


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"rank_rtol": -1.0}, "tolerance rank_rtol=-1.0: not positive and finite"),
        ({"state_tol": float("nan")}, "tolerance state_tol=nan: not positive and finite"),
        ({"closure_tol": "1e-9"}, "tolerance closure_tol='1e-9': not a number"),
        ({"tolerances": {"rank_rtol": 1e-5}}, "tolerances: a Tolerances, not dict"),
    ],
)
def test_bad_tolerances_are_refused(options, message):
    cm = four_bar()
    with pytest.raises(ConstraintModelError, match=message):
        ConstrainedModel(cm.model, cm.constraints, cm.actuated, **options)


def test_nested_single_blas_thread_contexts_hold_one_limit_and_restore_it():
    from threadpoolctl import threadpool_info

    from rapm_pin.closed_loop.rank import single_blas_thread

    def blas_threads():
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    before = blas_threads()
    with single_blas_thread():
        with single_blas_thread():
            assert set(blas_threads()) == {1}
        assert set(blas_threads()) == {1}  # the inner exit keeps the outer limit
    assert blas_threads() == before
    with pytest.raises(ZeroDivisionError), single_blas_thread():
        1 / 0
    assert blas_threads() == before
