"""The two identification jobs, files in and files out: ``excite`` and ``identify_files``.

What ``rapm excite`` and ``rapm identify`` run: paths and numbers in, a small report (a dict,
also written as JSON) out. Every file goes through ``outputs.OutputRun`` (an exclusive output
directory, ``manifest.json`` written last, rolled back on error).

Measurement files are the layouts ``rapm solve`` writes (``outputs.UNITS``): ``joints.csv``
(``t``, ``theta_<chain>`` and optionally ``theta_d_<chain>``, ``theta_dd_<chain>``),
``torques.csv`` (``t``, one column per chain) and a bite force ``t,Fx,Fy,Fz`` (N, on the
mandible, in ``{S}``). Their sample times must agree.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from .. import kinematics
from ..errors import (
    FitRejectedError,
    IdentificationError,
    OptionError,
    TrajectoryError,
    WorkspaceError,
)
from ..io import atomic_write_text, write_csv
from ..mechanism import Mechanism, load_mechanism
from ..outputs import OutputRun, joints_table, write_json
from ..plots import _figure, _save
from ..trajectory import (
    FORCE_COLUMNS,
    _check_times,
    _read_csv_columns,
    reference_trajectory,
    write_trajectory_csv,
)
from .base_parameters import BaseParameters, base_parameters
from .checks import MASS_FACTOR, check_measurements, fit_problems, validation_cause
from .consistent import blend_with_nominal, consistent_mechanism
from .estimation import (
    COORDINATES,
    PRIOR_WIDTH,
    Estimate,
    condition_number,
    identify,
    largest_blend,
    nominal_prior,
    task_states_from_encoders,
    task_states_from_joints,
)
from .excitation import (
    COND_MARGIN,
    CONDYLE_MARGIN,
    CRANK_MARGIN,
    TORQUE_MARGIN,
    check_excitation_options,
    optimise_excitation,
)
from .mechanism_toml import mechanism_toml
from .parameters import mechanism_parameters
from .plots import plot_base_parameters, plot_projected_torques
from .regressor_denoc import bite_term, denoc_regressor

#: Smoothing penalty of the spline through encoder poses (17-bit angles at 1 kHz; the GCV
#: choice over-smooths quantised data, ``estimation.task_states_from_encoders``).
SMOOTHING = 1e-6
#: Time dropped at each end when rates are estimated (natural spline end conditions), s.
TRIM_TIME = 0.1
#: Largest difference of two files' sample times, as a fraction of the median step.
TIME_TOLERANCE = 1e-6
#: BLAS threads of the jobs: their matrices are small (a few hundred rows per QR, 4x4 per
#: sample), where threads only cost (100x slower QRs measured on a loaded 2-core machine).
BLAS_THREADS = 1
#: Sampling of the reference chew for the comparison of condition numbers (Hz).
REFERENCE_RATE = 200.0

Progress = Callable[[str], None]


def _say(progress: Progress | None, message: str) -> None:
    if progress is not None:
        progress(message)


# ---------------------------------------------------------------------------------------
# measurement files
# ---------------------------------------------------------------------------------------
def read_joints_csv(
    path: str | Path, names: Iterable[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, list[int]]:
    """Read a ``joints.csv``: crank angles, and rates and accelerations where it has them.

    Args:
        path: the file.
        names: the chain names (columns ``theta_<name>``, ``theta_d_<name>``, ...).

    Returns:
        ``t (N,)`` (s), ``theta (N, 6)`` (rad), ``theta_d``, ``theta_dd`` (``(N, 6)`` or None)
        and the file's line numbers of the samples.

    Raises:
        TrajectoryError: unreadable file, a missing or unknown column, a bad number or time.
    """
    names = list(names)
    cols, present, lines = _read_csv_columns(
        Path(path),
        ("t", *[f"theta_{n}" for n in names]),
        {
            "rate": tuple(f"theta_d_{n}" for n in names),
            "acceleration": tuple(f"theta_dd_{n}" for n in names),
        },
    )
    if present["rate"] != present["acceleration"]:
        raise TrajectoryError(
            f"{path}: give both the theta_d_<chain> and the theta_dd_<chain> columns, or neither"
        )
    _check_times(str(path), cols["t"], lines)

    def block(prefix):
        return np.column_stack([cols[f"{prefix}{n}"] for n in names])

    if present["rate"]:
        return cols["t"], block("theta_"), block("theta_d_"), block("theta_dd_"), lines
    return cols["t"], block("theta_"), None, None, lines


def read_torques_csv(
    path: str | Path, names: Iterable[str]
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Read a ``torques.csv`` (one column per chain).

    Args:
        path: the file.
        names: the chain names (the column headers).

    Returns:
        ``t (N,)`` (s), ``tau (N, 6)`` (N*m) and the samples' line numbers.

    Raises:
        TrajectoryError: unreadable file, a missing column, a bad number or time.
    """
    names = list(names)
    cols, _, lines = _read_csv_columns(Path(path), ("t", *names), {})
    _check_times(str(path), cols["t"], lines)
    return cols["t"], np.column_stack([cols[n] for n in names]), lines


def read_bite_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Read a bite-force file ``t,Fx,Fy,Fz``.

    Args:
        path: the file.

    Returns:
        ``t (N,)`` (s), ``f (N, 3)`` (N, in ``{S}``) and the samples' line numbers.

    Raises:
        TrajectoryError: unreadable file, a missing column, a bad number or time.
    """
    cols, _, lines = _read_csv_columns(Path(path), ("t", *FORCE_COLUMNS), {})
    _check_times(str(path), cols["t"], lines)
    return cols["t"], np.column_stack([cols[c] for c in FORCE_COLUMNS]), lines


def check_same_times(
    reference: str, t_ref: np.ndarray, other: str, t: np.ndarray, lines: Sequence[int]
) -> None:
    """Refuse a file whose sample times differ from the reference file's.

    Args:
        reference: the reference file's name.
        t_ref: its times ``(N,)`` (s).
        other: the checked file's name.
        t: its times.
        lines: its samples' line numbers.

    Raises:
        IdentificationError: naming the file and the line of the first difference.
    """
    if t.shape[0] != t_ref.shape[0]:
        raise IdentificationError(
            f"{other}: {t.shape[0]} samples, but {reference} has {t_ref.shape[0]} "
            f"(the files must hold the same sample times)"
        )
    tol = TIME_TOLERANCE * float(np.median(np.diff(t_ref))) if t_ref.size > 1 else 0.0
    bad = np.abs(t - t_ref) > tol
    if np.any(bad):
        n = int(np.argmax(bad))
        raise IdentificationError(
            f"{other}: line {lines[n]}: column 't': t = {t[n]:.9g} s differs from "
            f"{reference}'s {t_ref[n]:.9g} s (the files must hold the same sample times)"
        )


def _measurements(mech: Mechanism, joints, torques, bite=None) -> dict:
    t, theta, theta_d, theta_dd, _ = read_joints_csv(joints, mech.chain_names)
    t_tau, tau, lines = read_torques_csv(torques, mech.chain_names)
    check_same_times(str(joints), t, str(torques), t_tau, lines)
    f = None
    if bite is not None:
        t_f, f, lines = read_bite_csv(bite)
        check_same_times(str(joints), t, str(bite), t_f, lines)
    return dict(t=t, theta=theta, theta_d=theta_d, theta_dd=theta_dd, tau=tau, bite_force=f)


def _trim(data: dict, trim_time: float) -> int:
    """Samples dropped at each end: ``trim_time`` when the rates are estimated, else none."""
    if data["theta_d"] is not None:
        return 0
    return int(round(trim_time / float(np.median(np.diff(data["t"])))))


def _identify_data(mech, base, data, smoothing, trim_time, source, prior=None):
    trim = _trim(data, trim_time)
    try:
        return identify(
            mech,
            base,
            data["t"],
            data["theta"],
            data["tau"],
            bite_force=data["bite_force"],
            theta_d=data["theta_d"],
            theta_dd=data["theta_dd"],
            smoothing=smoothing,
            trim=trim,
            prior=prior,
        ), trim
    except WorkspaceError as exc:
        raise WorkspaceError(f"{source}: {exc}", exc.sample) from None
    except IdentificationError as exc:
        raise IdentificationError(f"{source}: {exc}") from None


def _base_of(mech: Mechanism) -> BaseParameters:
    """The nominal file's base parameters, or the reason it cannot be identified linearly."""
    if mech.hkp.friction > 0:
        raise IdentificationError(
            f"{mech.source}: hkp.friction = {mech.hkp.friction:g}: cannot be identified linearly "
            "(the HKP friction forces scale with the unmeasured normal forces, which depend on "
            "the parameters); identify with hkp.friction = 0"
        )
    try:
        return base_parameters(mech)
    except WorkspaceError as exc:
        raise IdentificationError(
            f"{mech.source}: cannot be identified linearly: no consistent random states ({exc})"
        ) from None


# ---------------------------------------------------------------------------------------
# rapm identify
# ---------------------------------------------------------------------------------------
def _prediction_errors(measured: np.ndarray, predicted: dict) -> dict:
    """Per model: errors of the projected torques, overall and per task coordinate.

    ``max_relative``, ``rms_relative``: over the measured scale (max ``|.|`` of all
    coordinates); ``by_coordinate``: RMS error over the RMS of that coordinate's measured
    projected torques (the small roll equation counts as much as ``X``).
    """
    scale = float(np.abs(measured).max())
    rms = np.sqrt(np.maximum(np.mean(measured**2, 0), 1e-300))
    out = {"scale": scale, "rms_by_coordinate": dict(zip(COORDINATES, map(float, rms)))}
    for name, p in predicted.items():
        e = p - measured
        out[name] = {
            "max_relative": float(np.abs(e).max() / scale),
            "rms_relative": float(np.sqrt(np.mean(e**2)) / scale),
            "by_coordinate": dict(zip(COORDINATES, map(float, np.sqrt(np.mean(e**2, 0)) / rms))),
        }
    return out


#: The nominal file "already explains" data it fits to this relative RMS in every coordinate.
NOMINAL_EXPLAINS = 0.01


def _likely_cause(measured: np.ndarray, nominal: np.ndarray, bite, problems) -> str:
    """The likely cause of a rejected fit, from the symptoms (``checks`` module docstring)."""
    rms = np.sqrt(np.maximum(np.mean(measured**2, 0), 1e-300))
    agreement = np.sum(np.mean(measured * nominal, 0) / rms**2)
    if agreement < 0:
        return "torques look negated (the nominal model predicts the opposite sign)"
    if any(p.startswith("the model explains") for p in problems):
        return "the torques look like noise (the wrong file or columns?)"
    nominal_residual = np.sqrt(np.mean((nominal - measured) ** 2, 0)) / rms
    if nominal_residual.max() < NOMINAL_EXPLAINS:
        # a missing bite force (or wrong units) would leave the nominal model far off too
        return (
            "the nominal file already explains these data (residual at most "
            f"{100 * nominal_residual.max():.2g} % per coordinate) and the fit is no better: keep "
            "the nominal file, or give the rates and accelerations (theta_d_*, theta_dd_*) if the "
            "spline's estimates limit the fit"
        )
    if bite is None:
        return "a bite force was present but not given? (--bite)"
    return "the measurements do not match the nominal mechanism (units, files of another motion?)"


@threadpool_limits.wrap(limits=BLAS_THREADS, user_api="blas")
def identify_files(
    mechanism: str | Path,
    joints: str | Path,
    torques: str | Path,
    out: str | Path,
    *,
    bite: str | Path | None = None,
    validate: tuple[str | Path, str | Path] | None = None,
    smoothing: float | None = SMOOTHING,
    trim_time: float = TRIM_TIME,
    force: bool = False,
    force_all: bool = False,
    prior_width: float | None = PRIOR_WIDTH,
    mass_factor: float = MASS_FACTOR,
    force_fit: bool = False,
    progress: Progress | None = None,
) -> dict:
    """Identify the base parameters and a physical mechanism from measurement files.

    Writes into ``out``: ``identified.toml`` (the nominal file with the fitted inertial values
    and motor friction, loadable by every command; a negative fitted friction coefficient,
    which a file cannot hold, is written as 0 and reported in the JSON),
    ``identification.json`` (the returned report), ``projected_torques.png``
    (measured vs identified vs nominal ``J_theta1^T tau``), ``base_parameters.png`` and, with
    ``validate``, ``validation.png``.

    Args:
        mechanism: the nominal mechanism file.
        joints: ``joints.csv`` (crank angles; rates and accelerations optional, else
            estimated by the smoothing spline through the poses).
        torques: ``torques.csv`` (motor torques, N*m).
        out: output directory.
        bite: optional bite-force file ``t,Fx,Fy,Fz``.
        validate: ``(joints.csv, torques.csv[, bite.csv])`` of another motion, predicted and
            compared (``validation`` in the report).
        smoothing: spline penalty when rates are estimated (``None``: GCV).
        trim_time: time dropped at each end when rates are estimated (s).
        force: replace a previous run in ``out``.
        force_all: also remove files no previous manifest lists.
        prior_width: relative standard deviation of the nominal prior
            (``estimation.nominal_prior``); None: no prior (weighted least squares).
        mass_factor: identified masses and inertias must lie within this factor of the
            nominal ones (``checks``).
        force_fit: write the model even when the credibility checks fail (their messages go
            to ``warnings`` in the report).
        progress: called with a line of text at each stage.

    Returns:
        The report (what ``identification.json`` holds).

    Raises:
        TrajectoryError: a malformed measurement file (file, line, column).
        IdentificationError: files that disagree, too few samples, no excitation, a nominal
            file that cannot be identified linearly, angles in degrees, rate columns that do
            not integrate, a bite force pointing up.
        FitRejectedError: the fit fails its credibility checks (``checks.fit_problems``),
            unless ``force_fit``; nothing is written.
        WorkspaceError: crank angles outside the workspace.
        MechanismError, OutputDirError: a bad mechanism file or output directory.
    """
    if validate is not None and len(validate) not in (2, 3):  # before any work
        raise IdentificationError(
            f"validate takes joints.csv, torques.csv [and bite.csv], got {len(validate)} paths"
        )
    started = time.perf_counter()
    mech = load_mechanism(mechanism)
    with OutputRun(out, force=force, force_all=force_all, command="identify") as run:
        _say(progress, f"reading {joints} and {torques}")
        data = _measurements(mech, joints, torques, bite)
        check_measurements(mech, data, str(joints), None if bite is None else str(bite))
        _say(progress, "base parameters of the nominal mechanism")
        base = _base_of(mech)
        pi_nominal = mechanism_parameters(mech)
        prior = None if prior_width is None else nominal_prior(base, pi_nominal, prior_width)
        _say(progress, f"estimating {base.size} base parameters from {data['t'].size} samples")
        (est, reg), trim = _identify_data(
            mech, base, data, smoothing, trim_time, str(joints), prior
        )
        _say(progress, "physically consistent parameters nearest the nominal")
        fit = consistent_mechanism(mech, est)
        beta_nominal = base.values(pi_nominal)
        measured = reg.project(data["tau"][trim : data["tau"].shape[0] - trim])
        nominal_residual = reg.predict(pi_nominal) - measured
        consistent_blend = 1.0
        if prior is not None:  # never worse than the nominal: the file's bodies too
            consistent_blend = largest_blend(nominal_residual, reg.Y @ (fit.pi - pi_nominal))
            fit = blend_with_nominal(mech, fit, consistent_blend, est)
        identified = fit.mechanism.with_friction(  # the fitted motor friction goes in the file
            viscous_friction=np.maximum(fit.viscous, 0.0),
            coulomb_friction=np.maximum(fit.coulomb, 0.0),
            coulomb_velocity=base.w,
        )
        toml = mechanism_toml(
            identified,
            header=f"identified by rapm identify from {joints} and {torques}\n"
            f"nominal: {mech.source}",
        )
        t_used = data["t"][trim : data["t"].shape[0] - trim]
        predicted = {
            "identified": est.predict(reg),
            "consistent": reg.predict(fit.pi),
            "nominal": reg.predict(pi_nominal),
        }
        tau_used = data["tau"][trim : data["tau"].shape[0] - trim]
        problems, credibility = fit_problems(
            measured, predicted, reg.J_theta1, tau_used, mech, fit.mechanism, mass_factor
        )
        if problems:
            cause = _likely_cause(measured, predicted["nominal"], bite, problems)
            if not force_fit:
                raise FitRejectedError(
                    f"{torques}: the fit is not credible: {'; '.join(problems)}; likely cause: "
                    f"{cause} (--force-fit writes the model anyway)"
                )
            problems = [*problems, f"likely cause: {cause}"]
        report = {
            "mechanism": {"nominal": str(mechanism), "sha256": mech.sha256},
            "measurements": {
                "joints": str(joints),
                "torques": str(torques),
                "bite": None if bite is None else str(bite),
                "samples": int(data["t"].size),
                "samples_used": int(est.n_samples),
                "rates": "measured" if data["theta_d"] is not None else "spline",
                "smoothing": smoothing,
                "trim_s": float(trim_time) if trim else 0.0,
            },
            "n_base_parameters": base.size,
            "n_parameters": base.layout.size,
            "condition_number": est.condition_number,
            "sigma": est.sigma,
            "residual_rms": dict(zip(mech.chain_names, map(float, est.residual_rms))),
            "prior": None
            if prior is None
            else {
                "width": float(prior_width),
                "from_prior": est.source.count("prior"),
                "from_data": est.source.count("data"),
                "never_worse": {
                    "multipliers": dict(zip(COORDINATES, map(float, est.multipliers))),
                    "binding": [c for c, m in zip(COORDINATES, est.multipliers) if m > 0],
                    "estimate_blend": est.blend,
                    "consistent_blend": consistent_blend,
                },
            },
            "noise_model": {
                "motor_sigma": est.sigma,
                "coordinate_std": dict(zip(COORDINATES, map(float, est.coordinate_std))),
                "residual_by_coordinate": dict(
                    zip(COORDINATES, map(float, est.residual_by_coordinate))
                ),
            },
            "credibility": credibility,
            "warnings": problems,
            "base_parameters": [
                row
                | {
                    "nominal": float(bn),
                    "relative_to_nominal": float(abs(row["value"] - bn) / max(abs(bn), s)),
                    "consistent": float(bc),
                }
                for row, bn, s, bc in zip(
                    est.table(), beta_nominal, base.scale, base.values(fit.pi)
                )
            ],
            "unused_parameters": [base.layout.names[i] for i in base.unused],
            "motor_friction": {
                "w": base.w.tolist(),
                "viscous": dict(zip(mech.chain_names, map(float, fit.viscous))),
                "coulomb": dict(zip(mech.chain_names, map(float, fit.coulomb))),
            },
            "consistent_fit": {
                "success": fit.success,
                "max_abs_base_residual_std": float(np.abs(fit.base_residual).max()),
            },
            "fit_errors": _prediction_errors(measured, predicted),
        }
        run.clear()
        atomic_write_text(run.path / "identified.toml", toml)
        load_mechanism(run.path / "identified.toml")  # the file validation accepts it
        plot_projected_torques(
            run.path / "projected_torques.png",
            t_used,
            measured,
            predicted["identified"],
            predicted["nominal"],
        )
        plot_base_parameters(run.path / "base_parameters.png", est)
        if validate is not None:
            _say(progress, f"validating on {', '.join(map(str, validate))}")
            report["validation"] = _validation(
                mech,
                base,
                est,
                fit,
                *validate[:2],
                smoothing,
                trim_time,
                run.path,
                bite=validate[2] if len(validate) == 3 else None,
            )
        write_json(run.path / "identification.json", report)
        # the only output that differs between runs: kept apart (as ``rapm solve`` does)
        write_json(run.path / "timing.json", {"elapsed_s": time.perf_counter() - started})
        run.finish({"smoothing": smoothing, "trim_time": trim_time})
    return report


def _validation(
    mech, base, est: Estimate, fit, joints, torques, smoothing, trim_time, out, bite=None
):
    data = _measurements(mech, joints, torques, bite)
    trim = _trim(data, trim_time)
    N = data["t"].size
    if not 0 <= 2 * trim < N:
        raise IdentificationError(f"{joints}: {N} samples are too few to trim {trim_time} s")
    try:
        q, qd, qdd = _states(mech, data, smoothing)
    except WorkspaceError as exc:
        raise WorkspaceError(f"{joints}: {exc}", exc.sample) from None
    keep = slice(trim, N - trim)
    f = None if data["bite_force"] is None else data["bite_force"][keep]
    reg = denoc_regressor(mech, q[keep], qd[keep], qdd[keep], f, w=base.w)
    measured = reg.project(data["tau"][keep])
    predicted = {
        "identified": est.predict(reg),
        "consistent": reg.predict(fit.pi),
        "nominal": reg.predict(mechanism_parameters(mech)),
    }
    motion = kinematics.ee_motion(mech, q[keep])
    bite_map = np.stack([bite_term(mech, motion, unit) for unit in np.eye(3)], -1)
    hint = validation_cause(measured, predicted, bite_map, bite is not None)
    plot_projected_torques(
        out / "validation.png",
        data["t"][keep],
        measured,
        predicted["identified"],
        predicted["nominal"],
    )
    return {
        "joints": str(joints),
        "torques": str(torques),
        "bite": None if bite is None else str(bite),
        "samples_used": int(reg.n_samples),
        "errors": _prediction_errors(measured, predicted),
        "hint": hint,
    }


def _states(mech: Mechanism, data: dict, smoothing):
    if data["theta_d"] is None:
        return task_states_from_encoders(mech, data["t"], data["theta"], smoothing=smoothing)
    return task_states_from_joints(mech, data["theta"], data["theta_d"], data["theta_dd"])


# ---------------------------------------------------------------------------------------
# rapm excite
# ---------------------------------------------------------------------------------------
@threadpool_limits.wrap(limits=BLAS_THREADS, user_api="blas")
def excite(
    mechanism: str | Path,
    out: str | Path,
    *,
    duration: float,
    base_frequency: float = 0.5,
    harmonics: int = 5,
    rate: float = 1000.0,
    seed: int = 0,
    max_iter: int = 30,
    force: bool = False,
    force_all: bool = False,
    progress: Progress | None = None,
) -> dict:
    """Optimise an excitation trajectory and write it with the crank motion a robot follows.

    Writes into ``out``: ``trajectory.csv`` (the trajectory layout with derivative columns, no
    bite force), ``joints.csv`` (crank angles, rates, accelerations: the layout ``rapm solve``
    writes), ``excitation.png`` and ``excitation.json`` (the returned report: condition number
    against the reference chew's, margins, coefficients).

    Args:
        mechanism: the mechanism file (torque limits, when given, bound the motion).
        out: output directory.
        duration: of the excitation (s); the base frequency is rounded to a whole number of
            periods in it.
        base_frequency: ``F`` (Hz).
        harmonics: ``K >= 2``.
        rate: sampling rate of the written files (Hz).
        seed: of the starting coefficients (the result is deterministic for a seed).
        max_iter: iterations of the optimiser.
        force: replace a previous run in ``out``.
        force_all: also remove files no previous manifest lists.
        progress: called with a line of text per stage and per iteration.

    Returns:
        The report.

    Raises:
        OptionError: bad numbers. WorkspaceError: no excitation inside the margins.
        MechanismError, OutputDirError: a bad mechanism file or output directory.
    """
    if not (np.isfinite(rate) and rate > 0):
        raise OptionError(f"rate must be a positive number of samples per second, got {rate!r}")
    check_excitation_options(duration, harmonics, rate)
    started = time.perf_counter()
    mech = load_mechanism(mechanism)
    with OutputRun(out, force=force, force_all=force_all, command="excite") as run:
        _say(progress, "base parameters")
        base = _base_of(mech)
        ref = reference_trajectory(5.0, REFERENCE_RATE)
        ref_reg = denoc_regressor(mech, ref.q, ref.qd, ref.qdd, ref.bite_force, w=base.w)
        cond_ref = condition_number(base, ref_reg)
        _say(progress, f"optimising {harmonics} harmonics (reference chew: cond {cond_ref:.3g})")
        exc = optimise_excitation(
            mech,
            base,
            duration=duration,
            base_frequency=base_frequency,
            harmonics=harmonics,
            seed=seed,
            max_iter=max_iter,
            progress=None
            if progress is None
            else (lambda k, c: progress(f"  iteration {k}: condition number {c:.4g}")),
        )
        traj = exc.trajectory(rate)
        ck = kinematics.chain_kinematics(
            mech, kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd)
        )
        report = {
            "mechanism": {"file": str(mechanism), "sha256": mech.sha256},
            "duration_s": float(traj.t[-1]),
            "samples": int(traj.n_samples),
            "rate_hz": float(rate),
            "base_frequency_hz": exc.series.base_frequency,
            "requested_base_frequency_hz": float(base_frequency),
            "periods": exc.periods,
            "harmonics": exc.series.harmonics,
            "seed": int(seed),
            "n_base_parameters": base.size,
            "condition_number": exc.condition_number,
            "initial_condition_number": exc.initial_condition_number,
            "reference_chew_condition_number": cond_ref,
            "margins": {
                "condyle_range_fraction": CONDYLE_MARGIN,
                "crank_max_abs_c_over_rho": CRANK_MARGIN,
                "J_theta1_max_cond": COND_MARGIN * kinematics.COND_LIMIT,
                "torque_limit_fraction": TORQUE_MARGIN if mech.torque_limits is not None else None,
                "worst_normalised": exc.worst_margin,
            },
            "iterations": exc.iterations,
            "evaluations": exc.evaluations,
            "series": exc.series.as_dict(),
        }
        run.clear()
        write_trajectory_csv(traj, run.path / "trajectory.csv", force=False)
        header, columns = joints_table(mech.chain_names, traj.t, ck.theta, ck.theta_d, ck.theta_dd)
        write_csv(run.path / "joints.csv", header, columns)
        fig, axes = _figure(5, height=1.9)
        for k, (ax, name) in enumerate(zip(axes, ("X (m)", "Y (m)", "alpha (rad)", "beta (rad)"))):
            ax.plot(traj.t, traj.q[:, k], lw=1.0)
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
        axes[-1].plot(traj.t, ck.theta, lw=0.8)
        axes[-1].set_ylabel("theta (rad)")
        axes[-1].legend(mech.chain_names, ncol=3, fontsize=7)
        axes[-1].set_xlabel("t (s)")
        axes[0].set_title(
            f"excitation: condition number {exc.condition_number:.3g} "
            f"(reference chew {cond_ref:.3g})"
        )
        _save(fig, run.path / "excitation.png")
        write_json(run.path / "excitation.json", report)
        # the only output that differs between runs: kept apart (as ``rapm solve`` does)
        write_json(run.path / "timing.json", {"elapsed_s": time.perf_counter() - started})
        run.finish({"duration": duration, "harmonics": harmonics, "seed": seed})
    return report
