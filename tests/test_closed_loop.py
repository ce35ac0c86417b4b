"""The generic closed-loop layer as a whole on models written by others and on Pinocchio's four-bar.

Models in tests/data/peer_models: rows, rank and mobility as published; closure as Pinocchio
evaluates it, forward dynamics against ``pin.constraintDynamics`` and ``J a + drift = 0``,
inverse dynamics returning the torques (``closed_loop.model``).
"""

import numpy as np
import pytest
from closed_loop_peers import (
    EXPECTED,
    constraint_dynamics,
    load_all,
    pinocchio_residual,
    random_state,
    static_scale,
)


@pytest.fixture(scope="module")
def models():
    return load_all()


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


def test_nq_differs_from_nv_without_nan(models):
    cm = models["cassie"]
    rng = np.random.default_rng(6)
    q, v, J, N = random_state(cm, rng, spread=0.1)
    r, Jr = cm.residual_jacobian(q)
    a, lam = cm.forward_dynamics(q, v, rng.standard_normal(10))
    for x in (q, v, J, r, Jr, a, lam):
        assert np.all(np.isfinite(x))
    assert np.linalg.norm(q[3:7]) == pytest.approx(1.0, abs=1e-14)
