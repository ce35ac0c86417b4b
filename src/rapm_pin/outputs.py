"""Writing solutions: CSV tables, NPZ archives and the JSON summary, each file atomically."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from . import __version__
from .errors import RapmError
from .io import atomic_write, atomic_write_text, csv_text
from .mechanism import Mechanism
from .solve import Solution
from .trajectory import Trajectory

UNITS = {
    "torques.csv": "t [s]; one column per chain [N*m]",
    "joints.csv": "t [s]; theta_<chain> [rad], theta_d_<chain> [rad/s], theta_dd_<chain> [rad/s^2]",
    "hkp_forces.csv": "t [s]; left, right [N], positive when the base pushes the condyle along +n",
    "loop_forces.csv": "t [s]; <chain>_Fx,Fy,Fz [N]: force of the coupler on the mandible at M_i, in {S}",
    "task.csv": "t [s]; X, Y, Z [m]; alpha, beta, gamma [rad] (Z, gamma parasitic, Eq. 5); Fx, Fy, Fz bite force [N]",
}


class OutputDirError(RapmError):
    """The output directory cannot be used (not empty without --force, or a file)."""


def check_output_dir(path: Path, force: bool) -> Path:
    """Refuse a file or a non-empty directory (unless ``force``); creates nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputDirError(f"{path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise OutputDirError(f"{path}: output directory is not empty (use --force to overwrite its files)")
    return path


def prepare_output_dir(path: Path, force: bool) -> Path:
    """``check_output_dir``, then create the directory."""
    path = check_output_dir(path, force)
    path.mkdir(parents=True, exist_ok=True)
    return path


def solution_tables(sol: Solution, traj: Trajectory, x6: np.ndarray) -> dict[str, str]:
    """The CSV files of a solution, name -> text."""
    names = list(sol.chain_names)
    t = sol.t
    files = {"torques.csv": csv_text(["t", *names], [t, sol.tau])}
    files["joints.csv"] = csv_text(
        ["t"] + [f"theta_{n}" for n in names] + [f"theta_d_{n}" for n in names] + [f"theta_dd_{n}" for n in names],
        [t, sol.theta, sol.theta_d, sol.theta_dd],
    )
    if sol.hkp_force is not None:
        files["hkp_forces.csv"] = csv_text(["t", "left", "right"], [t, sol.hkp_force])
    if sol.loop_forces is not None:
        files["loop_forces.csv"] = csv_text(
            ["t"] + [f"{n}_{c}" for n in names for c in ("Fx", "Fy", "Fz")], [t, sol.loop_forces.reshape(len(t), -1)]
        )
    files["task.csv"] = csv_text(["t", "X", "Y", "Z", "alpha", "beta", "gamma", "Fx", "Fy", "Fz"], [t, x6, traj.bite_force])
    return files


def solution_arrays(sol: Solution, traj: Trajectory, x6: np.ndarray) -> dict[str, np.ndarray]:
    arrays = dict(t=sol.t, tau=sol.tau, theta=sol.theta, theta_d=sol.theta_d, theta_dd=sol.theta_dd,
                  q=traj.q, qd=traj.qd, qdd=traj.qdd, x6=x6, bite_force=traj.bite_force,
                  chain_names=np.array(sol.chain_names))
    if sol.hkp_force is not None:
        arrays["hkp_force"] = sol.hkp_force
    if sol.loop_forces is not None:
        arrays["loop_forces"] = sol.loop_forces
    return arrays


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Compressed NPZ with fixed zip timestamps, so equal arrays give equal bytes."""
    import zipfile

    def write(p: Path):
        with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, a in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(a), allow_pickle=False)
                zf.writestr(info, buf.getvalue())

    atomic_write(path, write)


def summary(sol: Solution, mech: Mechanism, traj: Trajectory, settings: dict) -> dict:
    peak = np.max(np.abs(sol.tau), axis=0)
    out = {
        "rapm_pin_version": __version__,
        "mechanism": {"file": mech.source, "sha256": mech.sha256},
        "trajectory": {"source": traj.source, "samples": int(traj.n_samples), "t0": float(traj.t[0]),
                       "t1": float(traj.t[-1])},
        "settings": settings,
        "method": sol.method,
        "mechanism_type": "6RSS" if sol.counterpart else "RAPM",
        "F": sol.F,
        "peak_abs_torque": dict(zip(sol.chain_names, map(float, peak))),
        "units": UNITS,
    }
    if sol.hkp_force is not None:
        out["peak_hkp_force"] = {"left": [float(sol.hkp_force[:, 0].min()), float(sol.hkp_force[:, 0].max())],
                                 "right": [float(sol.hkp_force[:, 1].min()), float(sol.hkp_force[:, 1].max())]}
    return out


def write_json(path: Path, data: dict) -> None:
    atomic_write_text(Path(path), json.dumps(data, indent=2, sort_keys=False) + "\n")


def write_solution(out: Path, sol: Solution, mech: Mechanism, traj: Trajectory, x6: np.ndarray, settings: dict,
                   fmt: str = "both") -> list[Path]:
    """Write the tables (``fmt`` csv, npz or both) and ``summary.json`` into ``out``."""
    written = []
    if fmt in ("csv", "both"):
        for name, text in solution_tables(sol, traj, x6).items():
            atomic_write_text(out / name, text)
            written.append(out / name)
    if fmt in ("npz", "both"):
        write_npz(out / "results.npz", solution_arrays(sol, traj, x6))
        written.append(out / "results.npz")
    write_json(out / "summary.json", summary(sol, mech, traj, settings))
    # the only output that differs between runs: kept apart so the rest is bit-for-bit reproducible
    write_json(out / "timing.json", {"method": sol.method, "elapsed_s": sol.elapsed, "samples": int(sol.n_samples)})
    written += [out / "summary.json", out / "timing.json"]
    return written
