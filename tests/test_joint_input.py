"""Crank angles in (``rapm solve --joints``), and every motion file the package writes reads back.

Issue 23, item 1.
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import kinematics
from rapm_pin.cli import main
from rapm_pin.errors import TrajectoryError, WorkspaceError
from rapm_pin.joint_input import trajectory_from_joints

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "examples" / "data"


def table(path):
    header = Path(path).read_text().split("\n", 1)[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "out"
    assert main(["solve", "--out", str(out), "-q", "--format", "csv"]) == 0
    return out


def test_shipped_examples_are_the_packages_reference_chew(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "make_data", ROOT / "scripts" / "make_reference_chew_data.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for p in module.main(tmp_path):
        assert p.read_bytes() == (DATA / p.name).read_bytes(), p.name


def test_solve_joints_of_the_shipped_chew_gives_the_reference_torques(tmp_path, mech, traj):
    out = tmp_path / "out"
    args = ["solve", "--out", str(out), "-q", "--format", "csv"]
    joints, bite = DATA / "reference_chew_joints.csv", DATA / "reference_chew_bite.csv"
    assert main([*args, "--joints", str(joints), "--bite", str(bite)]) == 0
    expected = rp.inverse_dynamics(mech, traj)
    _, tau = table(out / "torques.csv")
    np.testing.assert_allclose(tau[:, 1:], expected.tau, rtol=0, atol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["F"] == pytest.approx(0.0789056, abs=1e-7)
    assert summary["settings"]["trajectory"] == str(joints)
    # the task file too: the same torques
    assert main([*args, "--force", "--trajectory", str(DATA / "reference_chew.csv")]) == 0
    np.testing.assert_allclose(table(out / "torques.csv")[1][:, 1:], expected.tau, atol=1e-12)


def test_written_motion_files_read_back(tmp_path, reference_run):
    """The task.csv (--trajectory) and joints.csv (--joints, --bite task.csv) of solve read back."""
    _, tau = table(reference_run / "torques.csv")
    for i, extra in enumerate(
        (
            ["--trajectory", reference_run / "task.csv"],
            ["--joints", reference_run / "joints.csv", "--bite", reference_run / "task.csv"],
        )
    ):
        out = tmp_path / f"back{i}"
        assert main(["solve", "--out", str(out), "-q", "--format", "csv", *map(str, extra)]) == 0
        np.testing.assert_allclose(table(out / "torques.csv")[1], tau, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            table(out / "task.csv")[1], table(reference_run / "task.csv")[1], atol=1e-12
        )


def test_simulation_csv_reads_back_as_the_simulated_motion(tmp_path):
    sim = tmp_path / "sim"
    assert (
        main(["simulate", "--out", str(sim), "-q", "--duration", "0.1", "--controller", "pd"]) == 0
    )
    header, data = table(sim / "simulation_pd.csv")
    back = rp.read_trajectory_csv(sim / "simulation_pd.csv")
    cols = [header.index(c) for c in ("X", "Y", "alpha", "beta")]
    np.testing.assert_array_equal(back.q, data[:, cols])
    out = tmp_path / "solved"
    assert (
        main(["solve", "--trajectory", str(sim / "simulation_pd.csv"), "--out", str(out), "-q"])
        == 0
    )


def test_angles_only_estimates_the_rates(mech, traj):
    part = traj.slice(1000, 1400)
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, part.q, part.qd, part.qdd))
    back = trajectory_from_joints(mech, part.t, ck.theta)  # no rates: the spline
    np.testing.assert_allclose(back.q, part.q, atol=1e-13)  # forward kinematics
    inner = slice(20, -20)  # the spline's end conditions bias the first and last samples
    scale = np.abs(part.qd).max(axis=0)
    assert np.max(np.abs(back.qd[inner] - part.qd[inner]) / scale) < 1e-6
    exact = trajectory_from_joints(mech, part.t, ck.theta, ck.theta_d, ck.theta_dd)
    np.testing.assert_allclose(exact.qdd, part.qdd, atol=1e-9 * np.abs(part.qdd).max())


def test_crank_angles_in_degrees_get_a_hint(mech, traj):
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, traj.q[:50]))
    theta = np.degrees(ck.theta) + 10.0  # degrees, and off home
    with pytest.raises(WorkspaceError, match=r"^j\.csv: sample 0 \(t = 0 s\): forward kinematics .*"
                       r"they look like degrees; give radians\)$"):  # fmt: skip
        trajectory_from_joints(mech, traj.t[:50], theta, source="j.csv")


def test_joints_input_errors(tmp_path, capsys):
    semi = tmp_path / "semi.csv"
    semi.write_text("t;X;Y;alpha;beta\n0;0;0;0;0\n")
    with pytest.raises(TrajectoryError, match="looks separated by ';'"):
        rp.read_trajectory_csv(semi)
    out = str(tmp_path / "o")
    assert main(["solve", "--out", out, "--joints", "a.csv", "--trajectory", "b.csv"]) == 2
    assert "give one of --trajectory, --incisor, --joints, not --trajectory and --joints" in (
        capsys.readouterr().err
    )
    assert main(["solve", "--out", out, "--bite", "b.csv"]) == 2
    assert "--bite goes with --joints" in capsys.readouterr().err
    assert not Path(out).exists()
