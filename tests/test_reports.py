"""Reports (``rapm_pin.reports``) and the file layouts they feed (``rapm_pin.outputs``)."""

import numpy as np
import pytest

from rapm_pin import kinematics, outputs, paper, reports
from rapm_pin.distribution import STRATEGIES
from rapm_pin.simulation import SimulationResult
from rapm_pin.solve import METHODS, Solution


def solution(tau, hkp=None, method="denoc", elapsed=1.0):
    n = len(tau)
    z = np.zeros((n, 6))
    return Solution(
        method=method,
        counterpart=hkp is None,
        t=np.arange(n) * 1e-3,
        tau=np.asarray(tau, float),
        hkp_force=None if hkp is None else np.asarray(hkp, float),
        theta=z,
        theta_d=z,
        theta_dd=z,
        elapsed=elapsed,
    )


@pytest.fixture(scope="module")
def short(traj):
    return traj.slice(600, 700)


@pytest.fixture(scope="module")
def sols(mech, short):
    return reports.solve_both(mech, short, reports.DEMO_METHODS)


def test_differences_are_the_largest_absolute_and_relative():
    tau = np.array([[1.0, -4.0, 0, 0, 0, 0], [2.0, 0, 0, 0, 0, 0]])
    other = tau + np.array([[0, 0, 0, 0, 0, 1e-3], [-2e-3, 0, 0, 0, 0, 0]])
    hkp, hkp_other = np.array([[10.0, -20.0]]), np.array([[10.5, -20.0]])
    d = reports.differences(solution(tau[:1], hkp), solution(other[:1], hkp_other))
    assert d == {"tau_abs": 1e-3, "tau_rel": 1e-3 / 4.0, "hkp_abs": 0.5, "hkp_rel": 0.5 / 20.0}
    d = reports.differences(solution(tau), solution(other))  # the 6RSS: no HKP forces
    assert d == pytest.approx({"tau_abs": 2e-3, "tau_rel": 2e-3 / 4.0}, rel=1e-15)


def test_the_paper_figures_come_from_paper_py(monkeypatch):
    assert reports.paper_line() == "(paper: 22.709 s / 2.526 s, F 0.1985 / 0.2727 N*m, ratio 1.37)"
    monkeypatch.setattr(paper, "F_RATIO", 1.5)
    assert reports.paper_line().endswith("ratio 1.5)")
    monkeypatch.setitem(paper.TIME_S, "RAPM", 30.0)
    assert reports.paper_line().startswith("(paper: 30 s / 2.526 s")


def test_table1_and_the_demo_summary(sols):
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    t1 = reports.table1(sols, reports.DEMO_METHODS)
    assert t1["noc_factors"] == paper.NOC_MATRICES == {"RAPM": 3, "6RSS": 2}
    assert t1["F"] == {"RAPM": rapm.F, "6RSS": six.F} and t1["F_ratio"] == six.F / rapm.F
    assert list(t1["time_s"]) == [
        f"{m}/{k}" for m in reports.DEMO_METHODS for k in ("RAPM", "6RSS")
    ]
    demo = reports.demo_summary(sols, reports.DEMO_METHODS)
    assert demo["paper"] == {"time_s": paper.TIME_S, "F": paper.F, "F_ratio": paper.F_RATIO}
    diffs = demo["differences_from_denoc"]
    assert list(diffs) == ["RAPM/pinocchio", "RAPM/lagrange", "6RSS/pinocchio", "6RSS/lagrange"]
    # three independent methods: the same torques and HKP forces
    assert all(d["tau_rel"] < 1e-9 for d in diffs.values())
    assert all(diffs[f"RAPM/{m}"]["hkp_abs"] < 1e-9 for m in ("pinocchio", "lagrange"))
    assert all("hkp_abs" not in diffs[f"6RSS/{m}"] for m in ("pinocchio", "lagrange"))
    assert max(reports.compare_summary(sols)["max_abs_denoc_minus_lagrange"].values()) < 1e-10


def test_report_lines(mech, short, sols):
    lines = reports.demo_lines(mech, short, sols, reports.DEMO_METHODS)
    text = "\n".join(lines)
    for part in (
        "matrices in the NOC",
        "time, lagrange (s)",
        "F_6RSS / F_RAPM",
        reports.paper_line(),
        "Largest differences from DeNOC",
        "  6RSS lagrange   tau ",
        "HKP normal forces",
    ):
        assert part in text
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    row = next(line for line in lines if line.startswith(mech.chain_names[2]))
    assert row.split()[1:] == [
        f"{np.abs(rapm.tau[:, 2]).max():.4f}",
        f"{np.abs(six.tau[:, 2]).max():.4f}",
    ]
    check = {m: reports.differences(rapm, sols[(m, "RAPM")]) for m in ("lagrange", "pinocchio")}
    out = reports.solve_lines("denoc RAPM", rapm, short.n_samples, check)
    assert out[0].startswith("denoc RAPM: 100 samples in ") and out[0].endswith(
        f"F = {rapm.F:.6g} N*m"
    )
    assert (
        out[2]
        == f"max |tau_pinocchio - tau_denoc| / max |tau| = {check['pinocchio']['tau_rel']:.3e}"
    )


def test_comparison_npz_layout(short, sols):
    arrays = outputs.comparison_arrays(short, sols, reports.DEMO_METHODS)
    assert list(arrays) == [
        "tau_denoc_rapm",
        "tau_denoc_6rss",
        "tau_pinocchio_rapm",
        "tau_pinocchio_6rss",
        "tau_lagrange_rapm",
        "tau_lagrange_6rss",
        "t",
        "hkp_denoc",
        "hkp_pinocchio",
        "hkp_lagrange",
    ]
    assert arrays["tau_lagrange_6rss"] is sols[("lagrange", "6RSS")].tau
    assert set(reports.DEMO_METHODS) == set(METHODS)


def test_distribution_comparison(mech, short):
    assert mech.torque_limits is None  # the reference file has none: two strategies are skipped
    rows, sols = reports.compare_distributions(mech, short, {})
    assert list(rows) == list(STRATEGIES)
    assert (
        rows["bounded"]
        == rows["min-hkp-load"]
        == {"skipped": "needs torque limits (--torque-limit or torque_limit in the file)"}
    )
    rows, sols = reports.compare_distributions(mech, short, {"torque_limit": [2.0] * 6})
    assert list(sols) == list(STRATEGIES) and not any("skipped" in r for r in rows.values())
    # min-norm minimises ||tau|| at every sample, so its F (Eq. 39) is the smallest;
    # min-max minimises the largest |tau_i|
    assert all(rows["min-norm"]["F"] <= r["F"] * (1 + 1e-12) for r in rows.values())
    assert all(
        rows["min-max"]["peak_abs_torque"] <= r["peak_abs_torque"] * (1 + 1e-9)
        for r in rows.values()
    )
    s = sols["compressive-hkp"]
    assert rows["compressive-hkp"]["hkp_min"] == float(s.hkp_force.min()) >= -1e-9
    summary = reports.distributions_summary({"torque_limit": np.full(6, 2.0)}, rows)
    assert summary["options"] == {"torque_limit": [2.0] * 6} and summary["strategies"] == rows
    lines = reports.distributions_lines(rows)
    assert len(lines) == 1 + len(STRATEGIES) and lines[1].startswith("min-norm")


def sim_result(name, incisor_error, hkp=True):
    n = len(incisor_error)
    x_ref = np.zeros((n, 4))
    x = x_ref + 1e-4
    inc_ref = np.zeros((n, 3))
    inc = inc_ref + np.c_[incisor_error, np.zeros((n, 2))]
    return SimulationResult(
        t=np.arange(n) * 1e-3,
        x=x,
        x_ref=x_ref,
        tau=np.zeros((n, 6)),
        hkp_force=np.ones((n, 2)) if hkp else None,
        incisor=inc,
        incisor_ref=inc_ref,
        max_constraint_residual=3e-12 if hkp else 1e-11,
        controller=name,
    )


def test_simulation_summary(mech):
    results = {
        "computed-torque": sim_result("ct", [1e-6, -1e-6]),
        "pd": sim_result("pd", [3e-5, 4e-5]),
    }
    s = reports.simulation_summary(
        mech, results, samples=2, dt=1e-3, model_error=0.1, encoder_bits=17, noise=2e-5, seed=0
    )
    assert s["tracking"]["pd"]["incisor_rms_m"] == pytest.approx(np.sqrt((9e-10 + 16e-10) / 2))
    assert s["pd_over_computed_torque_incisor_rms"] == pytest.approx(np.sqrt(12.5e-10) / 1e-6)
    assert s["max_constraint_residual_m"] == 3e-12 and s["encoders"]["bits"] == 17
    lines = reports.simulation_lines(s)
    assert lines[-2] == "PD-only / computed torque (incisor RMS): 35.4"
    assert lines[-1] == "largest constraint residual in the plant: 3.0e-12 m"
    one = reports.simulation_summary(
        mech,
        {"pd": results["pd"]},
        samples=2,
        dt=1e-3,
        model_error=0.0,
        encoder_bits=17,
        noise=0.0,
        seed=0,
    )
    assert (
        "pd_over_computed_torque_incisor_rms" not in one and len(reports.simulation_lines(one)) == 4
    )
    # the console states the errors the run used
    assert lines[0] == (
        "model error: mandible mass and inertia +0.1 (+10%, x1.1); encoders 17 bits, noise "
        "2e-05 rad (seed 0), rates by differences filtered at 40 Hz; 2 samples, period 0.001 s"
    )
    assert reports.simulation_lines(one)[0].startswith("perfect model; ")


def test_workspace_lines(mech, short):
    lines = reports.workspace_lines(mech, short)
    assert lines[0] == f"{mech.source}: valid (6 chains, sha256 {mech.sha256[:16]})"
    assert len(lines) == 6 + mech.n_chains
    theta = np.degrees(
        kinematics.inverse_kinematics(mech, short.q)
    )  # closed-form IK, independently
    for k, name in enumerate(mech.chain_names):
        row = lines[6 + k].split()
        assert row[:3] == [name, f"{theta[:, k].min():.3f}", f"{theta[:, k].max():.3f}"]


def test_solve_checked_runs_the_other_methods_and_collects_the_warnings(mech, short, monkeypatch):
    alone = reports.solve_checked(mech, short, "lagrange")
    assert alone.checks == {} and alone.differences == {} and alone.near_singular == []
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", 45.0)  # below cond(J_theta1) ~ 51
    labels = []
    checked = reports.solve_checked(
        mech,
        short,
        "lagrange",
        check_methods=True,
        progress_for=lambda label: labels.append(label),
        allow_near_singular=True,
    )
    assert labels == ["lagrange RAPM", "denoc (check)", "pinocchio (check)"]
    assert set(checked.checks) == {"denoc", "pinocchio"}
    np.testing.assert_allclose(checked.solution.tau, alone.solution.tau, rtol=0, atol=0)
    for name, diff in checked.differences.items():  # independent methods, the same torques
        assert diff == reports.differences(checked.solution, checked.checks[name])
        assert diff["tau_rel"] < 1e-9
    # one message per method at most, each listing near-singular samples of this run
    assert 1 <= len(checked.near_singular) <= 3
    assert all("samples: " in m for m in checked.near_singular)
