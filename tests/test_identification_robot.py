"""Identification of a robot whose data the package did not generate, and wrong data refused.

The robot (``identification_robot``): asymmetric chains, full inertia tensors, a 10 s
multi-sine (not ``rapm excite``), 17-bit angles without rates, 1 % torque noise, its torques
by the Pinocchio method. Judged on a held-out motion by the projected torques per task
coordinate and their velocity/acceleration part. The wrong files a user plausibly passes
(no bite force, negated torques, noise, deg/s rates, swapped columns, an upward bite force)
exit 2 naming the likely cause, and write no model.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from identification_robot import (
    asymmetric_robot,
    multisine_motion,
    projected_errors,
    projected_truth,
    robot_measurements,
    robot_torques,
)

import rapm_pin as rp
from rapm_pin.identification import mechanism_parameters
from rapm_pin.identification.run import identify_files
from rapm_pin.io import write_csv
from rapm_pin.outputs import joints_table

RAPM = str(Path(sys.executable).parent / "rapm")


def _write(folder, names, t, theta, tau, bite=None, rates=None):
    folder.mkdir(parents=True, exist_ok=True)
    if rates is None:
        write_csv(folder / "joints.csv", ["t", *[f"theta_{n}" for n in names]], [t, theta])
    else:
        write_csv(folder / "joints.csv", *joints_table(names, t, theta, *rates))
    write_csv(folder / "torques.csv", ["t", *names], [t, tau])
    if bite is not None:
        write_csv(folder / "bite.csv", ["t", "Fx", "Fy", "Fz"], [t, bite])
    return folder


@pytest.fixture(scope="module")
def robot(mech):
    return asymmetric_robot(mech)


@pytest.fixture(scope="module")
def held_out(robot):
    traj = multisine_motion(3.0, 400.0, seed=9)
    return traj, projected_truth(*robot, traj)


def _identified_pi(out):
    ident = rp.load_mechanism(out / "identified.toml")
    return mechanism_parameters(ident, ident.viscous_friction, ident.coulomb_friction)


def _identify(mech, data, out, held_out):
    """Identify from ``data``'s files; the report and the held-out errors of the model."""
    report = identify_files(
        mech.source, data / "joints.csv", data / "torques.csv", out, bite=data / "bite.csv"
    )
    return report, projected_errors(mech, _identified_pi(out), held_out[1], held_out[0])


def test_noisy_robot_every_coordinate_within_five_percent(mech, robot, held_out, tmp_path):
    """Quantised angles, 1 % noise: every coordinate and its dynamic part within 5 %."""
    traj = multisine_motion(10.0, 1000.0, seed=3)
    theta, tau, _ = robot_measurements(*robot, traj)
    data = _write(tmp_path / "d", mech.chain_names, traj.t, theta, tau, traj.bite_force)
    report, err = _identify(mech, data, tmp_path / "out", held_out)
    nominal = projected_errors(mech, mechanism_parameters(mech), held_out[1], held_out[0])
    assert err["total"].max() < 0.05, err
    assert err["dynamic"].max() < 0.05, err
    assert np.all(err["total"] < nominal["total"]) and np.all(err["dynamic"] < nominal["dynamic"])
    assert report["warnings"] == []
    assert report["credibility"]["residual_over_noise"] < 1.5  # the residual is the noise
    sources = {row["source"] for row in report["base_parameters"]}
    assert sources <= {"data", "prior"} and "data" in sources
    by = report["fit_errors"]
    for c in ("X", "Y", "alpha", "beta"):  # never worse than the nominal on the data
        assert by["consistent"]["by_coordinate"][c] < by["nominal"]["by_coordinate"][c]


def test_exact_robot_within_1e_3(mech, robot, held_out, tmp_path):
    """Exact angles, rates and torques: the held-out projected torques within 1e-3."""
    traj = multisine_motion(4.0, 500.0, seed=4)
    tau, sol = robot_torques(*robot, traj)
    data = _write(
        tmp_path / "d",
        mech.chain_names,
        traj.t,
        sol.theta,
        tau,
        traj.bite_force,
        rates=(sol.theta_d, sol.theta_dd),
    )
    _, err = _identify(mech, data, tmp_path / "out", held_out)
    assert err["total"].max() < 1e-3, err
    assert err["dynamic"].max() < 1e-3, err


# ---------------------------------------------------------------------------------------
# wrong data: exit 2, the likely cause, no model
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def chew(mech, tmp_path_factory):
    """The reference chew measured on the nominal robot (rates given), 1 % torque noise."""
    traj = rp.reference_trajectory(3.0, 500.0)
    sol = rp.inverse_dynamics(mech, traj)
    rng = np.random.default_rng(0)
    tau = sol.tau + rng.normal(size=sol.tau.shape) * 0.01 * np.abs(sol.tau).max(0)
    return tmp_path_factory.mktemp("chew"), traj, sol, tau


def _run(folder, *extra, bite=True):
    args = [RAPM, "identify", "--joints", "joints.csv", "--torques", "torques.csv"]
    args += ["--bite", "bite.csv"] if bite else []
    args += [*extra, "--out", "out", "-q"]
    return subprocess.run(args, capture_output=True, text=True, cwd=folder, timeout=600)


def _case(chew, name, tau=None, rates=None, bite=None):
    root, traj, sol, noisy = chew
    folder = _write(
        root / name,
        sol.chain_names,
        traj.t,
        sol.theta,
        noisy if tau is None else tau,
        traj.bite_force if bite is None else bite,
        rates=(sol.theta_d, sol.theta_dd) if rates is None else rates,
    )
    return folder


def _refused(r, folder, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr)
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line, line
    for needle in needles:
        assert needle in line, line
    assert not (folder / "out" / "identified.toml").exists()


def test_good_chew_is_accepted(chew):
    """Accepted; validated on the chew's files without its bite file: the hint names it.

    (The issue: 82.74 % for the identified, consistent and nominal models alike, no hint.)
    """
    folder = _case(chew, "good")
    r = _run(folder, "--validate", "joints.csv", "torques.csv")
    assert r.returncode == 0, r.stderr
    assert (folder / "out" / "identified.toml").exists()
    validation = json.loads((folder / "out" / "identification.json").read_text())["validation"]
    worst = [
        max(validation["errors"][m]["by_coordinate"].values()) for m in ("identified", "nominal")
    ]
    assert min(worst) > 0.5  # every model misses alike
    assert (
        "a bite force was present but not given? (the third --validate path" in validation["hint"]
    )
    assert r.stderr.strip() == f"rapm identify: warning: validation: {validation['hint']}"


def test_no_bite_force(chew):
    folder = _case(chew, "nobite")
    _refused(
        _run(folder, bite=False), folder, "not credible", "a bite force was present but not given?"
    )


def test_negated_torques(chew):
    folder = _case(chew, "negated", tau=-chew[3])
    _refused(_run(folder), folder, "not credible", "torques look negated")


def test_pure_noise_torques(chew):
    noise = np.random.default_rng(3).normal(size=chew[3].shape) * np.abs(chew[3]).std()
    folder = _case(chew, "noise", tau=noise)
    _refused(_run(folder), folder, "not credible", "look like noise")


def test_rates_in_degrees(chew):
    sol = chew[2]
    folder = _case(chew, "deg", rates=(np.degrees(sol.theta_d), sol.theta_dd))
    _refused(
        _run(folder),
        folder,
        "column 'theta_d_temporalis_L': rates do not match the positions 'theta_temporalis_L'",
        "degrees per second?",
    )


def test_rates_and_accelerations_swapped(chew):
    sol = chew[2]
    folder = _case(chew, "swapped", rates=(sol.theta_dd, sol.theta_d))
    _refused(_run(folder), folder, "look swapped")


def test_bite_force_pointing_up(chew):
    folder = _case(chew, "up", bite=-chew[1].bite_force)
    _refused(_run(folder), folder, "bite force points up")


def test_force_fit_writes_with_warnings(chew):
    folder = _case(chew, "forced", tau=-chew[3])
    r = _run(folder, "--force-fit")
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr and "torques look negated" in r.stderr
    report = json.loads((folder / "out" / "identification.json").read_text())
    assert any("likely cause: torques look negated" in w for w in report["warnings"])
    assert (folder / "out" / "identified.toml").exists()
