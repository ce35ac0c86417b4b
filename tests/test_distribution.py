"""Torque distributions: dynamics kept, constraints met, optimality against a brute-force search."""

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import denoc, kinematics
from rapm_pin.distribution import DistributionError, null_space_basis


@pytest.fixture(scope="module")
def chew(traj):
    return traj.slice(560, 860)  # the first bite (the largest torques and HKP loads)


@pytest.fixture(scope="module")
def base(mech, chew):
    r = denoc.solve(mech, chew.q, chew.qd, chew.qdd, chew.bite_force)
    N2 = null_space_basis(r.chains.J_theta1)
    return r, N2, denoc.hkp_sensitivity(mech, r.chains, N2)


CASES = {
    "min-norm": {},
    "weighted": {"weights": [3.0, 3.0, 1.0, 1.0, 0.5, 0.5]},
    "min-max": {},
    "bounded": {"torque_limit": 0.31},
    "compressive-hkp": {"margin": 0.3},
    "min-hkp-load": {"torque_limit": 0.45},
}


@pytest.fixture(scope="module")
def sols(mech, chew):
    return {
        k: rp.inverse_dynamics(mech, chew, distribution=k, distribution_options=o)
        for k, o in CASES.items()
    }


def objective(strategy, tau, hkp, opts):
    if strategy == "weighted":
        return np.einsum("...i,ij,...j->...", tau, np.diag(opts["weights"]), tau)
    if strategy == "min-max":
        return np.max(np.abs(tau), axis=-1)
    if strategy == "min-hkp-load":
        return np.sum(hkp**2, axis=-1)
    return np.sum(tau**2, axis=-1)


def feasible(strategy, tau, hkp, opts, tol=1e-9):
    if strategy in ("bounded", "min-hkp-load"):
        return np.all(np.abs(tau) <= opts["torque_limit"] + tol, axis=-1)
    if strategy == "compressive-hkp":
        return np.all(hkp >= opts["margin"] - tol, axis=-1)
    return np.ones(tau.shape[:-1], dtype=bool)


@pytest.mark.parametrize("strategy", list(CASES))
def test_dynamics_and_constraints_hold(sols, base, strategy, mech, chew):
    r, N2, Lam = base
    s = sols[strategy]
    R = np.einsum("nki,nk->ni", r.chains.J_theta1, s.tau)
    assert np.max(np.abs(R - r.R)) <= 1e-9 * np.max(np.abs(r.R))
    assert np.all(feasible(strategy, s.tau, s.hkp_force, CASES[strategy]))
    # the HKP forces follow the torques: the end effector's 6-D balance closes with them
    ck = r.chains
    I, m = denoc.body_inertias(mech, ck)
    twists = denoc.noc_blocks(mech, ck).body_twists(ck.theta_d, ck.motion.t_EE)
    rates = denoc.noc_blocks(mech, ck).body_twist_rates(
        ck.theta_d, ck.theta_dd, ck.motion.t_EE, ck.motion.t_EE_dot
    )
    h_ee = denoc.inertia_wrenches(I, m, twists, rates)[:, denoc.EE]
    w_ee = denoc.working_wrenches(mech, ck, chew.bite_force)[:, denoc.EE]
    f_loop = denoc.loop_forces(mech, ck, s.tau)
    w_loop = np.concatenate([kinematics.cross(ck.r_M, f_loop).sum(1), f_loop.sum(1)], -1)
    w_hkp = np.einsum("nij,nj->ni", denoc.hkp_wrench_basis(mech, ck.motion), s.hkp_force)
    assert np.max(np.abs(h_ee - w_ee - w_loop - w_hkp)) <= 1e-9 * np.max(np.abs(w_ee))


def test_min_norm_and_identity_weights_are_the_pseudo_inverse(sols, base, mech, chew):
    r, _, _ = base
    pinv = np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(r.chains.J_theta1, 1, 2)), r.R)
    np.testing.assert_allclose(sols["min-norm"].tau, pinv, atol=1e-12 * np.abs(pinv).max())
    same = rp.inverse_dynamics(
        mech, chew, distribution="weighted", distribution_options={"weights": np.ones(6)}
    )
    np.testing.assert_allclose(same.tau, pinv, atol=1e-12 * np.abs(pinv).max())


@pytest.mark.parametrize("strategy", [k for k in CASES if k != "min-norm"])
def test_optimal_against_brute_force(sols, base, strategy):
    """On sampled instants, no feasible point of a fine grid in the null space beats the solution.

    The grid is in the 2-D null-space coordinates, centred on the solution and then refined
    around the grid's best.
    """
    r, N2, Lam = base
    s = sols[strategy]
    opts = CASES[strategy]
    z_star = np.einsum("nji,nj->ni", N2, s.tau - r.tau)
    for n in range(0, len(s.t), 37):
        best = objective(strategy, s.tau[n], s.hkp_force[n], opts)
        centre, width = z_star[n], 0.5
        for _ in range(3):
            g = np.linspace(-width, width, 201)
            Z = centre + np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
            tau = r.tau[n] + Z @ N2[n].T
            hkp = r.hkp_force[n] + Z @ Lam[n].T
            ok = feasible(strategy, tau, hkp, opts, tol=0.0)
            if not ok.any():
                break
            obj = objective(strategy, tau[ok], hkp[ok], opts)
            assert best <= obj.min() + 1e-10 * max(1.0, abs(best)), (strategy, n, best, obj.min())
            centre, width = Z[ok][np.argmin(obj)], width / 20


def test_compressive_hkp_pushes_and_reports_infeasible(mech, chew, sols):
    assert sols["min-norm"].hkp_force.min() < 0  # the minimum-norm torques pull on the condyles
    assert sols["compressive-hkp"].hkp_force.min() >= 0.3 - 1e-9
    with pytest.raises(
        DistributionError, match=r"^bounded: infeasible at samples \d+ \(t = .* s\)"
    ):
        rp.inverse_dynamics(
            mech, chew, distribution="bounded", distribution_options={"torque_limit": 0.05}
        )
    s = rp.inverse_dynamics(
        mech,
        chew,
        distribution="bounded",
        distribution_options={"torque_limit": 0.05, "fallback": True},
    )
    flagged = s.extras["infeasible"]
    assert flagged.any() and not flagged.all()
    np.testing.assert_array_equal(s.tau[flagged], sols["min-norm"].tau[flagged])
    assert np.all(np.abs(s.tau[~flagged]) <= 0.05 + 1e-9)


def test_min_hkp_load_without_active_limits_is_the_6rss(mech, chew):
    """Two redundant actuators can cancel both HKP forces: the torques become the 6RSS ones."""
    s = rp.inverse_dynamics(
        mech, chew, distribution="min-hkp-load", distribution_options={"torque_limit": 100.0}
    )
    six = rp.inverse_dynamics(mech, chew, counterpart=True)
    np.testing.assert_allclose(s.tau, six.tau, atol=1e-10 * np.abs(six.tau).max())
    assert np.max(np.abs(s.hkp_force)) < 1e-9


def test_options_are_checked(mech, chew):
    with pytest.raises(ValueError, match="bounded needs torque limits"):
        rp.inverse_dynamics(mech, chew, distribution="bounded")
    with pytest.raises(ValueError, match="unknown distribution 'fancy'"):
        rp.inverse_dynamics(mech, chew, distribution="fancy")
    with pytest.raises(ValueError, match="6RSS counterpart has no redundancy"):
        rp.inverse_dynamics(mech, chew, distribution="min-max", counterpart=True)


def test_pinocchio_method_with_a_distribution(mech, chew, sols):
    s = rp.inverse_dynamics(
        mech,
        chew,
        method="pinocchio",
        distribution="compressive-hkp",
        distribution_options=CASES["compressive-hkp"],
    )
    ref = sols["compressive-hkp"]
    np.testing.assert_allclose(s.tau, ref.tau, atol=1e-9 * np.abs(ref.tau).max())
    np.testing.assert_allclose(s.hkp_force, ref.hkp_force, atol=1e-9)
    assert s.loop_forces is not None


def test_cli_distribution(tmp_path, traj):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from rapm_pin.trajectory import trajectory_csv_text

    rapm = str(Path(sys.executable).parent / "rapm")
    p = tmp_path / "chew.csv"
    p.write_text(trajectory_csv_text(traj.slice(600, 760)))
    r = subprocess.run(
        [
            rapm,
            "solve",
            "--trajectory",
            p,
            "--distribution",
            "bounded",
            "--torque-limit",
            "0.3",
            "--out",
            tmp_path / "o",
            "-q",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    tau = np.loadtxt(tmp_path / "o" / "torques.csv", delimiter=",", skiprows=1)[:, 1:]
    assert np.abs(tau).max() <= 0.3 + 1e-9
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["settings"]["distribution"] == "bounded"
    r = subprocess.run(
        [
            rapm,
            "compare",
            "--distributions",
            "--trajectory",
            p,
            "--torque-limit",
            "0.45",
            "--out",
            tmp_path / "c",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "compressive-hkp" in r.stdout and "min-hkp-load" in r.stdout
    d = json.loads((tmp_path / "c" / "distributions.json").read_text())
    assert d["strategies"]["compressive-hkp"]["hkp_min"] >= -1e-9
    assert (tmp_path / "c" / "distributions.png").exists()
    r = subprocess.run(
        [
            rapm,
            "solve",
            "--trajectory",
            p,
            "--distribution",
            "bounded",
            "--torque-limit",
            "0.01",
            "--out",
            tmp_path / "bad",
        ],
        capture_output=True,
        text=True,
    )
    assert (
        r.returncode == 2
        and "bounded: infeasible at samples" in r.stderr
        and not (tmp_path / "bad").exists()
    )


@pytest.mark.parametrize("strategy", ["min-max", "bounded", "compressive-hkp", "min-hkp-load"])
def test_exact_solvers_equal_proxqp_and_highs_on_the_reference_chew(mech, traj, strategy):
    """The compiled enumeration (default) against the library solvers on the whole chew."""
    tau_scale = 0.9 * np.abs(rp.inverse_dynamics(mech, traj).tau).max()
    opts = {
        "min-max": {},
        "bounded": {"torque_limit": tau_scale},
        "compressive-hkp": {"margin": 0.3},
        "min-hkp-load": {"torque_limit": tau_scale},
    }[strategy]
    sub = traj if strategy != "min-max" else traj.slice(500, 1500)  # HiGHS: ~1 ms a sample
    exact = rp.inverse_dynamics(mech, sub, distribution=strategy, distribution_options=opts)
    library = rp.inverse_dynamics(
        mech, sub, distribution=strategy, distribution_options={**opts, "solver": "library"}
    )
    changed = np.abs(exact.extras["z"]).max(axis=1) > 0
    assert changed.sum() >= 10  # the constraints or the objective do move the torques
    assert np.max(np.abs(exact.tau - library.tau)) <= 1e-9 * np.abs(library.tau).max()
    assert (
        np.max(np.abs(exact.hkp_force - library.hkp_force))
        <= 1e-9 * np.abs(library.hkp_force).max()
    )
