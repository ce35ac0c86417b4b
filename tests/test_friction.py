"""The friction model's kernels: motor friction, slip direction and the exact quadrant search."""

import numpy as np
import pytest
from scipy.optimize import nnls

from rapm_pin import friction


def random_problem(rng, S=40, scale_h=1.0):
    a = rng.standard_normal((S, 6))
    G = rng.standard_normal((S, 6, 2))
    H = scale_h * rng.standard_normal((S, 6, 2))
    return a, G, H


def objective(a, G, H, mu, N, W=None):
    tau = a + G @ N + mu * H @ np.abs(N)
    return tau @ (np.eye(6) if W is None else W) @ tau


def test_nnls2_equals_scipy_nnls():
    rng = np.random.default_rng(1)
    y = np.empty(2)
    for _ in range(300):
        a, C = rng.standard_normal(6), rng.standard_normal((6, 2))
        r2 = friction.nnls2(a, C, y)
        ref, rnorm = nnls(C, -a)
        assert np.allclose(y, ref, rtol=1e-12, atol=1e-12)
        assert r2 == pytest.approx(rnorm**2, rel=1e-12, abs=1e-14)


def test_without_friction_the_search_is_the_plain_minimum_norm():
    """``mu = 0``: the global minimum over all quadrants is the unconstrained least squares."""
    rng = np.random.default_rng(2)
    a, G, H = random_problem(rng)
    tau, N, _ = friction.min_norm(a, G, H, 0.0)
    for n in range(a.shape[0]):
        ref = np.linalg.lstsq(G[n], -a[n], rcond=None)[0]
        assert np.allclose(N[n], ref, rtol=1e-11, atol=1e-12)
        assert np.allclose(tau[n], a[n] + G[n] @ ref, atol=1e-12)


@pytest.mark.parametrize("mu", [0.05, 0.2, 1.0])
def test_no_point_of_a_fine_grid_beats_the_search(mu):
    rng = np.random.default_rng(3)
    a, G, H = random_problem(rng, S=12)
    tau, N, quadrant = friction.min_norm(a, G, H, mu)
    grid = np.linspace(-4.0, 4.0, 161)
    NL, NR = np.meshgrid(grid, grid, indexing="ij")
    pts = np.stack([NL.ravel(), NR.ravel()], -1)
    for n in range(a.shape[0]):
        best = objective(a[n], G[n], H[n], mu, N[n])
        taus = a[n] + pts @ G[n].T + mu * np.abs(pts) @ H[n].T
        assert best <= np.min(np.einsum("ij,ij->i", taus, taus)) + 1e-12
        # the returned torques are the model evaluated at the returned forces
        assert np.allclose(tau[n], a[n] + G[n] @ N[n] + mu * H[n] @ np.abs(N[n]), atol=1e-13)
        signs = friction.QUADRANTS[quadrant[n]]
        assert np.all(signs * N[n] >= 0.0)  # the chosen pattern agrees with the forces


def test_weighted_objective():
    rng = np.random.default_rng(4)
    a, G, H = random_problem(rng, S=8)
    B = rng.standard_normal((6, 6))
    W = B @ B.T + 6 * np.eye(6)
    _, N, _ = friction.min_norm(a, G, H, 0.3, weight=W)
    grid = np.linspace(-4.0, 4.0, 121)
    for n in range(a.shape[0]):
        best = objective(a[n], G[n], H[n], 0.3, N[n], W)
        assert all(
            best <= objective(a[n], G[n], H[n], 0.3, np.array([x, y]), W) + 1e-12
            for x in grid[::4]
            for y in grid[::4]
        )


def test_faces_are_reached_where_the_interior_has_the_wrong_sign():
    """A problem whose unconstrained minimum sits in a quadrant where friction pushes it out.

    The answer lies on a face (one normal force exactly zero) and beats both neighbours.
    """
    G = np.zeros((6, 2))
    G[0, 0], G[1, 1] = 1.0, 1.0
    H = np.zeros((6, 2))
    H[0, 0] = 2.0  # friction of the left condyle opposes its own normal force's effect
    a = np.array([[0.5, -1.0, 0, 0, 0, 0]])
    tau, N, _ = friction.min_norm(a, G[None], H[None], 1.0)
    assert N[0, 0] == 0.0 and N[0, 1] == pytest.approx(1.0)
    assert np.allclose(tau[0], [0.5, 0, 0, 0, 0, 0])


def test_motor_friction_and_its_power():
    rng = np.random.default_rng(5)
    theta_d = rng.standard_normal(6)
    b, c, w = rng.random(6) * 1e-3, rng.random(6) * 1e-2, 0.01 + rng.random(6)
    c[2] = 0.0
    out = np.empty(6)
    friction.motor_friction_torque(theta_d, b, c, w, out)
    np.testing.assert_allclose(out, b * theta_d + c * np.tanh(theta_d / w), rtol=1e-14, atol=0)
    assert friction.motor_friction_power(theta_d, b, c, w) == pytest.approx(
        out @ theta_d, rel=1e-14
    )
    assert friction.motor_friction_power(theta_d, b, c, w) >= 0.0  # it only dissipates


def test_slip_direction():
    v = np.array([3e-3, -4e-3, 0.0])
    u = np.empty(3)
    friction.slip_direction(v, 1e-3, u)
    np.testing.assert_allclose(u, v / np.sqrt(25e-6 + 1e-6), rtol=1e-14, atol=0)
    assert np.linalg.norm(u) < 1.0
