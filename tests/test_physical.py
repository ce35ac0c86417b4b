"""Answers that are computed correctly but not physical are said so (issue 23, item 2)."""

import json
import re

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import physical
from rapm_pin.cli import main


def test_hkp_tension_counts_and_first_time():
    t = np.arange(5) * 0.1
    f = np.array([[1.0, 2.0], [-0.5, 1.0], [1.0, 1.0], [0.0, -2.0], [-1e-12, 3.0]])
    assert physical.hkp_tension(t, f) == {"samples": 2, "first_t": 0.1, "min_force": -2.0}
    assert physical.hkp_tension(t, None) is None
    ok = physical.hkp_tension(t, np.abs(f))
    assert ok["samples"] == 0 and ok["first_t"] is None


def test_torque_limit_exceeded_per_chain_limits():
    t = np.arange(3.0)
    tau = np.array([[0.1, -0.2], [0.35, 0.0], [0.0, -0.45]])
    got = physical.torque_limit_exceeded(t, tau, [0.4, 0.4])
    assert got == {"samples": 1, "first_t": 2.0, "max_abs_torque": 0.45, "limit": [0.4, 0.4]}
    assert physical.torque_limit_exceeded(t, tau, [0.3, 0.5])["samples"] == 1  # 0.35 > 0.3
    assert physical.torque_limit_exceeded(t, tau, None) is None


def test_library_solution_reports_tension_of_the_reference_chew(mech, traj):
    sol = rp.inverse_dynamics(mech, traj)
    found = sol.physical_issues()
    # counted independently from the HKP forces
    assert found["hkp_tension"]["samples"] == int(np.count_nonzero((sol.hkp_force < 0).any(1)))
    assert found["hkp_tension"]["min_force"] == pytest.approx(sol.hkp_force.min())
    assert found["hkp_tension"]["min_force"] < -9.0  # the condyles would separate
    assert found["torque_limit_exceeded"] is None  # the reference file has no limit
    assert "compressive-hkp" in sol.physical_warnings()[0]
    pressed = rp.inverse_dynamics(mech, traj, distribution="compressive-hkp")
    assert pressed.physical_issues()["hkp_tension"]["samples"] == 0
    assert pressed.physical_warnings() == []
    limited = rp.inverse_dynamics(mech, traj, distribution_options={"torque_limit": 0.3})
    exceeded = limited.physical_issues()["torque_limit_exceeded"]
    assert exceeded["samples"] == int(np.count_nonzero((np.abs(limited.tau) > 0.3).any(1)))
    assert exceeded["samples"] > 0 and exceeded["max_abs_torque"] > 0.33


def test_cli_warns_and_writes_summary(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["solve", "--out", str(out), "--torque-limit", "0.3", "-q"]) == 0
    err = capsys.readouterr().err.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    hkp = np.loadtxt(out / "hkp_forces.csv", delimiter=",", skiprows=1)
    tau = np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1)
    n_tension = int(np.count_nonzero((hkp[:, 1:] < 0).any(1)))
    n_limit = int(np.count_nonzero((np.abs(tau[:, 1:]) > 0.3).any(1)))
    assert summary["hkp_tension"]["samples"] == n_tension > 0
    assert summary["hkp_tension"]["first_t"] == hkp[np.argmax((hkp[:, 1:] < 0).any(1)), 0]
    assert summary["torque_limit_exceeded"]["samples"] == n_limit > 0
    assert len(err) == 2
    assert re.fullmatch(
        rf"rapm solve: warning: HKP tension at {n_tension} of 5001 samples, first at t = "
        r"\S+ s, min normal force -9\.\d+ N: the condyle would lift off its surface; use "
        r"--distribution compressive-hkp to keep the HKPs pressed",
        err[0],
    )
    assert err[1].startswith(f"rapm solve: warning: torque limit 0.3 N*m exceeded at {n_limit} ")
    assert (out / "torque_norm.png").stat().st_size > 0


def test_cli_counts_fallback_samples(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["solve", "--out", str(out), "-q", "--distribution", "bounded", "--fallback"]
    assert main([*args, "--torque-limit", "0.2"]) == 0
    err = capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    n = len(summary["settings"]["infeasible_samples"])
    assert n > 0 and summary["fallback_samples"] == n
    assert f"warning: {n} of 5001 samples had no bounded solution" in err
    # the fallback samples keep the minimum-norm torques: beyond the limit, and said so
    assert summary["torque_limit_exceeded"]["samples"] == n
