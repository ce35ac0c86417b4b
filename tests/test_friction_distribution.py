"""The torque distributions with HKP friction (issue 16): exact over the four sign quadrants."""

import numpy as np
import pytest
from conftest import assert_rel

import rapm_pin as rp
from rapm_pin import denoc, kinematics, lagrange
from rapm_pin.online import OnlineInverseDynamics
from rapm_pin.trajectory import reference_trajectory_at

STRATEGIES = ("min-max", "bounded", "compressive-hkp", "min-hkp-load")


@pytest.fixture(scope="module")
def chew(traj):
    return reference_trajectory_at(traj.t[::10])


@pytest.fixture(scope="module")
def limit(mf, chew):
    return 0.9 * float(np.abs(rp.inverse_dynamics(mf, chew).tau).max())


def _options(strategy, limit):
    if strategy in ("bounded", "min-hkp-load"):
        return {"torque_limit": limit, "fallback": True}
    return {}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_without_friction_the_quadrant_solver_is_todays_distribution(mech, chew, strategy):
    """``mu = 0``, no motor friction: the per-quadrant kernel equals the null-space solvers."""
    lim = 0.9 * float(np.abs(rp.inverse_dynamics(mech, chew).tau).max())
    ref = rp.inverse_dynamics(
        mech, chew, distribution=strategy, distribution_options=_options(strategy, lim)
    )
    r = denoc.solve_with_friction(  # the quadrant route at mu = 0 (solve takes it with friction)
        mech, chew.q, chew.qd, chew.qdd, chew.bite_force, distribution=strategy, torque_limit=lim
    )
    assert_rel(r.tau, ref.tau, 1e-12, strategy)
    assert_rel(r.hkp_force, ref.hkp_force, 1e-12, strategy)
    np.testing.assert_array_equal(r.infeasible, ref.extras["infeasible"])


def _objective(strategy, tau_dyn, tau, N, lim):
    """Objective (inf where infeasible) of each strategy at torques/forces ``(S, ...)``."""
    tol = 1e-9
    if strategy == "min-max":
        return np.abs(tau).max(-1)
    if strategy == "compressive-hkp":
        return np.where(np.all(N >= -tol, -1), np.sum(tau_dyn**2, -1), np.inf)
    ok = np.all(np.abs(tau) <= lim * (1 + tol), -1)
    value = np.sum(N**2, -1) if strategy == "min-hkp-load" else np.sum(tau_dyn**2, -1)
    return np.where(ok, value, np.inf)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_denoc_lagrange_online_and_a_brute_force_grid_agree(mf, chew, limit, strategy):
    opts = _options(strategy, limit)
    d = rp.inverse_dynamics(mf, chew, distribution=strategy, distribution_options=opts)
    g = rp.inverse_dynamics(
        mf, chew, method="lagrange", distribution=strategy, distribution_options=opts
    )
    assert_rel(g.tau, d.tau, 1e-9, f"{strategy} tau")
    assert_rel(g.hkp_force, d.hkp_force, 1e-9, f"{strategy} HKP")
    online = OnlineInverseDynamics(mf, chew.q[0], distribution=strategy, distribution_options=opts)
    for n in (0, 61, 250):
        r = online(d.theta[n], d.theta_d[n], d.theta_dd[n], chew.bite_force[n])
        assert_rel(r.tau, d.tau[n], 1e-9, f"online {strategy}")
    # no grid point of Lagrange's family does better, and the answer itself is feasible
    picks = [0, 61, 67, 133, 250, 400]
    m = kinematics.ee_motion(mf, chew.q[picks], chew.qd[picks], chew.qdd[picks])
    fam = lagrange.friction_family(mf, m, chew.bite_force[picks])
    mu = mf.hkp.friction
    coarse = np.linspace(-15.0, 15.0, 151)
    fine = np.linspace(-0.05, 0.05, 51)
    for j, n in enumerate(picks):
        N = d.hkp_force[n]
        tau_dyn = d.tau[n] - d.tau_friction[n]
        best = _objective(strategy, tau_dyn, d.tau[n], N, limit)
        assert np.isfinite(best) or d.extras["infeasible"][n]
        if not np.isfinite(best):
            continue
        for grid in ((coarse, coarse), (N[0] + fine, N[1] + fine)):
            NL, NR = np.meshgrid(*grid, indexing="ij")
            pts = np.stack([NL.ravel(), NR.ravel()], -1)
            t_dyn = fam.a[j] + pts @ fam.G[j].T + mu * np.abs(pts) @ fam.H[j].T
            values = _objective(strategy, t_dyn, t_dyn + fam.tau_friction[j], pts, limit)
            assert best <= np.min(values) * (1 + 1e-9) + 1e-15, (strategy, n)


def test_compressive_hkp_pushes_and_bounded_respects_the_delivered_limits(mf, chew, limit):
    c = rp.inverse_dynamics(
        mf, chew, distribution="compressive-hkp", distribution_options={"margin": 0.5}
    )
    assert c.hkp_force.min() >= 0.5 - 1e-9
    b = rp.inverse_dynamics(
        mf,
        chew,
        distribution="bounded",
        distribution_options={"torque_limit": limit, "fallback": True},
    )
    ok = ~b.extras["infeasible"]
    assert ok.sum() > 0.9 * ok.size
    assert np.abs(b.tau[ok]).max() <= limit * (1 + 1e-9)  # the delivered torques, friction in
    with pytest.raises(rp.DistributionError, match="bounded: infeasible at samples"):
        rp.inverse_dynamics(
            mf, chew, distribution="bounded", distribution_options={"torque_limit": 0.5 * limit}
        )
