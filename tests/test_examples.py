"""Every script in ``examples/`` runs as a user would run it, and says what it should."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def numbers(pattern: str, text: str) -> list[float]:
    """The floats captured by ``pattern`` in ``text`` (fails when it does not match)."""
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not found in:\n{text}"
    return [float(g) for g in m.groups()]


def check_reference_chew(out: str) -> None:
    F_rapm, F_6rss, _ = numbers(
        r"F \(Eq. 39\): RAPM ([\d.]+) N\*m, 6RSS ([\d.]+) N\*m, ratio ([\d.]+)", out
    )
    assert 0 < F_rapm < F_6rss  # the HKPs carry part of the load (||tau_RAPM|| <= ||tau_6RSS||)
    for method in ("pinocchio", "lagrange"):
        (gap,) = numbers(rf"{method} vs denoc: largest torque difference ([\d.e+-]+)", out)
        assert gap < 1e-9


def check_custom_mechanism(out: str) -> None:
    m0, m1 = numbers(r"mandible mass: ([\d.]+) kg -> ([\d.]+) kg", out)
    assert m1 == pytest.approx(1.5 * m0)
    F0, F1 = numbers(r"reference ([\d.]+) N\*m, heavier mandible ([\d.]+) N\*m", out)
    assert F1 > F0


def check_torque_distribution(out: str) -> None:
    rows = {
        m.group(1): [float(x) for x in m.groups()[1:]]
        for m in re.finditer(r"^(\S+)\s+([\d.-]+)\s+([\d.-]+)\s+([\d.-]+)$", out, re.M)
    }
    assert set(rows) == {"min-norm", "min-max", "compressive-hkp", "bounded"}
    assert all(rows["min-norm"][0] <= r[0] + 1e-9 for r in rows.values())  # least F: min-norm
    assert all(rows["min-max"][1] <= r[1] + 1e-4 for r in rows.values())  # least peak: min-max
    assert rows["compressive-hkp"][2] >= 0.5 - 1e-3  # both condyles pressed with >= 0.5 N
    assert rows["bounded"][1] <= 0.3 + 1e-4


def check_closed_loop_simulation(out: str) -> None:
    (ct,) = numbers(r"computed torque: incisor RMS error ([\d.]+) mm", out)
    (pd,) = numbers(r"PD only: incisor RMS error ([\d.]+) mm", out)
    assert pd > 3 * ct  # the model (10 % off) still beats no model by far


def check_four_bar(out: str) -> None:
    assert "rows 3, independent 2, mobility 1, motors 2" in out
    lines = [line for line in out.splitlines() if line.startswith("tau[")]
    assert len(lines) == 2 and lines[0].split("=")[1] == lines[1].split("=")[1]  # parallelogram
    assert "internal torques: 1" in out


def check_delta(out: str) -> None:
    for text in (
        "rows 18, independent 9, mobility 5, motors 2",
        "9 dependent rows",
        "tau[mot1_rod1] = +5.000000e-02",
    ):
        assert text in out, out


def check_cassie(out: str) -> None:
    for text in (
        "nq 35, nv 32; rows 12, independent 10, mobility 22, motors 10",
        "tau[left-foot       ] = +2.000000 N*m   motor command +0.040000",
        "the actuators cannot produce this motion: 22 directions",
    ):
        assert text in out, out


def check_robotiq_gripper(out: str) -> None:
    assert "rows 7, independent 5, mobility 3, actuators ['fingers_actuator']" in out, out
    agreement = numbers(
        r"agreement with MuJoCo at load: \{'pose': '([\d.e+-]+)', 'mass': "
        r"'([\d.e+-]+)', 'bias': '([\d.e+-]+)'",
        out,
    )
    assert max(agreement) < 1e-12
    (force,) = numbers(r"actuator force to hold it ([\d.e+-]+) N", out)
    (tau,) = numbers(r"inverse dynamics of the resulting motion: tau ([\d.e+-]+) N", out)
    ctrl, mj_force, eom, loop = numbers(
        r"ctrl ([\d.]+) of 0..255 gives actuator_force ([\d.e+-]+) N .*residual "
        r"([\d.e+-]+) N\*m; loop residual ([\d.e+-]+)",
        out,
    )
    assert force == tau == mj_force and 0 < ctrl < 255 and abs(force) < 5
    assert eom < 1e-10 and loop < 1e-10
    assert "NOT HELD" not in out


def test_robotiq_gripper_says_when_mujoco_clamps_the_control(tmp_path):
    """Fully open the holding force needs a control below ctrlrange's 0: MuJoCo clamps it."""
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / "robotiq_gripper.py"), "--driver", "0.0"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "NOT HELD in MuJoCo: actuator 'fingers_actuator': ctrl -0.43" in out, out
    assert "outside ctrlrange [0, 255] (MuJoCo clamps it)" in out


CHECKS = {
    "reference_chew.py": (["--duration", "1"], check_reference_chew),
    "custom_mechanism.py": ([], check_custom_mechanism),
    "torque_distribution.py": ([], check_torque_distribution),
    "closed_loop_simulation.py": ([], check_closed_loop_simulation),
    "four_bar.py": (["--both"], check_four_bar),  # both cranks driven: the redundant variant
    "delta.py": ([], check_delta),
    "cassie.py": ([], check_cassie),
    "robotiq_gripper.py": ([], check_robotiq_gripper),
}


def test_every_example_is_checked():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CHECKS)


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_example_runs(name, tmp_path):
    args, check = CHECKS[name]
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    check(r.stdout)
