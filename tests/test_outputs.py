"""Output directories: exclusive claim, manifest, --force rules, rollback, signals.

Issue 14, defects 4, 5 and 11, and atomic files.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rapm_pin as rp
from rapm_pin import cli
from rapm_pin.io import atomic_write_text
from rapm_pin.outputs import LOCK_NAME, MANIFEST_NAME, OutputRun, read_manifest
from rapm_pin.trajectory import trajectory_csv_text

RAPM = str(Path(sys.executable).parent / "rapm")


@pytest.fixture(scope="module")
def chew_csv(tmp_path_factory, traj):
    p = tmp_path_factory.mktemp("in") / "chew.csv"
    p.write_text(trajectory_csv_text(traj.slice(500, 700)))
    return p


# ---------------------------------------------------------------------------------------
# the OutputRun protocol
# ---------------------------------------------------------------------------------------
def test_run_writes_the_manifest_last_and_releases_the_lock(tmp_path):
    out = tmp_path / "o"
    with OutputRun(out, command="test") as run:
        assert (out / LOCK_NAME).read_text().split()[0] == str(os.getpid())
        run.clear()
        atomic_write_text(out / "a.txt", "alpha")
        atomic_write_text(out / "sub" / "b.txt", "beta")
        assert not (out / MANIFEST_NAME).exists()
        run.finish({"k": 1})
    assert sorted(os.listdir(out)) == sorted([MANIFEST_NAME, "a.txt", "sub"])
    m = read_manifest(out)
    assert m["complete"] and m["command"] == "test" and m["settings"] == {"k": 1}
    assert m["files"]["a.txt"]["bytes"] == 5 and set(m["files"]) == {"a.txt", "sub/b.txt"}


def test_force_removes_only_listed_files(tmp_path):
    out = tmp_path / "o"
    with OutputRun(out) as run:
        run.clear()
        atomic_write_text(out / "old.csv", "1")
        atomic_write_text(out / "6rss" / "old.csv", "1")
        run.finish()
    with pytest.raises(rp.OutputDirError, match="output directory is not empty"):
        OutputRun(out).claim()
    with OutputRun(out, force=True) as run:
        assert (out / "old.csv").exists()  # nothing removed before the new results are ready
        run.clear()
        assert sorted(os.listdir(out)) == [
            LOCK_NAME
        ]  # manifest, files and the emptied subdirectory
        atomic_write_text(out / "new.csv", "2")
        run.finish()
    assert sorted(os.listdir(out)) == sorted([MANIFEST_NAME, "new.csv"])
    (out / "notes.txt").write_text("mine")
    with pytest.raises(
        rp.OutputDirError, match=r"files that its manifest\.json does not list, e\.g\. 'notes\.txt'"
    ):
        OutputRun(out, force=True).claim()
    assert sorted(os.listdir(out)) == sorted(
        [MANIFEST_NAME, "new.csv", "notes.txt"]
    )  # refused: untouched, no lock


def test_failure_before_clear_keeps_the_previous_run(tmp_path):
    out = tmp_path / "o"
    with OutputRun(out) as run:
        run.clear()
        atomic_write_text(out / "r.csv", "1")
        run.finish()
    before = sorted(os.listdir(out))
    with pytest.raises(RuntimeError):
        with OutputRun(out, force=True):
            raise RuntimeError("solver failed")
    assert sorted(os.listdir(out)) == before and read_manifest(out)["complete"]


def test_live_and_stale_locks(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / LOCK_NAME).write_text(f"{os.getpid()} solve\n")
    with pytest.raises(rp.OutputDirError, match=rf"in use by another rapm run \(pid {os.getpid()}"):
        OutputRun(out, force_all=True).claim()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / LOCK_NAME).write_text(f"{dead.pid} solve\n")
    (out / "torques.csv").write_text("partial")
    with pytest.raises(
        rp.OutputDirError, match=r"left by an interrupted rapm run .* use --force-all"
    ):
        OutputRun(out, force=True).claim()
    with OutputRun(out, force_all=True) as run:
        run.clear()
        run.finish()
    assert sorted(os.listdir(out)) == [MANIFEST_NAME]


def test_atomic_write_leaves_nothing_on_an_interrupt(tmp_path):
    def interrupted(p):
        Path(p).write_text("half")
        raise cli.Terminated()

    from rapm_pin.io import atomic_write

    with pytest.raises(cli.Terminated):
        atomic_write(tmp_path / "x.csv", interrupted)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------
# 4. concurrent runs into one new directory: exactly one succeeds
# ---------------------------------------------------------------------------------------
def test_4_concurrent_runs_exactly_one_succeeds(tmp_path, chew_csv):
    out = tmp_path / "shared"
    procs = [
        subprocess.Popen(
            [RAPM, "solve", "--trajectory", str(chew_csv), "--out", str(out), "-q"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2, 2], results
    for code, err in results:
        if code == 2:
            assert (
                err.startswith(f"rapm solve: error: {out}: ") and len(err.strip().splitlines()) == 1
            )
            assert "in use by another rapm run" in err or "output directory is not empty" in err
    assert read_manifest(out)["complete"] and not (out / LOCK_NAME).exists()


# ---------------------------------------------------------------------------------------
# 5. SIGTERM / SIGINT of a real process: no temporary file, no directory that looks finished
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_5_signal_during_a_run_cleans_up(tmp_path, traj, sig, status):
    long = rp.reference_trajectory(duration=60.0)  # still running at the signal, under load too
    p = tmp_path / "long.csv"
    p.write_text(trajectory_csv_text(long))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [RAPM, "solve", "--trajectory", str(p), "--out", str(out), "--method", "lagrange"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (out / LOCK_NAME).exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, proc.stderr.read()
    time.sleep(0.3)
    proc.send_signal(sig)
    assert proc.wait(timeout=120) == status
    assert proc.stderr.read().strip().splitlines()[-1] in ("rapm: terminated", "rapm: interrupted")
    assert (
        not out.exists()
    )  # created by the run, removed with it: no lock, no .tmp, no partial table


# ---------------------------------------------------------------------------------------
# 11. the meshcat server ends with `rapm view` on SIGTERM
# ---------------------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def test_11_view_sigterm_stops_the_server(tmp_path):
    proc = subprocess.Popen(
        [RAPM, "view", "--fps", "5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    line = ""
    deadline = time.monotonic() + 120
    while "press Ctrl-C" not in line and time.monotonic() < deadline:
        line = proc.stdout.readline()
        assert line or proc.poll() is None, proc.stderr.read()
    servers = _children(proc.pid)
    assert servers, "no meshcat server child"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    deadline = time.monotonic() + 10
    while any(_alive(s) for s in servers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(s) for s in servers)


def test_summary_and_manifest_are_strict_json(tmp_path, chew_csv):
    assert (
        cli.main(["solve", "--trajectory", str(chew_csv), "--out", str(tmp_path / "o"), "-q"]) == 0
    )
    for name in ("summary.json", MANIFEST_NAME):
        json.loads(
            (tmp_path / "o" / name).read_text(),
            parse_constant=lambda c: pytest.fail(f"{name}: {c}"),
        )


def test_streamed_csv_equals_the_text_table(tmp_path):
    import numpy as np

    from rapm_pin.io import csv_text, write_csv

    rng = np.random.default_rng(3)
    cols = [np.arange(70_000) * 1e-3, rng.standard_normal((70_000, 3))]
    write_csv(tmp_path / "a.csv", ["t", "a", "b", "c"], cols)
    assert (tmp_path / "a.csv").read_text() == csv_text(["t", "a", "b", "c"], cols)
