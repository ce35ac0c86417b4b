"""The examples run and print what they promise; the generated visuals cover every joint."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rapm_pin.closed_loop.four_bar import four_bar
from rapm_pin.closed_loop.visuals import simple_geometry

ROOT = Path(__file__).parents[1]


def _run(script, *args):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_four_bar_example_both_cranks_share_the_torque():
    out = _run("four_bar.py", "--both")
    assert "rows 3, independent 2, mobility 1, motors 2" in out
    lines = [line for line in out.splitlines() if line.startswith("tau[")]
    assert len(lines) == 2 and lines[0].split("=")[1] == lines[1].split("=")[1]  # parallelogram
    assert "internal torques: 1" in out


@pytest.mark.parametrize(
    "script, expected",
    [
        (
            "delta.py",
            [
                "rows 18, independent 9, mobility 5, motors 2",
                "9 dependent rows",
                "tau[mot1_rod1] = +5.000000e-02",
            ],
        ),
        (
            "cassie.py",
            [
                "nq 35, nv 32; rows 12, independent 10, mobility 22, motors 10",
                "tau[left-foot       ] = +2.000000 N*m   motor command +0.040000",
                "the actuators cannot produce this motion: 22 directions",
            ],
        ),
    ],
)
def test_examples_recover_the_torques(script, expected):
    out = _run(script)
    for text in expected:
        assert text in out, out


def test_generated_visuals_cover_every_joint_and_segment():
    cm = four_bar()
    geom = simple_geometry(cm)
    names = [g.name for g in geom.geometryObjects]
    assert sum(n.startswith("joint_") for n in names) == cm.model.njoints - 1
    assert sum(n.startswith("segment_") for n in names) == 3  # two links and the loop tip
