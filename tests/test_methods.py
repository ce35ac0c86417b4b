"""The method contract (``rapm_pin.methods``): one result type, local errors, own distributions."""

import inspect
import warnings

import numpy as np
import pytest
from conftest import assert_rel

import rapm_pin as rp
from rapm_pin import denoc, kinematics, lagrange
from rapm_pin.methods import METHODS, MethodResult
from rapm_pin.pinocchio_model import PinocchioRAPM
from rapm_pin.solve import task_motion_6d

CASES = {
    "weighted": {"weights": [3.0, 3.0, 1.0, 1.0, 0.5, 0.5]},
    "min-max": {},
    "bounded": {"torque_limit": 0.31},
    "compressive-hkp": {"margin": 0.3},
    "min-hkp-load": {"torque_limit": 0.45},
}


@pytest.fixture(scope="module")
def bite(traj):
    """Every tenth sample of the first bite (the largest torques and HKP loads)."""
    return rp.trajectory.reference_trajectory_at(traj.t[560:860:10])


@pytest.fixture(scope="module")
def distributed(mech, bite):
    return {
        (m, k): rp.inverse_dynamics(mech, bite, m, distribution=k, distribution_options=o)
        for m in METHODS
        for k, o in CASES.items()
    }


def _shapes(r: MethodResult, n: int, counterpart: bool):
    six = (n, 6)
    for name in ("tau", "theta", "theta_d", "theta_dd", "x6", "x6_d", "x6_dd", "tau_friction"):
        assert getattr(r, name).shape == six, name
        assert np.all(np.isfinite(getattr(r, name))), name
    if counterpart:
        assert r.hkp_force is None
    else:
        assert r.hkp_force.shape == (n, 2)
    assert r.loop_forces is None or r.loop_forces.shape == (n, 6, 3)


@pytest.mark.parametrize("counterpart", [False, True], ids=["RAPM", "6RSS"])
@pytest.mark.parametrize("name", list(METHODS))
def test_every_method_returns_the_one_result_type(mech, mf, traj, name, counterpart):
    sub = traj.slice(1000, 1012)
    x, xd, xdd = task_motion_6d(mech, sub) if counterpart else (sub.q, sub.qd, sub.qdd)
    entry = METHODS[name]
    solver = entry.prepare(mech)  # per-mechanism state built once, then chunk by chunk
    r = solver(x, xd, xdd, sub.bite_force, counterpart=counterpart)
    assert isinstance(r, MethodResult)
    _shapes(r, sub.n_samples, counterpart)
    assert r.infeasible is None and r.z is None  # no distribution asked
    np.testing.assert_array_equal(r.tau_friction, 0.0)
    # the 6-D motion is the task motion's (Eq. 5), whatever the coordinates
    x6, x6_d, x6_dd = task_motion_6d(mech, sub)
    for got, want in ((r.x6, x6), (r.x6_d, x6_d), (r.x6_dd, x6_dd)):
        assert_rel(got, want, 1e-12, "x6")
    # every method gives its own crank motion; they agree with the closed-form kinematics
    motion = kinematics.ee_motion(mech, x6, x6_d, x6_dd, counterpart=True)
    ck = kinematics.chain_kinematics(mech, motion)
    for got, want in ((r.theta, ck.theta), (r.theta_d, ck.theta_d), (r.theta_dd, ck.theta_dd)):
        assert_rel(got, want, 1e-8, "crank motion")
    # the one-off call is the same function
    again = entry.solve(mech, x, xd, xdd, sub.bite_force, counterpart=counterpart)
    np.testing.assert_array_equal(again.tau, r.tau)
    # with friction and with a distribution: same type and shapes
    f = METHODS[name].solve(mf, x, xd, xdd, sub.bite_force, counterpart=counterpart)
    _shapes(f, sub.n_samples, counterpart)
    assert np.any(f.tau_friction != 0.0)
    if not counterpart:
        d = entry.solve(mech, x, xd, xdd, sub.bite_force, distribution="min-max")
        _shapes(d, sub.n_samples, False)
        assert d.infeasible.shape == (sub.n_samples,) and d.z.shape == (sub.n_samples, 2)


def _with_bad_pose(traj, n):
    q = traj.q.copy()
    q[n, 0] = 0.05  # no crank reaches: the first workspace check that fails
    return rp.Trajectory(t=traj.t, q=q, qd=traj.qd, qdd=traj.qdd, bite_force=traj.bite_force)


@pytest.mark.parametrize("name", list(METHODS))
def test_an_error_in_a_later_chunk_names_the_global_sample_and_its_time(mech, traj, name):
    sub = traj.slice(0, 300)
    bad = _with_bad_pose(sub, 250)
    with pytest.raises(
        rp.WorkspaceError, match=r"^sample 250 \(t = 0\.25 s\): chain \w+: no real crank solution"
    ) as e:
        rp.inverse_dynamics(mech, bad, name, chunk_size=100)  # the third chunk, its sample 50
    assert e.value.sample == 250
    # a result beyond the sanity bound keeps its subclass through the shift
    qdd = sub.qdd.copy()
    qdd[170] = [1e5, 1e5, 1e6, 1e6]  # m/s^2, rad/s^2
    loud = rp.Trajectory(
        t=sub.t, q=sub.q, qd=sub.qd, qdd=qdd, bite_force=sub.bite_force, check_units=False
    )
    with pytest.raises(
        rp.ImplausibleResultError, match=r"^sample 170 \(t = 0\.17 s\): \|tau\| = "
    ) as e:
        rp.inverse_dynamics(mech, loud, name, chunk_size=100)
    assert e.value.sample == 170


def test_the_chunk_solvers_number_samples_from_zero(mech, traj):
    sub = _with_bad_pose(traj.slice(200, 300), 50)
    for name, entry in METHODS.items():
        with pytest.raises(rp.WorkspaceError, match=r"^sample 50: chain ") as e:
            entry.solve(mech, sub.q, sub.qd, sub.qdd, sub.bite_force)
        assert e.value.sample == 50, name


@pytest.mark.parametrize("name", list(METHODS))
def test_infeasible_distribution_samples_are_global(mech, bite, name):
    opts = {"torque_limit": 0.05}
    with pytest.raises(rp.DistributionError) as whole:
        rp.inverse_dynamics(mech, bite, name, distribution="bounded", distribution_options=opts)
    samples = whole.value.samples
    first = samples[0]
    assert len(samples) > 10 and first >= 1
    assert str(whole.value).startswith(
        f"bounded: infeasible at samples {first} (t = {bite.t[first]:.4g} s), "
    )
    assert str(whole.value).endswith(
        " ... (fallback=True / --fallback keeps the minimum-norm torques there and flags the "
        "samples)"
    )
    # in chunks of ``first`` samples the second chunk raises (its sample 0), globally numbered
    with pytest.raises(rp.DistributionError) as chunked:
        kw = {"distribution": "bounded", "distribution_options": opts, "chunk_size": first}
        rp.inverse_dynamics(mech, bite, name, **kw)
    assert chunked.value.samples == tuple(i for i in samples if i // first == 1)
    assert str(chunked.value).startswith(
        f"bounded: infeasible at samples {first} (t = {bite.t[first]:.4g} s)"
    )


def test_near_singular_warning_lists_global_samples(mech, traj, monkeypatch):
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", 45.0)  # below the cond(J_theta1) ~ 51
    sub = traj.slice(0, 1000)

    def listed(chunk_size):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            rp.inverse_dynamics(mech, sub, allow_near_singular=True, chunk_size=chunk_size)
        return [str(w.message) for w in caught if w.category is rp.NearSingularWarning]

    def samples(message):
        count = int(message.split(" at ")[1].split(" samples")[0])
        listed = message.split("samples: ")[1].removesuffix(" ...").split(", ")
        return count, [int(i) for i in listed]

    (whole,) = listed(1000)
    count, first = samples(whole)
    parts = [samples(m) for m in listed(300)]
    assert len(parts) >= 2 and sum(c for c, _ in parts) == count
    assert parts[0][1][0] == first[0]
    starts = [idx[0] for _, idx in parts]
    assert starts == sorted(starts) and starts[-1] >= 300  # later chunks: global indices
    for _, idx in parts:  # each message lists the samples of one chunk
        assert idx == sorted(idx) and idx[-1] - idx[0] < 300


@pytest.mark.parametrize("strategy", list(CASES))
def test_the_three_methods_agree_on_distributed_results(mech, bite, distributed, strategy):
    d = distributed["denoc", strategy]
    assert np.any(d.extras["z"] != 0.0)  # the strategy does move the torques
    for name in ("lagrange", "pinocchio"):
        s = distributed[name, strategy]
        assert_rel(s.tau, d.tau, 1e-11, f"{name} tau")
        assert_rel(s.hkp_force, d.hkp_force, 1e-11, f"{name} HKP")
        np.testing.assert_array_equal(s.extras["infeasible"], d.extras["infeasible"])
    # loop forces: the Pinocchio constraint forces against DeNOC's chain equations
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, bite.q, bite.qd, bite.qdd))
    loops = distributed["pinocchio", strategy].loop_forces
    assert_rel(loops, denoc.loop_forces(mech, ck, d.tau), 1e-11, "loop forces")


@pytest.mark.parametrize("strategy", list(CASES))
def test_lagrange_distributions_close_its_own_equations(mech, bite, distributed, strategy):
    """``M6 x6_dd + c6 - Q6 = J6^T tau + A6^T W_hkp lambda`` with the distributed forces."""
    s = distributed["lagrange", strategy]
    motion = kinematics.ee_motion(mech, bite.q, bite.qd, bite.qdd)
    six = lagrange.hkp_equations(mech, motion, bite.bite_force)
    residual = (
        six.R6
        - np.einsum("nki,nk->ni", six.J6, s.tau)
        - np.einsum("nij,nj->ni", six.G, s.hkp_force)
    )
    assert np.max(np.abs(residual)) <= 1e-12 * np.max(np.abs(six.R6))


@pytest.mark.parametrize("strategy", ["weighted", "min-max", "bounded"])
def test_pinocchio_distributions_are_its_constraint_dynamics(mech, bite, distributed, strategy):
    """Forward dynamics with the distributed torques: the asked motion and the same forces."""
    s = distributed["pinocchio", strategy]
    pm = PinocchioRAPM.from_mechanism(mech)
    seeds = pm.seed_configuration(bite.q)
    for n in range(0, bite.n_samples, 6):
        st = pm.rapm.complete_state(seeds[n], bite.qd[n], bite.qdd[n])
        a, lam = pm.forward_dynamics(st.q, st.v, s.tau[n], bite.bite_force[n])
        assert np.max(np.abs(a - st.a)) <= 1e-9 * np.max(np.abs(st.a))
        rows = pm.rapm.n_rigid_rows
        assert_rel(-lam[:rows].reshape(6, 3), s.loop_forces[n], 1e-9, "loop forces")
        assert_rel(lam[rows:], s.hkp_force[n], 1e-9, "HKP forces")


def test_distributions_use_no_denoc_formula_outside_denoc(mech, bite, monkeypatch):
    """Lagrange and Pinocchio re-solve the forces with their own models."""
    opts = CASES["bounded"]
    ref = {
        m: rp.inverse_dynamics(mech, bite, m, distribution="bounded", distribution_options=opts)
        for m in ("denoc", "lagrange", "pinocchio")
    }

    def refuse(*args, **kwargs):
        raise AssertionError("a DeNOC formula was called")

    for where in (denoc, denoc.method):  # the package's names and the ones its solve calls
        monkeypatch.setattr(where, "hkp_sensitivity", refuse)
        monkeypatch.setattr(where, "loop_forces", refuse)
    want = ref.pop("denoc")  # computed before the DeNOC formulas were refused
    for m in ref:
        for solver in ("exact", "library"):
            kw = {"distribution": "bounded", "distribution_options": {**opts, "solver": solver}}
            s = rp.inverse_dynamics(mech, bite, m, **kw)
            assert_rel(s.tau, want.tau, 1e-9, f"{m} {solver}")
            assert_rel(s.hkp_force, want.hkp_force, 1e-9, f"{m} {solver}")
    with pytest.raises(AssertionError, match="a DeNOC formula was called"):
        rp.inverse_dynamics(mech, bite, "denoc", distribution="bounded", distribution_options=opts)


def test_the_chunk_solvers_share_one_signature(mech):
    """Same parameters, kinds and defaults for every method (``rapm_pin.methods``)."""
    signatures = {name: inspect.signature(entry.prepare(mech)) for name, entry in METHODS.items()}
    first = signatures["denoc"]
    assert list(first.parameters)[:4] == ["x", "xd", "xdd", "bite_force"]
    assert {"counterpart", "check", "allow_near_singular", "distribution", "solver"} <= set(
        first.parameters
    )
    for name, sig in signatures.items():
        assert [(p.name, p.kind, p.default) for p in sig.parameters.values()] == [
            (p.name, p.kind, p.default) for p in first.parameters.values()
        ], name
