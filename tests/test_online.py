"""The real-time call: warm-started, checked, status codes, and the batch path's errors."""

import dataclasses

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import denoc, kinematics
from rapm_pin.online import OnlineInverseDynamics, Status


@pytest.fixture(scope="module")
def chew(mech, traj):
    return rp.inverse_dynamics(mech, traj)


def test_whole_chew_sample_by_sample_equals_the_batch_denoc(mech, traj, chew):
    online = OnlineInverseDynamics(mech, traj.q[0])
    tau, hkp = np.empty(6), np.empty(2)
    th, thd, thdd, f = (
        np.ascontiguousarray(a) for a in (chew.theta, chew.theta_d, chew.theta_dd, traj.bite_force)
    )
    err_tau = err_hkp = err_q = 0.0
    for n in range(traj.n_samples):
        assert online.compute(th[n], thd[n], thdd[n], f[n], tau, hkp) == Status.OK
        err_tau = max(err_tau, np.max(np.abs(tau - chew.tau[n])))
        err_hkp = max(err_hkp, np.max(np.abs(hkp - chew.hkp_force[n])))
        err_q = max(err_q, np.max(np.abs(online.q[0] - traj.q[n])))
    assert err_tau <= 1e-10 * np.abs(chew.tau).max()
    assert err_hkp <= 1e-10 * np.abs(chew.hkp_force).max()
    assert err_q <= 1e-12
    r = online(th[-1], thd[-1], thdd[-1], f[-1])
    assert r.tau.shape == (6,) and r.hkp_force.shape == (2,)
    np.testing.assert_allclose(r.qd, traj.qd[-1], rtol=0, atol=1e-10 * np.abs(traj.qd).max())
    np.testing.assert_allclose(r.qdd, traj.qdd[-1], rtol=0, atol=1e-9 * np.abs(traj.qdd).max())


def _bad_state(mech, q):
    """Crank angles of a task pose (unchecked) and zero rates."""
    return kinematics.inverse_kinematics(mech, q, check=False), np.zeros(6), np.zeros(6)


def test_bad_state_status_and_the_batch_error(mech):
    q = np.array([-0.003, 0.0, 0.0, 0.0])  # condyles pushed behind x_range
    theta, thd, thdd = _bad_state(mech, q)
    online = OnlineInverseDynamics(mech, q)
    tau, hkp = np.empty(6), np.empty(2)
    assert online.compute(theta, thd, thdd, np.zeros(3), tau, hkp) == Status.CONDYLE_OUT_OF_RANGE
    with pytest.raises(rp.WorkspaceError) as batch_error:
        denoc.solve(mech, q[None], np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 3)))
    with pytest.raises(rp.WorkspaceError) as online_error:
        online(theta, thd, thdd)
    assert str(online_error.value) == str(batch_error.value)
    assert str(online_error.value).startswith("sample 0: left condyle at X = -0.029 m")


def test_forward_kinematics_failure_is_a_status_and_keeps_the_warm_start(mech):
    online = OnlineInverseDynamics(mech)
    theta = np.full(6, 2.5)  # no pose closes these loops
    tau, hkp = np.empty(6), np.empty(2)
    status = online.compute(theta, np.zeros(6), np.zeros(6), np.zeros(3), tau, hkp)
    assert status == Status.FK_NOT_CONVERGED
    assert np.all(online.q == 0.0)
    with pytest.raises(rp.WorkspaceError) as batch_error:
        kinematics.forward_kinematics(mech, theta)
    with pytest.raises(rp.WorkspaceError) as online_error:
        online(theta, np.zeros(6), np.zeros(6))
    assert str(online_error.value) == str(batch_error.value)


def test_result_beyond_the_sanity_bound(mech, traj, chew):
    online = OnlineInverseDynamics(mech, traj.q[100])
    tau, hkp = np.empty(6), np.empty(2)
    absurd = np.full(6, 1e9)  # rad/s^2: a wrong unit or a jump in a path
    n = 100
    status = online.compute(chew.theta[n], chew.theta_d[n], absurd, traj.bite_force[n], tau, hkp)
    assert status == Status.BEYOND_SANITY_BOUND
    with pytest.raises(rp.WorkspaceError, match=r"^sample 0: result beyond the sanity bound"):
        online(chew.theta[n], chew.theta_d[n], absurd, traj.bite_force[n])


def test_warmup_is_documented_and_repeatable(mech, traj):
    online = OnlineInverseDynamics(mech, warmup=False)
    assert online.warmup_seconds is None
    online.q[0] = traj.q[10]  # a warm start elsewhere: the warm-up call must leave it
    online.warmup()
    np.testing.assert_array_equal(online.q[0], traj.q[10])


def test_forward_kinematics_alone(mech, traj, chew):
    online = OnlineInverseDynamics(mech, traj.q[10])
    q = np.empty(4)
    assert online.forward_kinematics(np.ascontiguousarray(chew.theta[11]), q) == Status.OK
    np.testing.assert_allclose(q, traj.q[11], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(online.q[0], traj.q[10])
    assert online.forward_kinematics(np.full(6, 2.5), q) == Status.FK_NOT_CONVERGED


DISTRIBUTIONS = [
    ("bounded", {"torque_limit": 0.31}),
    ("compressive-hkp", {"margin": 0.3}),
    ("min-max", {}),
    ("min-hkp-load", {"torque_limit": 0.45}),
]


@pytest.mark.parametrize("strategy,opts", DISTRIBUTIONS)
def test_online_distribution_equals_the_batch_library_solvers(mech, traj, strategy, opts):
    """Chosen at construction, solved exactly in the compiled call; ProxQP / HiGHS in the batch."""
    sub = traj.slice(560, 860)  # the first bite (the largest torques and HKP loads)
    library = {**opts, "solver": "library"}
    batch = rp.inverse_dynamics(mech, sub, distribution=strategy, distribution_options=library)
    online = OnlineInverseDynamics(mech, sub.q[0], distribution=strategy, distribution_options=opts)
    assert np.abs(batch.extras["z"]).max() > 0
    for n in range(sub.n_samples):
        r = online(batch.theta[n], batch.theta_d[n], batch.theta_dd[n], sub.bite_force[n])
        np.testing.assert_allclose(r.tau, batch.tau[n], rtol=0, atol=1e-9 * np.abs(batch.tau).max())
        np.testing.assert_allclose(
            r.hkp_force, batch.hkp_force[n], rtol=0, atol=1e-9 * np.abs(batch.hkp_force).max()
        )


def test_infeasible_online_distribution(mech, traj, chew):
    online = OnlineInverseDynamics(
        mech, traj.q[700], distribution="bounded", distribution_options={"torque_limit": 0.05}
    )
    tau, hkp = np.empty(6), np.empty(2)
    args = (chew.theta[700], chew.theta_d[700], chew.theta_dd[700], traj.bite_force[700])
    assert online.compute(*args, tau, hkp) == Status.INFEASIBLE_DISTRIBUTION
    with pytest.raises(rp.RapmError, match=r"^bounded: infeasible at samples 0 \(fallback=True"):
        online(*args)
    kept = OnlineInverseDynamics(
        mech,
        traj.q[700],
        distribution="bounded",
        distribution_options={"torque_limit": 0.05, "fallback": True},
    )
    np.testing.assert_allclose(
        kept(*args).tau, chew.tau[700], rtol=0, atol=1e-10 * np.abs(chew.tau).max()
    )


def test_online_distribution_takes_the_mechanism_file_limits(mech, traj):
    """As the batch path: ``bounded`` without ``torque_limit`` uses every chain's own limit."""
    limited = dataclasses.replace(
        mech, chains=tuple(dataclasses.replace(c, torque_limit=0.31) for c in mech.chains)
    )
    sub = traj.slice(560, 600)
    batch = rp.inverse_dynamics(limited, sub, distribution="bounded")
    online = OnlineInverseDynamics(limited, sub.q[0], distribution="bounded")
    assert np.abs(batch.extras["z"]).max() > 0  # the limits are active
    for n in range(sub.n_samples):
        r = online(batch.theta[n], batch.theta_d[n], batch.theta_dd[n], sub.bite_force[n])
        np.testing.assert_allclose(r.tau, batch.tau[n], rtol=0, atol=1e-12)
    with pytest.raises(rp.OptionError, match="bounded needs torque limits"):
        OnlineInverseDynamics(mech, distribution="bounded", warmup=False)
    with pytest.raises(rp.OptionError, match="the online call solves the distributions exactly"):
        OnlineInverseDynamics(
            limited, distribution="bounded", distribution_options={"solver": "library"}
        )
