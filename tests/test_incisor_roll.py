"""Incisor-path input: the roll column, the minimum-norm rule's warning, unit hints (item 5)."""

import numpy as np
import pytest

from rapm_pin.cli import main
from rapm_pin.errors import IncisorRollWarning, TrajectoryError
from rapm_pin.io import csv_text
from rapm_pin.kinematics import incisor_position
from rapm_pin.trajectory import incisor_to_task


def incisor_file(path, traj, p, roll=None, scale=1.0):
    cols = ["t", "x", "y", "z"] + (["alpha"] if roll is not None else []) + ["Fx", "Fy", "Fz"]
    blocks = [traj.t, p * scale] + ([roll] if roll is not None else []) + [traj.bite_force]
    path.write_text(csv_text(cols, blocks))
    return path


@pytest.fixture(scope="module")
def part(traj):
    return traj.slice(600, 1100)


def test_roll_column_recovers_the_task_motion(mech, part):
    p = incisor_position(mech, part.q)
    back = incisor_to_task(mech, part.t, p, part.bite_force, roll=part.q[:, 2])
    np.testing.assert_allclose(back.q, part.q, rtol=0, atol=1e-12)


def test_without_roll_the_minimum_norm_rule_warns_and_differs(mech, part):
    p = incisor_position(mech, part.q)
    with pytest.warns(IncisorRollWarning, match="add an alpha column"):
        back = incisor_to_task(mech, part.t, p, part.bite_force)
    np.testing.assert_allclose(incisor_position(mech, back.q), p, atol=1e-12)  # on the path
    assert np.max(np.abs(back.q[:, 2] - part.q[:, 2])) > 1e-3  # but another roll


def test_cli_incisor_with_roll_gives_the_reference_F(tmp_path, mech, traj, capsys):
    p = incisor_position(mech, traj.q)
    with_roll = incisor_file(tmp_path / "inc_roll.csv", traj, p, traj.q[:, 2])
    without = incisor_file(tmp_path / "inc.csv", traj, p)
    assert main(["solve", "--incisor", str(with_roll), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr()
    assert "F = 0.0789056 N*m" in out.out and "alpha" not in out.err
    assert main(["solve", "--incisor", str(without), "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr()
    assert "F = 0.0806999 N*m" in out.out  # the roll became a sideways shift: said so
    assert "warning: " + str(without) + ": the incisor path fixes 3 of the 4" in out.err


def test_incisor_path_in_millimetres_gets_a_hint(tmp_path, mech, traj, capsys):
    part = traj.slice(0, 20)
    path = incisor_file(tmp_path / "mm.csv", part, incisor_position(mech, part.q), scale=1e3)
    assert main(["solve", "--incisor", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"rapm solve: error: {path}: sample 0 (t = 0 s): incisor at (68, 0, 12) m"
    )
    assert err.rstrip().endswith("positions look like millimetres; give metres, in {S}")
    with pytest.raises(TrajectoryError, match="alpha = 1.5 rad is beyond"):
        p = incisor_position(mech, part.q[:3])
        incisor_to_task(mech, part.t[:3], p, roll=np.array([0.0, 0.5, 1.5]))
