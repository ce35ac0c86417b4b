import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin.trajectory import trajectory_csv_text

RAPM = str(Path(sys.executable).parent / "rapm")
SUBCOMMANDS = (
    "demo",
    "solve",
    "compare",
    "check",
    "urdf",
    "mjcf",
    "view",
    "animate",
    "bench",
    "simulate",
    "excite",
    "identify",
)


def run(*args, cwd=None, timeout=600):
    return subprocess.run(
        [RAPM, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def read_csv(path):
    lines = Path(path).read_text().splitlines()
    return lines[0].split(","), np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture(scope="module")
def short_csv(tmp_path_factory, traj):
    p = tmp_path_factory.mktemp("in") / "chew.csv"
    p.write_text(trajectory_csv_text(traj.slice(500, 900)))
    return p


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_help_for_every_subcommand(sub):
    r = run(sub, "--help")
    assert r.returncode == 0
    assert "example:" in r.stdout and f"rapm {sub}" in r.stdout


def test_solve_end_to_end(tmp_path, short_csv, mech):
    out = tmp_path / "out"
    r = run(
        "solve",
        "--mechanism",
        rp.reference_mechanism_path(),
        "--trajectory",
        short_csv,
        "--method",
        "pinocchio",
        "--check-methods",
        "--out",
        out,
    )
    assert r.returncode == 0, r.stderr
    header, data = read_csv(out / "torques.csv")
    assert header == ["t", *mech.chain_names]
    traj = rp.read_trajectory_csv(short_csv)
    sol = rp.inverse_dynamics(mech, traj, method="pinocchio")
    np.testing.assert_array_equal(data[:, 0], traj.t)
    np.testing.assert_allclose(data[:, 1:], sol.tau, rtol=0, atol=1e-15)
    h, hkp = read_csv(out / "hkp_forces.csv")
    assert h == ["t", "left", "right"]
    np.testing.assert_allclose(hkp[:, 1:], sol.hkp_force, atol=1e-13)
    h, loops = read_csv(out / "loop_forces.csv")
    assert h[1:4] == [
        f"{mech.chain_names[0]}_Fx",
        f"{mech.chain_names[0]}_Fy",
        f"{mech.chain_names[0]}_Fz",
    ]
    np.testing.assert_allclose(loops[:, 1:].reshape(-1, 6, 3), sol.loop_forces, atol=1e-12)
    h, joints = read_csv(out / "joints.csv")
    np.testing.assert_allclose(joints[:, 1:7], sol.theta, atol=1e-15)
    npz = np.load(out / "results.npz")
    np.testing.assert_array_equal(npz["tau"], data[:, 1:])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "pinocchio" and summary["mechanism"]["sha256"] == mech.sha256
    assert summary["F"] == pytest.approx(sol.F, rel=1e-12)
    # --check-methods: the other two methods, their largest differences in summary.json
    assert sorted(summary["method_check"]) == ["denoc", "lagrange"]
    assert all(
        d["tau_rel"] < 1e-9 and d["hkp_rel"] < 1e-9 for d in summary["method_check"].values()
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] and set(manifest["files"]) == {p.name for p in out.iterdir()} - {
        "manifest.json"
    }
    for png in (
        "torques.png",
        "hkp_forces.png",
        "pose.png",
        "bite_force.png",
        "method_differences.png",
    ):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "F = " in r.stdout


def test_solve_counterpart_npz_only(tmp_path, short_csv, mech):
    out = tmp_path / "out"
    r = run(
        "solve",
        "--trajectory",
        short_csv,
        "--counterpart",
        "--format",
        "npz",
        "--out",
        out,
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    assert not (out / "torques.csv").exists() and not (out / "hkp_forces.png").exists()
    sol = rp.inverse_dynamics(mech, rp.read_trajectory_csv(short_csv), counterpart=True)
    np.testing.assert_allclose(np.load(out / "results.npz")["tau"], sol.tau, atol=1e-15)


def test_solve_incisor_path(tmp_path, mech, traj):
    from rapm_pin.kinematics import incisor_position

    sub = traj.slice(600, 800)
    p = incisor_position(mech, sub.q)
    path = tmp_path / "incisor.csv"
    path.write_text(
        "t,x,y,z,Fx,Fy,Fz\n"
        + "\n".join(
            ",".join(repr(float(v)) for v in (t, *xyz, *f))
            for t, xyz, f in zip(sub.t, p, sub.bite_force)
        )
        + "\n"
    )
    out = tmp_path / "out"
    r = run("solve", "--incisor", path, "--out", out, "--format", "csv")
    assert r.returncode == 0, r.stderr
    header, data = read_csv(out / "task.csv")
    q = data[:, [1, 2, 4, 5]]
    np.testing.assert_allclose(incisor_position(mech, q), p, atol=1e-12)


def test_non_empty_output_needs_force(tmp_path, short_csv):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run("solve", "--trajectory", short_csv, "--out", out)
    assert r.returncode == 2
    assert (
        r.stderr.strip() == f"rapm solve: error: {out}: output directory is not empty "
        "(use --force to replace a previous run)"
    )
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    # --force replaces only a finished run's files (its manifest); a foreign file needs --force-all
    r = run("solve", "--trajectory", short_csv, "--out", out, "--force", "-q")
    assert r.returncode == 2
    assert r.stderr.strip() == (
        f"rapm solve: error: {out}: holds no manifest.json (an interrupted run or other files), "
        "e.g. 'keep.txt' (1 file(s)); --force replaces only the files of a finished run: "
        "use --force-all to remove everything in it"
    )
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert (
        run("solve", "--trajectory", short_csv, "--out", out, "--force-all", "-q").returncode == 0
    )
    assert (out / "torques.csv").exists() and not (out / "keep.txt").exists()


def test_bad_mechanism_file(tmp_path, short_csv):
    bad = tmp_path / "bad.toml"
    text = rp.reference_mechanism_path().read_text().replace("mass = 0.30", "mass = -0.30", 1)
    bad.write_text(text)
    out = tmp_path / "out"
    for args in (
        ("solve", "--mechanism", bad, "--trajectory", short_csv, "--out", out),
        ("check", bad),
        ("urdf", bad, "-o", tmp_path / "x.urdf"),
    ):
        r = run(*args)
        assert r.returncode == 2
        assert (
            r.stderr.strip()
            == f"rapm {args[0]}: error: {bad}: end_effector.mass: must be positive, got -0.3"
        )
        assert "Traceback" not in r.stderr
    assert not out.exists() and not (tmp_path / "x.urdf").exists()


def test_bad_trajectory_csv(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,X,Y,alpha,beta\n0,0,0,0,0\n0.001,0,0,x,0\n")
    out = tmp_path / "out"
    r = run("solve", "--trajectory", bad, "--out", out)
    assert r.returncode == 2
    assert (
        r.stderr.strip() == f"rapm solve: error: {bad}: line 3: column 'alpha': 'x' is not a number"
    )
    assert not out.exists()


def test_workspace_error_is_one_line(tmp_path, traj):
    far = rp.Trajectory(
        t=traj.t[:10], q=traj.q[:10] + [0.05, 0, 0, 0], qd=traj.qd[:10], qdd=traj.qdd[:10]
    )
    p = tmp_path / "far.csv"
    p.write_text(trajectory_csv_text(far))
    r = run("solve", "--trajectory", p, "--out", tmp_path / "out")
    assert (
        r.returncode == 2
        and "no real crank solution" in r.stderr
        and len(r.stderr.strip().splitlines()) == 1
    )
    assert not (tmp_path / "out").exists()


def test_urdf_and_check(tmp_path, mech):
    out = tmp_path / "r.urdf"
    r = run("urdf", rp.reference_mechanism_path(), "-o", out)
    assert r.returncode == 0
    from rapm_pin.urdf import reference_urdf_path

    assert out.read_text() == reference_urdf_path().read_text()
    r = run("check", rp.reference_mechanism_path())
    assert r.returncode == 0
    assert "valid (6 chains" in r.stdout and "cond(J_EE) max" in r.stdout
    for name in mech.chain_names:
        assert name in r.stdout


def test_view_no_wait_leaves_the_server_running():
    """--no-wait: the URL stays usable after the command ends; the printed pid stops the server."""
    import os
    import re
    import signal
    import time
    import urllib.request

    r = run("view", "--no-wait", timeout=120)
    assert r.returncode == 0, r.stderr
    url = re.search(r"meshcat viewer: (http://127\.0\.0\.1:\d+/static/)", r.stdout).group(1)
    pid = int(
        re.search(r"server \(pid (\d+)\) keeps running; stop it with: kill \d+", r.stdout).group(1)
    )
    try:
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
    finally:
        os.kill(pid, signal.SIGTERM)
    for _ in range(100):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"the meshcat server (pid {pid}) still runs after SIGTERM")


def test_compare_table(tmp_path):
    out = tmp_path / "t1"
    r = run("compare", "--out", out)
    assert r.returncode == 0, r.stderr
    t1 = json.loads((out / "table1.json").read_text())
    assert t1["noc_factors"] == {"RAPM": 3, "6RSS": 2}
    assert t1["F_ratio"] == pytest.approx(t1["F"]["6RSS"] / t1["F"]["RAPM"])
    assert max(t1["max_abs_denoc_minus_lagrange"].values()) < 1e-10
    assert "F_6RSS / F_RAPM" in r.stdout
    # the paper's F beside ours, with why they differ: the paper gives no masses, geometry, chew
    assert "no masses or inertias" in r.stdout and "this package's own" in r.stdout
    assert t1["paper"]["F"] == {"RAPM": 0.1985, "6RSS": 0.2727}
    assert "masses or inertias" in t1["paper"]["provenance"]["paper_does_not_give"]
    assert (out / "table1_torques.png").exists() and (out / "table1_denoc_lagrange.png").exists()


def test_demo_end_to_end(tmp_path, mech, traj):
    out = tmp_path / "results"
    r = run("demo", "--out", out)
    assert r.returncode == 0, r.stderr
    for text in (
        "matrices in the NOC",
        "F_6RSS / F_RAPM",
        "Largest differences from DeNOC",
        "peak |torque|",
        "HKP normal forces",
    ):
        assert text in r.stdout
    header, data = read_csv(out / "torques.csv")
    assert header == ["t", *mech.chain_names]
    sol = rp.inverse_dynamics(mech, traj)
    np.testing.assert_allclose(data[:, 1:], sol.tau, atol=1e-15)
    _, six = read_csv(out / "6rss" / "torques.csv")
    np.testing.assert_allclose(
        six[:, 1:], rp.inverse_dynamics(mech, traj, counterpart=True).tau, atol=1e-15
    )
    c = json.loads((out / "comparison.json").read_text())
    assert c["noc_factors"] == {"RAPM": 3, "6RSS": 2}
    assert c["F"]["RAPM"] == pytest.approx(sol.F, rel=1e-12)
    assert all(d["tau_rel"] < 1e-9 for d in c["differences_from_denoc"].values())
    for png in (
        "torques.png",
        "method_differences.png",
        "hkp_forces.png",
        "pose.png",
        "bite_force.png",
    ):
        assert (out / png).exists()
    # the quick start re-runs: demo replaces its own previous run, nothing else
    again = run("demo", "--out", out)
    assert again.returncode == 0 and f"replacing the previous demo run in {out}/" in again.stdout
    (out / "mine.txt").write_text("keep")
    assert run("demo", "--out", out).returncode == 2  # a foreign file: needs --force-all


def test_the_parser_loads_no_heavy_dependency():
    """``rapm --help`` imports neither Pinocchio, meshcat nor matplotlib (commands load them)."""
    code = (
        "import sys, rapm_pin.cli as c; c.build_parser().format_help(); "
        "print(sorted(m for m in ('pinocchio', 'meshcat', 'matplotlib') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
