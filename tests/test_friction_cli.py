"""Friction in the command-line reports (issue 16): solve, compare, simulate.

With friction the JSON summaries carry the friction work and the runs plot the HKP tangential
forces; without friction the files are as before (``tests/test_outputs.py`` compares them).
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import rapm_pin as rp
from rapm_pin import friction_work, simulation
from rapm_pin.mechanism import reference_mechanism_path

RAPM = str(Path(sys.executable).parent / "rapm")


def _friction_file(tmp_path: Path) -> Path:
    """The reference mechanism with the issue's friction keys (mu 0.1, motor friction)."""
    text = reference_mechanism_path().read_text()
    text = text.replace("[hkp]\n", "[hkp]\nfriction = 0.1\nfriction_velocity = 1e-3\n", 1)
    motor = "viscous_friction = 1e-4\ncoulomb_friction = 2e-3\ncoulomb_velocity = 0.05\n"
    text = text.replace("[[chain]]\n", "[[chain]]\n" + motor)
    path = tmp_path / "friction.toml"
    path.write_text(text)
    return path


def _run(*args):
    r = subprocess.run([RAPM, *map(str, args)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def mf_file(tmp_path_factory):
    return _friction_file(tmp_path_factory.mktemp("mech"))


def _close(summary: dict, work: friction_work.FrictionWork):
    assert summary["hkp_work_J"]["left"] == pytest.approx(work.hkp_work[0], rel=1e-9)
    assert summary["hkp_work_J"]["right"] == pytest.approx(work.hkp_work[1], rel=1e-9)
    assert summary["motor_work_J"] == pytest.approx(work.motor_work, rel=1e-9)
    assert summary["total_J"] == pytest.approx(work.total, rel=1e-9)


def test_rapm_solve_reports_the_friction_work(tmp_path, mf_file):
    out = tmp_path / "solve"
    r = _run("solve", "--mechanism", mf_file, "--out", out, "--format", "npz")
    s = json.loads((out / "summary.json").read_text())
    mech = rp.load_mechanism(mf_file)
    traj = rp.reference_trajectory()
    work = friction_work.friction_work(mech, traj, rp.inverse_dynamics(mech, traj))
    _close(s["friction_work"], work)
    assert s["friction_work"]["hkp_work_J"]["left"] > 0 and s["friction_work"]["motor_work_J"] > 0
    assert (out / "hkp_tangential_forces.png").stat().st_size > 1000
    assert "friction work: HKP left" in r.stdout
    # the frictionless run has neither
    bare = tmp_path / "bare"
    r0 = _run("solve", "--out", bare, "--format", "npz")
    assert "friction_work" not in json.loads((bare / "summary.json").read_text())
    assert not (bare / "hkp_tangential_forces.png").exists()
    assert "friction" not in r0.stdout


def test_rapm_compare_gains_a_friction_column(tmp_path, mf_file):
    out = tmp_path / "compare"
    r = _run("compare", "--mechanism", mf_file, "--out", out)
    s = json.loads((out / "table1.json").read_text())["friction"]
    mech = rp.load_mechanism(mf_file)
    traj = rp.reference_trajectory()
    bare = friction_work.frictionless(mech)
    assert not bare.has_friction
    for kind, cp in (("RAPM", False), ("6RSS", True)):
        F = rp.inverse_dynamics(mech, traj, counterpart=cp).F
        F0 = rp.inverse_dynamics(bare, traj, counterpart=cp).F
        assert s["F_with_friction"][kind] == pytest.approx(F, rel=1e-12)
        assert s["F_without_friction"][kind] == pytest.approx(F0, rel=1e-12)
        assert F != F0
    assert s["F_ratio_without_friction"] == pytest.approx(
        s["F_without_friction"]["6RSS"] / s["F_without_friction"]["RAPM"]
    )
    assert s["friction_work"]["6RSS"]["hkp_work_J"] == {"left": 0.0, "right": 0.0}
    assert "F (N*m), without friction" in r.stdout
    r0 = _run("compare", "--out", tmp_path / "bare")
    assert "friction" not in json.loads((tmp_path / "bare" / "table1.json").read_text())
    assert "friction" not in r0.stdout


def test_rapm_simulate_reports_the_friction_work(tmp_path, mf_file):
    out = tmp_path / "sim"
    r = _run(
        "simulate",
        "--mechanism",
        mf_file,
        "--controller",
        "computed-torque",
        "--duration",
        "0.1",
        "--out",
        out,
    )
    s = json.loads((out / "simulation.json").read_text())
    assert s["plant"] == "lean"  # the default plant, with friction too (issue 25)
    w = s["friction_work"]["computed-torque"]
    # the same run in the library (17-bit encoders, the CLI's default): its friction record
    mech = rp.load_mechanism(mf_file)
    traj = rp.reference_trajectory().slice(0, 101)
    res = simulation.run_chew(
        mech,
        traj,
        controllers=("computed-torque",),
        plant="lean",
        encoders=simulation.Encoders(bits=17, sigma=0.0, seed=0),
    )
    work = friction_work.integrate_record(traj.t, res["computed-torque"].friction)
    _close(w, work)
    assert w["hkp_work_J"]["left"] > 0 and w["motor_work_J"] > 0
    assert (out / "hkp_tangential_forces.png").stat().st_size > 1000
    assert "computed-torque: friction work" in r.stdout
    # the Pinocchio plant, the independent check, dissipates the same work
    _run(
        "simulate", "--mechanism", mf_file, "--controller", "computed-torque", "--duration",
        "0.1", "--plant", "pinocchio", "--out", tmp_path / "pin",
    )  # fmt: skip
    s_pin = json.loads((tmp_path / "pin" / "simulation.json").read_text())
    assert s_pin["plant"] == "pinocchio"
    w_pin = s_pin["friction_work"]["computed-torque"]
    assert w_pin["motor_work_J"] == pytest.approx(w["motor_work_J"], rel=1e-9)
    for side in ("left", "right"):
        assert w_pin["hkp_work_J"][side] == pytest.approx(w["hkp_work_J"][side], rel=1e-9)
