"""Writing solutions: CSV tables, NPZ archives and the JSON summary, each file atomically."""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import __version__, friction_work, plots, reports
from .errors import OutputDirError, RapmError
from .io import atomic_write, atomic_write_text, write_csv
from .mechanism import Mechanism, kind_label
from .solve import Solution
from .trajectory import QD_COLUMNS, QDD_COLUMNS, Trajectory

if TYPE_CHECKING:  # the type only: simulation imports pinocchio, which writing needs not
    from .simulation import SimulationResult

UNITS = {
    "torques.csv": "t [s]; one column per chain [N*m]",
    "joints.csv": "t [s]; theta_<chain> [rad], theta_d_<chain> [rad/s], theta_dd_<chain> [rad/s^2]",
    "hkp_forces.csv": "t [s]; left, right [N], positive when the base pushes the condyle along +n",
    "loop_forces.csv": "t [s]; <chain>_Fx,Fy,Fz [N]: force of the coupler on the mandible at M_i, "
    "in {S}",
    "task.csv": "t [s]; X, Y, Z [m]; alpha, beta, gamma [rad] (Z, gamma parasitic, Eq. 5); "
    "Fx, Fy, Fz bite force [N]; X_d..beta_d [m/s, rad/s], X_dd..beta_dd [m/s^2, rad/s^2] "
    "(reads back with --trajectory)",
}


#: Lock file of the run that owns an output directory (holds its pid); removed when it ends.
LOCK_NAME = ".rapm-run.lock"
#: Written last by every run: its files (size, SHA-256) and settings. Without it a directory
#: holds an interrupted run.
MANIFEST_NAME = "manifest.json"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    return True


def _contents(root: Path) -> list[str]:
    """Every regular file (and symlink) below ``root`` as a POSIX relative path, sorted."""
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        for name in filenames + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            out.append(Path(dirpath, name).relative_to(root).as_posix())
    return sorted(out)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(path: Path) -> dict | None:
    """The manifest of a finished run.

    Args:
        path: the run's directory.

    Returns:
        The parsed ``manifest.json``, or None when it is absent or unreadable.
    """
    try:
        data = json.loads((Path(path) / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("files"), dict):
        return None
    return data


def previous_command(path: str | Path) -> str | None:
    """The command of the finished run in ``path`` (its ``manifest.json``), or None.

    ``rapm demo`` replaces its own previous run without ``--force`` (re-running the quick start
    works), and nothing else.

    Args:
        path: an output directory.

    Returns:
        The manifest's ``command`` (``"demo"``, ``"solve"``, ...), or None without a manifest.
    """
    manifest = read_manifest(Path(path)) if Path(path).is_dir() else None
    return None if manifest is None else manifest.get("command")


class OutputRun:
    """Exclusive use of an output directory by one run.

    ``claim()`` creates the directory atomically (``mkdir``) or takes an existing one, then the
    lock file ``.rapm-run.lock`` (``O_EXCL``): of two runs into one directory exactly one gets
    it, and the writability of the directory is known before any work. A non-empty directory
    is refused unless ``force`` (then it may hold only the files that its ``manifest.json``
    lists) or ``force_all`` (any files). ``clear()`` removes those old files, manifest first, just
    before the new ones are written; ``finish(settings)`` writes ``manifest.json`` last and
    releases the lock. An exception (including Ctrl-C and SIGTERM, see ``cli``) before
    ``finish`` rolls back: the files of this run are removed, and the directory too when this
    run created it, so no directory ever looks like a complete run that is not one.

    Used as a context manager around the work: ``with OutputRun(out, force=...) as run: ...``.

    Args:
        path: the output directory.
        force: may replace a previous run's files (those its manifest lists).
        force_all: may replace any files.
        command: the command's name, recorded in the manifest.
    """

    def __init__(  # noqa: D107
        self, path: str | Path, *, force: bool = False, force_all: bool = False, command: str = ""
    ):
        self.path = Path(path)
        self.force, self.force_all, self.command = force, force_all, command
        self.created = self.cleared = self.locked = self.finished = False
        self._old: list[str] = []

    # -- claiming ---------------------------------------------------------------------------
    def claim(self) -> "OutputRun":
        """Create or take the directory and its lock; refuse what may not be overwritten.

        Returns:
            This run (claimed).

        Raises:
            OutputDirError: the path is not a directory, cannot be created or locked, another
                run holds it, or it holds files that may not be replaced.
        """
        path = self.path
        if path.exists() and not path.is_dir():
            raise OutputDirError(f"{path}: exists and is not a directory")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputDirError(
                f"{path}: cannot create the output directory ({exc.strerror or exc})"
            ) from None
        try:
            os.mkdir(path)
            self.created = True
        except FileExistsError:
            if not path.is_dir():
                raise OutputDirError(f"{path}: exists and is not a directory") from None
        except OSError as exc:
            raise OutputDirError(
                f"{path}: cannot create the output directory ({exc.strerror or exc})"
            ) from None
        self._lock()
        try:
            self._check_contents()
        except BaseException:
            self.release()
            raise
        return self

    def _lock(self) -> None:
        lock = self.path / LOCK_NAME
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            except FileExistsError:
                try:
                    pid = int(lock.read_text().split()[0])
                except (OSError, ValueError, IndexError):
                    pid = -1
                if pid > 0 and _pid_alive(pid):
                    raise OutputDirError(
                        f"{self.path}: in use by another rapm run "
                        f"(pid {pid}, lock file {LOCK_NAME})"
                    ) from None
                if not self.force_all:
                    raise OutputDirError(
                        f"{self.path}: left by an interrupted rapm run (stale {LOCK_NAME}); "
                        f"its files are "
                        f"unverified: use --force-all to replace them"
                    ) from None
                lock.unlink(missing_ok=True)
                continue
            except PermissionError:
                raise OutputDirError(
                    f"{self.path}: output directory is not writable (permission denied)"
                ) from None
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()} {self.command}\n")
            self.locked = True
            return
        raise OutputDirError(f"{self.path}: cannot take the lock file {LOCK_NAME}")

    def _check_contents(self) -> None:
        present = [f for f in _contents(self.path) if f != LOCK_NAME]
        if not present:
            return
        if not (self.force or self.force_all):
            raise OutputDirError(
                f"{self.path}: output directory is not empty "
                f"(use --force to replace a previous run)"
            )
        manifest = read_manifest(self.path)
        listed = set(manifest["files"]) if manifest else set()
        foreign = [f for f in present if f not in listed and f != MANIFEST_NAME]
        if foreign and not self.force_all:
            what = (
                "no manifest.json (an interrupted run or other files)"
                if manifest is None
                else "files that its manifest.json does not list"
            )
            raise OutputDirError(
                f"{self.path}: holds {what}, e.g. '{foreign[0]}' ({len(foreign)} file(s)); "
                f"--force replaces only the "
                f"files of a finished run: use --force-all to remove everything in it"
            )
        self._old = present

    # -- writing ----------------------------------------------------------------------------
    def clear(self) -> None:
        """Remove the previous run's files (manifest first) just before the new ones are written."""
        if self.cleared:
            return
        self.cleared = True
        old = sorted(self._old, key=lambda f: f != MANIFEST_NAME)
        for rel in old:
            (self.path / rel).unlink(missing_ok=True)
        self._remove_empty_dirs()

    def _remove_empty_dirs(self) -> None:
        for dirpath, _, _ in sorted(os.walk(self.path), key=lambda w: -len(w[0])):
            if Path(dirpath) != self.path and not os.listdir(dirpath):
                os.rmdir(dirpath)

    def finish(self, settings: dict | None = None) -> Path:
        """Write ``manifest.json`` (files, sizes, SHA-256, settings) last and release the lock.

        Args:
            settings: the run's settings, recorded in the manifest.

        Returns:
            The manifest's path.
        """
        self.clear()
        files = {}
        for rel in _contents(self.path):
            if rel in (LOCK_NAME, MANIFEST_NAME):
                continue
            p = self.path / rel
            files[rel] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        manifest = {
            "rapm_pin_version": __version__,
            "command": self.command,
            "complete": True,
            "settings": settings or {},
            "files": files,
        }
        write_json(self.path / MANIFEST_NAME, manifest)
        self.finished = True
        self.release()
        return self.path / MANIFEST_NAME

    def rollback(self) -> None:
        """Undo this run.

        Removes what it wrote (everything after ``clear``), its lock, and the directory when
        this run created it.
        """
        if self.cleared:
            for rel in _contents(self.path):
                if rel != LOCK_NAME:
                    (self.path / rel).unlink(missing_ok=True)
            self._remove_empty_dirs()
        self.release()
        if self.created:
            try:
                os.rmdir(self.path)
            except OSError:
                pass

    def release(self) -> None:
        """Remove the lock file (if this run holds it)."""
        if self.locked:
            (self.path / LOCK_NAME).unlink(missing_ok=True)
            self.locked = False

    def __enter__(self) -> "OutputRun":
        """Claim the directory."""
        return self.claim()

    def __exit__(self, exc_type, exc, tb) -> None:
        """Roll back unless ``finish`` ran."""
        if exc_type is not None or not self.finished:
            self.rollback()


def check_inputs_outside(outputs: Iterable[str | Path], inputs: Iterable[str | Path]) -> None:
    """Refuse an output directory that holds, or an output file that is, an input of the run.

    The one guard of every command that writes (issue 24): ``rapm solve --trajectory
    D/trajectory.csv --out D --force`` would otherwise delete or overwrite its own input.
    Paths are compared after resolving symbolic links; inputs that do not exist are left to
    the readers' own errors.

    Args:
        outputs: the output directories and files of the command.
        inputs: its input files.

    Raises:
        OutputDirError: naming the output and the input it holds or is.
    """
    for inp in inputs:
        if not os.path.exists(inp):
            continue
        i = Path(os.path.realpath(inp))
        for out in outputs:
            o = Path(os.path.realpath(out))
            if i == o or (o.exists() and os.path.samefile(i, o)):
                raise OutputDirError(
                    f"{out}: is the input file {inp} of this command: choose another output"
                )
            if o in i.parents:
                raise OutputDirError(
                    f"{out}: output directory holds the input file {inp} of this command, "
                    f"which the run could overwrite or delete: choose another output directory"
                )


def check_output_file(path: str | Path, force: bool) -> Path:
    """Refuse an existing ``path`` without ``force``, a directory, or an unwritable parent.

    The one rule of every command that writes a single file (``urdf -o``, ``bench --json``,
    ``animate --html``).

    Args:
        path: the file to write.
        force: may overwrite an existing file.

    Returns:
        ``path`` as a ``Path``.

    Raises:
        OutputDirError: it is a directory, exists without ``force``, or cannot be written.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputDirError(f"{path}: is a directory")
    if path.exists() and not force:
        raise OutputDirError(f"{path}: exists (use --force to overwrite)")
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise OutputDirError(f"{path}: cannot write into {existing} (permission denied)")
    return path


def joints_header(names: Iterable[str]) -> list[str]:
    """The header of ``joints.csv``.

    Args:
        names: the chain names.

    Returns:
        ``t``, then ``theta_<name>``, ``theta_d_<name>``, ``theta_dd_<name>`` per chain.
    """
    names = list(names)
    return (
        ["t"]
        + [f"theta_{n}" for n in names]
        + [f"theta_d_{n}" for n in names]
        + [f"theta_dd_{n}" for n in names]
    )


def joints_table(
    names: Iterable[str],
    t: np.ndarray,
    theta: np.ndarray,
    theta_d: np.ndarray,
    theta_dd: np.ndarray,
) -> tuple[list[str], list[np.ndarray]]:
    """``joints.csv`` as a table.

    Args:
        names: the chain names.
        t: times ``(N,)`` (s).
        theta: crank angles ``(N, 6)`` (rad).
        theta_d: crank rates ``(N, 6)`` (rad/s).
        theta_dd: crank accelerations ``(N, 6)`` (rad/s^2).

    Returns:
        ``(header, columns)`` for ``io.write_csv``.
    """
    return joints_header(names), [t, theta, theta_d, theta_dd]


def solution_table_columns(sol: Solution, traj: Trajectory, x6: np.ndarray) -> dict[str, tuple]:
    """The CSV tables of a solution.

    Args:
        sol: the solution (``N`` samples).
        traj: the trajectory it solved.
        x6: the 6-D motion ``(N, 6)`` ``[X, Y, Z, alpha, beta, gamma]`` (m, rad).

    Returns:
        File name -> ``(header, columns)``: torques, joints, HKP forces, loop forces, task.
    """
    names = list(sol.chain_names)
    t = sol.t
    files = {"torques.csv": (["t", *names], [t, sol.tau])}
    files["joints.csv"] = joints_table(names, t, sol.theta, sol.theta_d, sol.theta_dd)
    if sol.hkp_force is not None:
        files["hkp_forces.csv"] = (["t", "left", "right"], [t, sol.hkp_force])
    if sol.loop_forces is not None:
        files["loop_forces.csv"] = (
            ["t"] + [f"{n}_{c}" for n in names for c in ("Fx", "Fy", "Fz")],
            [t, sol.loop_forces.reshape(len(t), -1)],
        )
    # the task rates too, so that ``--trajectory task.csv`` reads back the same motion exactly
    files["task.csv"] = (
        ["t", "X", "Y", "Z", "alpha", "beta", "gamma", "Fx", "Fy", "Fz", *QD_COLUMNS, *QDD_COLUMNS],
        [t, x6, traj.bite_force, traj.qd, traj.qdd],
    )
    return files


def solution_arrays(sol: Solution, traj: Trajectory, x6: np.ndarray) -> dict[str, np.ndarray]:
    """The arrays of ``results.npz``.

    Args:
        sol: the solution (``N`` samples).
        traj: the trajectory it solved.
        x6: the 6-D motion ``(N, 6)`` ``[X, Y, Z, alpha, beta, gamma]`` (m, rad).

    Returns:
        Name -> array (SI units, as in ``UNITS``).
    """
    arrays = dict(
        t=sol.t,
        tau=sol.tau,
        theta=sol.theta,
        theta_d=sol.theta_d,
        theta_dd=sol.theta_dd,
        q=traj.q,
        qd=traj.qd,
        qdd=traj.qdd,
        x6=x6,
        bite_force=traj.bite_force,
        chain_names=np.array(sol.chain_names),
    )
    if sol.hkp_force is not None:
        arrays["hkp_force"] = sol.hkp_force
    if sol.loop_forces is not None:
        arrays["loop_forces"] = sol.loop_forces
    return arrays


def write_npz(
    path: Path,
    arrays: dict[str, np.ndarray],
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Write a compressed NPZ with fixed zip timestamps, so equal arrays give equal bytes.

    Args:
        path: the file (written atomically).
        arrays: name -> array (no object arrays).
        progress: ``progress(arrays_written, arrays)`` after each array, or None.
    """

    def write(p: Path):
        with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for k, (name, a) in enumerate(arrays.items()):
                if progress is not None:
                    progress(k, len(arrays))
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                a = np.asanyarray(a)
                # streamed into the archive: no in-memory copy of the array (issue 24)
                with zf.open(info, "w", force_zip64=a.nbytes > 2**31 - 2**20) as f:
                    np.lib.format.write_array(f, a, allow_pickle=False)
            if progress is not None:
                progress(len(arrays), len(arrays))

    atomic_write(path, write)


#: ``--format`` of ``rapm solve``: which of the tables (CSV), ``results.npz`` and ``results.mat``.
SOLUTION_FORMATS = ("csv", "npz", "mat", "both")
#: The 116-byte text of a MAT-file header; scipy writes the date there, which would make equal
#: results differ byte for byte.
MAT_HEADER = b"MATLAB 5.0 MAT-file, written by rapm-pin".ljust(116, b" ")


def write_mat(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` as a MATLAB v5 MAT-file (``load`` in MATLAB, ``scipy.io.loadmat``).

    The same arrays as ``results.npz``: 1-D arrays become columns ``(N, 1)``, string arrays cell
    arrays of char rows, so MATLAB's ``chain_names{i}`` is the ``i``-th chain's name. The file is
    compressed, and its header holds no date, so equal arrays give equal bytes.

    Args:
        path: the file (written atomically).
        arrays: name -> array (numbers or strings; names valid MATLAB identifiers).
    """
    from scipy.io import savemat  # scipy.io only for this format: not on every start

    content = {
        name: (a.astype(object) if a.dtype.kind == "U" else a)
        for name, a in ((k, np.asanyarray(v)) for k, v in arrays.items())
    }

    def write(p: Path):
        buf = io.BytesIO()
        savemat(buf, content, do_compression=True, oned_as="column")
        data = bytearray(buf.getvalue())
        data[: len(MAT_HEADER)] = MAT_HEADER
        p.write_bytes(bytes(data))

    atomic_write(path, write)


def summary(sol: Solution, mech: Mechanism, traj: Trajectory, settings: dict) -> dict:
    """The content of ``summary.json``.

    Args:
        sol: the solution.
        mech: the mechanism it was solved for.
        traj: the trajectory.
        settings: the command's settings.

    Returns:
        Provenance (version, mechanism hash, trajectory), settings, ``F``, peak torques and HKP
        forces, ``hkp_tension``, ``torque_limit_exceeded`` and ``fallback_samples``
        (``Solution.physical_issues``), and the friction work where the mechanism has friction.
    """
    peak = np.max(np.abs(sol.tau), axis=0)
    out = {
        "rapm_pin_version": __version__,
        "mechanism": {"file": mech.source, "sha256": mech.sha256},
        "trajectory": {
            "source": traj.source,
            "samples": int(traj.n_samples),
            "t0": float(traj.t[0]),
            "t1": float(traj.t[-1]),
        },
        "settings": settings,
        "method": sol.method,
        "kind": kind_label(sol.counterpart),
        "F": sol.F,
        "peak_abs_torque": dict(zip(sol.chain_names, map(float, peak))),
        "units": UNITS,
    }
    if sol.hkp_force is not None:
        out["peak_hkp_force"] = {
            "left": [float(sol.hkp_force[:, 0].min()), float(sol.hkp_force[:, 0].max())],
            "right": [float(sol.hkp_force[:, 1].min()), float(sol.hkp_force[:, 1].max())],
        }
    # is the answer physical? (rapm_pin.physical; samples == 0: nowhere)
    out |= sol.physical_issues()
    if mech.has_friction:  # absent without friction: frictionless files stay as they were
        work = friction_work.friction_work(mech, traj, sol)
        out["friction_work"] = friction_work.work_summary(work)
    return out


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as strict JSON, atomically.

    Args:
        path: the file.
        data: JSON-ready data.

    Raises:
        RapmError: ``data`` holds a NaN or an infinity (never written as a bare ``NaN``).
    """
    try:
        text = json.dumps(data, indent=2, sort_keys=False, allow_nan=False)
    except ValueError as exc:
        raise RapmError(f"{path}: cannot write a non-finite number as JSON ({exc})") from None
    atomic_write_text(Path(path), text + "\n")


def write_solution(
    out: Path,
    sol: Solution,
    mech: Mechanism,
    traj: Trajectory,
    x6: np.ndarray,
    settings: dict,
    fmt: str = "both",
    extra: dict | None = None,
    progress_for: Callable[..., Callable[[int, int], None]] | None = None,
) -> list[Path]:
    """Write the tables and ``summary.json`` (and ``timing.json``) of a solution.

    The tables are streamed in chunks (``io.write_csv``, ``write_npz``): the memory beyond the
    solution's arrays is a few MB whatever the length of the run.

    Args:
        out: the output directory.
        sol: the solution (``N`` samples).
        mech: the mechanism it was solved for.
        traj: the trajectory.
        x6: the 6-D motion ``(N, 6)`` (m, rad).
        settings: the command's settings.
        fmt: one of ``SOLUTION_FORMATS`` (``"both"``: CSV and NPZ).
        extra: further top-level entries of ``summary.json`` (e.g. ``method_check``).
        progress_for: ``progress_for(label, unit)`` gives the progress callback of one file
            (``cli.Progress``), or None.

    Returns:
        The files written.
    """
    written = []

    def progress(name: str, unit: str = "samples"):
        return None if progress_for is None else progress_for(f"writing {name}", unit)

    if fmt in ("csv", "both"):
        for name, (header, columns) in solution_table_columns(sol, traj, x6).items():
            write_csv(out / name, header, columns, progress(name))  # streamed in chunks
            written.append(out / name)
    if fmt in ("npz", "both"):
        arrays = solution_arrays(sol, traj, x6)
        write_npz(out / "results.npz", arrays, progress("results.npz", "arrays"))
        written.append(out / "results.npz")
    if fmt == "mat":
        write_mat(out / "results.mat", solution_arrays(sol, traj, x6))
        written.append(out / "results.mat")
    write_json(out / "summary.json", summary(sol, mech, traj, settings) | (extra or {}))
    # the only output that differs between runs: kept apart so the rest is bit-for-bit reproducible
    write_json(
        out / "timing.json",
        {"method": sol.method, "elapsed_s": sol.elapsed, "samples": int(sol.n_samples)},
    )
    written += [out / "summary.json", out / "timing.json"]
    return written


def write_solve(
    out: Path,
    label: str,
    sol: Solution,
    mech: Mechanism,
    traj: Trajectory,
    x6: np.ndarray,
    settings: dict,
    fmt: str = "both",
    checks: dict[str, Solution] | None = None,
    differences: dict[str, dict] | None = None,
    progress_for: Callable[..., Callable[[int, int], None]] | None = None,
) -> None:
    """``rapm solve``: ``write_solution`` and the plots of ``plots.plot_solution``.

    With HKP friction, also ``hkp_tangential_forces.png`` (``plots.plot_tangential``).

    Args:
        out: the output directory.
        label: the torque plot's title.
        sol: the solution.
        mech: the mechanism.
        traj: the trajectory.
        x6: the 6-D motion ``(N, 6)`` (m, rad).
        settings: the command's settings.
        fmt: one of ``SOLUTION_FORMATS``.
        checks: method -> ``Solution`` of ``--check-methods``: ``summary.json`` gets
            ``method_check`` and the plot ``method_differences.png``.
        differences: the ``method_check`` entry (``reports.differences``).
        progress_for: ``progress_for(label, unit)`` gives a progress callback
            (``cli.Progress``) for each file written and for the plots, or None.
    """
    checks = checks or {}
    extra = {"method_check": differences or {}} if checks else None
    write_solution(out, sol, mech, traj, x6, settings, fmt, extra=extra, progress_for=progress_for)
    plots.plot_solution(
        Path(out),
        mech.chain_names,
        traj.t,
        x6,
        traj.bite_force,
        {label: sol},
        sol,
        {f"{m} - {sol.method}": c for m, c in checks.items()},
        progress=None if progress_for is None else progress_for("plotting", "plots"),
        torque_limit=sol.torque_limit,
    )
    if mech.hkp.friction != 0.0 and sol.hkp_force is not None:
        T, _ = friction_work.tangential_forces(mech, traj, sol.hkp_force)
        plots.plot_tangential(Path(out) / "hkp_tangential_forces.png", traj.t, T)


# ---------------------------------------------------------------------------------------
# the file layouts of demo, compare and simulate (their reports come from rapm_pin.reports)
# ---------------------------------------------------------------------------------------
def comparison_arrays(
    traj: Trajectory, sols: reports.Solutions, methods: tuple[str, ...]
) -> dict[str, np.ndarray]:
    """The arrays of the demo's ``comparison.npz``: every torque series, the RAPM's HKP forces.

    Args:
        traj: the trajectory.
        sols: ``(method, kind)`` -> ``Solution``.
        methods: the methods to include.

    Returns:
        ``tau_<method>_<rapm|6rss>`` ``(N, 6)`` N*m, ``t`` ``(N,)`` s, ``hkp_<method>``
        ``(N, 2)`` N.
    """
    return (
        {f"tau_{m}_{k.lower()}": sols[(m, k)].tau for m in methods for k in reports.KINDS}
        | {"t": traj.t}
        | {f"hkp_{m}": sols[(m, "RAPM")].hkp_force for m in methods}
    )


def write_demo(
    out: Path,
    mech: Mechanism,
    traj: Trajectory,
    x6: np.ndarray,
    sols: reports.Solutions,
    methods: tuple[str, ...],
) -> None:
    """The demo's files: the RAPM's solution in ``out``, the 6RSS's in ``out/6rss``.

    Each with its tables, ``summary.json`` and plots; ``comparison.json``
    (``reports.demo_summary``, it holds the timings) and ``comparison.npz``.

    Args:
        out: the output directory.
        mech: the mechanism.
        traj: the trajectory.
        x6: the 6-D motion ``(N, 6)`` (m, rad).
        sols: ``(method, kind)`` -> ``Solution``.
        methods: the methods solved.
    """
    out = Path(out)
    ref = reports.REFERENCE_METHOD
    rapm, six = sols[(ref, "RAPM")], sols[(ref, "6RSS")]
    settings = dict(command="demo", trajectory="reference")
    write_solution(out, rapm, mech, traj, x6, settings)
    write_solution(out / "6rss", six, mech, traj, x6, settings)
    write_json(out / "comparison.json", reports.demo_summary(sols, methods))
    write_npz(out / "comparison.npz", comparison_arrays(traj, sols, methods))
    others = [m for m in methods if m != ref]
    plots.plot_solution(
        out,
        mech.chain_names,
        traj.t,
        x6,
        traj.bite_force,
        {"RAPM (DeNOC, minimum norm)": rapm, "6RSS counterpart (DeNOC)": six},
        rapm,
        {f"{m} - DeNOC, RAPM": sols[(m, "RAPM")] for m in others},
    )
    plots.plot_differences(
        out / "6rss" / "method_differences.png",
        traj.t,
        six.tau,
        {f"{m} - DeNOC, 6RSS": sols[(m, "6RSS")].tau for m in others},
        mech.chain_names,
    )


def write_table1(
    out: Path,
    mech: Mechanism,
    traj: Trajectory,
    sols: reports.Solutions,
    friction: dict | None = None,
) -> None:
    """``rapm compare``: ``table1.json`` (``reports.compare_summary``) and its two plots.

    Args:
        out: the output directory.
        mech: the mechanism.
        traj: the trajectory.
        sols: ``(method, kind)`` -> ``Solution``.
        friction: ``reports.friction_table`` (with friction; None leaves the file as it was).
    """
    out = Path(out)
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    plots.plot_torques(
        out / "table1_torques.png",
        traj.t,
        {"RAPM (DeNOC)": rapm.tau, "6RSS (DeNOC)": six.tau},
        mech.chain_names,
    )
    plots.plot_differences(
        out / "table1_denoc_lagrange.png",
        traj.t,
        rapm.tau,
        {"Lagrange - DeNOC, RAPM": sols[("lagrange", "RAPM")].tau},
        mech.chain_names,
    )
    write_json(out / "table1.json", reports.compare_summary(sols, friction))


def write_distributions(out: Path, traj: Trajectory, summary: dict, sols: dict) -> None:
    """``rapm compare --distributions``: ``distributions.json`` and ``distributions.png``.

    Args:
        out: the output directory.
        traj: the trajectory.
        summary: ``reports.distributions_summary``.
        sols: strategy -> ``Solution``.
    """
    out = Path(out)
    write_json(out / "distributions.json", summary)
    plots.plot_distributions(out / "distributions.png", traj.t, sols)


def simulation_table_columns(
    result: SimulationResult, names: Sequence[str]
) -> tuple[list[str], list[np.ndarray]]:
    """``simulation_<controller>.csv``: ``t``, ``q_EE`` and its reference, torques, HKP forces.

    Args:
        result: a ``simulation.SimulationResult``.
        names: the chain names.

    Returns:
        ``(header, columns)`` (units: s; m, rad; N*m; N).
    """
    header = ["t", "X", "Y", "alpha", "beta", "X_ref", "Y_ref", "alpha_ref", "beta_ref"] + [
        f"tau_{c}" for c in names
    ]
    columns = [result.t, result.x, result.x_ref, result.tau]
    if result.hkp_force is not None:
        header += ["hkp_left", "hkp_right"]
        columns.append(result.hkp_force)
    return header, columns


def write_simulation(
    out: Path, mech: Mechanism, results: dict, summary: dict, dt: float, fps: float = 25.0
) -> None:
    """``rapm simulate``: ``simulation.json``, one CSV per controller, plots, the animation.

    Args:
        out: the output directory.
        mech: the simulated robot.
        results: controller -> ``simulation.SimulationResult``.
        summary: ``reports.simulation_summary``.
        dt: the control period (s).
        fps: frames per second of ``simulation.html`` (the first controller's motion beside
            the reference).
    """
    out = Path(out)
    write_json(out / "simulation.json", summary)
    names = list(mech.chain_names)
    for k, r in results.items():
        write_csv(out / f"simulation_{k}.csv", *simulation_table_columns(r, names))
    plots.plot_tracking(out / "tracking.png", results)
    first = next(iter(results.values()))
    plots.plot_torques(
        out / "torques.png",
        first.t,
        {f"{k}: applied torques": r.tau for k, r in results.items()},
        names,
    )
    if first.hkp_force is not None:
        plots.plot_hkp(out / "hkp_forces.png", first.t, first.hkp_force)
    if first.friction is not None and mech.hkp.friction != 0.0:  # |T_k| of the simulated run
        plots.plot_tangential(out / "hkp_tangential_forces.png", first.t, first.friction[:, 3:5])
    from .viz import RapmViewer, with_overlay  # meshcat and Pinocchio: only for an animation

    step = max(1, int(round(1.0 / (fps * dt))))
    with RapmViewer(mech) as viewer:
        viewer.add_reference()
        viewer.show(first.x[0])
        viewer.animate(first.x[::step], fps=fps, repetitions=1000, q_reference=first.x_ref[::step])
        labels = [
            f"at the origin: the simulated robot ({first.controller})",
            "shifted 0.22 m along -y: the reference motion",
        ]
        page = with_overlay(viewer.static_html(), labels, first.t[::step], fps)
        atomic_write_text(out / "simulation.html", page)


def write_surfaces(out: Path, traj: Trajectory, rows: dict, sols: dict, poses: dict) -> None:
    """``rapm compare --surfaces``: ``surfaces.json`` and ``surfaces.png`` (issue 26).

    Args:
        out: the output directory.
        traj: the trajectory.
        rows: ``reports.compare_surfaces`` rows (surface -> row).
        sols: surface -> ``Solution``.
        poses: surface -> ``x6 (N, 6)``.
    """
    out = Path(out)
    write_json(out / "surfaces.json", {"surfaces": rows})
    plots.plot_surfaces(out / "surfaces.png", traj.t, sols, poses)
