"""``rapm solve --format mat``: results.mat holds the NPZ's arrays, readable by scipy (MATLAB)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.io import loadmat

import rapm_pin as rp
from rapm_pin.outputs import MAT_HEADER, solution_arrays, write_mat
from rapm_pin.trajectory import trajectory_csv_text

RAPM = str(Path(sys.executable).parent / "rapm")


def _solve(csv, out, fmt):
    r = subprocess.run(
        [RAPM, "solve", "--trajectory", str(csv), "--out", str(out), "--format", fmt, "--quiet"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    return out


def test_results_mat_holds_the_npz_arrays(tmp_path, traj):
    chew_csv = tmp_path / "chew.csv"
    chew_csv.write_text(trajectory_csv_text(traj.slice(500, 700)))
    mat_dir = _solve(chew_csv, tmp_path / "mat", "mat")
    npz_dir = _solve(chew_csv, tmp_path / "npz", "npz")
    assert not (mat_dir / "results.npz").exists() and not (mat_dir / "torques.csv").exists()
    npz = np.load(npz_dir / "results.npz")
    mat = loadmat(mat_dir / "results.mat")
    assert mat["__header__"].startswith(b"MATLAB 5.0 MAT-file, written by rapm-pin")
    assert {k for k in mat if not k.startswith("__")} == set(npz.files)
    for name in npz.files:
        if name == "chain_names":
            names = [str(c.item()) for c in mat[name].ravel()]  # a cell array of char rows
            assert names == list(npz[name])
            continue
        a = mat[name]
        want = npz[name] if npz[name].ndim > 1 else npz[name][:, None]  # vectors are columns
        assert a.shape == want.shape, name
        np.testing.assert_array_equal(a, want, err_msg=name)  # the same doubles, bit for bit
    # the manifest lists it, like every other output
    manifest = json.loads((mat_dir / "manifest.json").read_text())
    assert "results.mat" in manifest["files"]


def test_equal_results_give_equal_bytes(tmp_path, mech, traj):
    short = traj.slice(0, 50)
    sol = rp.inverse_dynamics(mech, short)
    x6, _, _ = rp.solve.task_motion_6d(mech, short)
    arrays = solution_arrays(sol, short, x6)
    write_mat(tmp_path / "a.mat", arrays)
    write_mat(tmp_path / "b.mat", arrays)  # scipy would write the time into the header
    a, b = (tmp_path / "a.mat").read_bytes(), (tmp_path / "b.mat").read_bytes()
    assert a == b and a[:116] == MAT_HEADER
    np.testing.assert_array_equal(loadmat(tmp_path / "a.mat")["tau"], sol.tau)
