"""``rapm excite`` and ``rapm identify`` end to end: a robot heavier than its file, identified."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import rapm_pin as rp

RAPM = str(Path(sys.executable).parent / "rapm")


def run(*args, cwd):
    return subprocess.run(
        [RAPM, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_excite_solve_identify(tmp_path):
    """Excite, measure a heavier robot, identify it from the nominal file.

    The robot's mandible is 20 % heavier than the file says; its torques come from its own
    ``rapm solve``. The identified file predicts the robot, the nominal one does not.
    """
    r = run(
        "excite",
        "--duration",
        2,
        "--harmonics",
        3,
        "--iterations",
        4,
        "--out",
        "exc",
        "-q",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "exc" / "excitation.json").read_text())
    assert report["condition_number"] < report["initial_condition_number"]
    text = rp.reference_mechanism_path().read_text()
    true_file = tmp_path / "true.toml"
    true_file.write_text(text.replace("mass = 0.30\n", "mass = 0.36\n", 1))
    assert rp.load_mechanism(true_file).end_effector.mass == 0.36
    r = run(
        "solve",
        "--mechanism",
        true_file,
        "--trajectory",
        "exc/trajectory.csv",
        "--out",
        "measured",
        "-q",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    r = run(
        "identify",
        "--joints",
        "measured/joints.csv",
        "--torques",
        "measured/torques.csv",
        "--out",
        "identified",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert "42 base parameters of 100" in r.stdout
    out = json.loads((tmp_path / "identified" / "identification.json").read_text())
    errors = out["fit_errors"]
    assert errors["identified"]["max_relative"] < 1e-8  # exact data: the true base parameters
    assert errors["nominal"]["max_relative"] > 1e-2
    identified = rp.load_mechanism(tmp_path / "identified" / "identified.toml")
    traj = rp.read_trajectory_csv(tmp_path / "exc" / "trajectory.csv")
    tau_true = rp.inverse_dynamics(rp.load_mechanism(true_file), traj).tau
    tau_identified = rp.inverse_dynamics(identified, traj).tau
    J = rp.kinematics.chain_kinematics(
        identified, rp.kinematics.ee_motion(identified, traj.q, traj.qd, traj.qdd)
    ).J_theta1
    # the same projected torques (the torques themselves differ along the null space)
    gap = np.einsum("nki,nk->ni", J, tau_identified - tau_true)
    assert np.abs(gap).max() < 1e-6 * np.abs(np.einsum("nki,nk->ni", J, tau_true)).max()


def test_identify_bad_file_is_one_line(tmp_path):
    (tmp_path / "joints.csv").write_text("t,theta_masseter_L\n0,0\n")
    (tmp_path / "torques.csv").write_text("t,masseter_L\n0,0\n")
    r = run(
        "identify",
        "--joints",
        "joints.csv",
        "--torques",
        "torques.csv",
        "--out",
        "o",
        "-q",
        cwd=tmp_path,
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("rapm identify: error: joints.csv")
    assert not (tmp_path / "o").exists()
