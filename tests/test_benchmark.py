import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import rapm_pin as rp
from rapm_pin import benchmark
from rapm_pin.online import OnlineInverseDynamics

RAPM = str(Path(sys.executable).parent / "rapm")


def test_benchmark_smoke_json(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run(
        [sys.executable, "scripts/benchmark.py", "--smoke", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=Path(__file__).parents[1],
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads(out.read_text())
    assert rep["smoke"] is True and rep["rnea_unit_s"] > 0
    lo, hi = rep["rnea_unit_range_s"]
    assert 0 < lo <= rep["rnea_unit_s"] <= hi
    keys = {f"{m}/{k}" for m in ("denoc", "pinocchio", "lagrange") for k in ("RAPM", "6RSS")}
    keys |= {
        "online/RAPM",
        "online_solve/RAPM",
        "forward_kinematics_warm/RAPM",
        "forward_kinematics_batch/RAPM",
        "simulate/RAPM",
        "simulate_pinocchio_plant/RAPM",
        "simulate_friction/RAPM",
        "simulate_friction_pinocchio_plant/RAPM",
        "pinocchio_friction/RAPM",
        "pinocchio_compressive-hkp/RAPM",
    }
    keys |= {f"distribution_{d}/RAPM" for d in ("min-max", "bounded", "compressive-hkp")}
    assert keys <= set(rep["results"])
    for key in ("online/RAPM", "forward_kinematics_warm/RAPM"):
        row = rep["results"][key]
        assert row["calls"] >= 1000 and row["p99_seconds"] >= row["seconds"]
        assert len(row["blocks"]) == 10
    assert (
        rep["jit"]["cold_s"] is None
        and rep["jit"]["cached_s"] > 0
        and rep["jit"]["warmup_in_process_s"] > 0
    )
    for kind in ("RAPM", "6RSS"):
        per_sample = rep["results"][f"denoc/{kind}"]["seconds"] / rep["trajectory_samples"]
        assert np.isclose(
            rep["speedup_over_paper"][kind], rep["paper_matlab_s"][kind] / 5001 / per_sample
        )
    for key, row in rep["results"].items():
        assert row["seconds"] > 0 and row["us_per_sample"] > 0
        if "repetitions" in row:  # each repetition in the unit measured around it
            reps = row["repetitions"]
            assert np.isclose(
                row["rnea_units_per_sample"],
                np.median([r["seconds"] / r["rnea_unit_s"] for r in reps]) / row["samples"],
            )
            assert np.isclose(row["seconds"], np.median([r["seconds"] for r in reps]))
        elif "blocks" in row:  # each call in its block's unit
            assert sum(b["calls"] for b in row["blocks"]) == row["calls"]
            per_block = [b["median_s"] / b["rnea_unit_s"] for b in row["blocks"]]
            assert min(per_block) <= row["rnea_units_per_sample"] <= max(per_block)
            assert row["p99_rnea_units"] >= row["rnea_units_per_sample"]
        else:  # timed once, between two measurements of the unit
            assert np.isclose(
                row["rnea_units_per_sample"], row["seconds"] / row["samples"] / row["rnea_unit_s"]
            )
    for m in ("denoc", "pinocchio", "lagrange"):
        row = rep["results"][f"{m}/RAPM"]
        assert np.isclose(
            row["ratio_to_6RSS"], row["seconds"] / rep["results"][f"{m}/6RSS"]["seconds"]
        )
    # every target of issues 25 and 26 in the same run's rnea units
    assert set(rep["targets"]) == set(benchmark.TARGETS)
    for key, t in rep["targets"].items():
        assert t["rnea_units"] == rep["results"][key]["rnea_units_per_sample"]
        assert t["met"] == (t["rnea_units"] <= t["target_rnea_units"])
        lo, hi = t["spread_rnea_units"]
        assert lo <= t["rnea_units"] <= hi
    assert rep["memory"]["peak_MB"] > 0 and rep["memory"]["samples"] == 2001
    assert "rnea unit" in r.stdout and "denoc/RAPM" in r.stdout and "JIT compile" in r.stdout
    assert "targets of issues 25 and 26" in r.stdout


def test_rapm_bench_entry_point(tmp_path):
    r = subprocess.run(
        [RAPM, "bench", "--smoke", "--json", str(tmp_path / "b.json"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "b.json").read_text())["smoke"] is True


def test_online_call_equals_the_batch_solve(mech, traj):
    """Encoder angles in (forward kinematics, rates by least squares), torques out."""
    sol = rp.inverse_dynamics(mech, traj)
    online = OnlineInverseDynamics(mech)
    for n in range(0, 1500, 37):
        tau = online(sol.theta[n], sol.theta_d[n], sol.theta_dd[n], traj.bite_force[n]).tau
        np.testing.assert_allclose(tau, sol.tau[n], rtol=0, atol=1e-10 * np.abs(sol.tau).max())
        np.testing.assert_allclose(online.q[0], traj.q[n], atol=1e-12)


def test_chunked_solve_equals_one_pass(mech, traj):
    sub = traj.slice(0, 1500)
    a = rp.inverse_dynamics(mech, sub, chunk_size=10_000)
    b = rp.inverse_dynamics(mech, sub, chunk_size=333)
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(a.hkp_force, b.hkp_force)
