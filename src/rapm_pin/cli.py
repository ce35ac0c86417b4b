"""The ``rapm`` command: main job, solve, compare, check, urdf, view, animate, bench."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import __version__
from .errors import RapmError

NOC_FACTORS = {"RAPM": 3, "6RSS": 2}
#: Default of ``solve --sanity-factor`` (``rapm_pin.sanity.SANITY_FACTOR``, kept here so that the
#: parser does not import numerical modules).
SANITY_FACTOR_DEFAULT = 1e3


class Progress:
    """``progress(done, total)`` callback printing to stderr.

    A bar on a terminal, a line per
    quarter otherwise); silent with ``quiet``.
    """

    def __init__(self, label: str, quiet: bool = False):  # noqa: D107
        self.label, self.quiet = label, quiet
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        self._last_quarter = -1

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total`` samples."""
        if self.quiet:
            return
        frac = done / max(total, 1)
        if self.tty:
            bar = "#" * int(30 * frac)
            end = "\n" if done >= total else ""
            sys.stderr.write(
                f"\r{self.label:<24} [{bar:<30}] {done}/{total} "
                f"{time.perf_counter() - self.start:6.2f} s{end}"
            )
            sys.stderr.flush()
        else:
            quarter = int(4 * frac)
            if quarter != self._last_quarter and (quarter > 0 or done >= total):
                self._last_quarter = quarter
                sys.stderr.write(
                    f"{self.label}: {done}/{total} samples "
                    f"({time.perf_counter() - self.start:.2f} s)\n"
                )


def _say(args, *lines: str) -> None:
    if not getattr(args, "quiet", False):
        print(*lines, sep="\n")


# ---------------------------------------------------------------------------------------
# loading inputs (all validation happens before any output is written)
# ---------------------------------------------------------------------------------------
def _load_mechanism(args):
    from .mechanism import load_mechanism

    return load_mechanism(getattr(args, "mechanism", None))


def _warn(args, message: str) -> None:
    print(f"rapm {args.command}: warning: {message}", file=sys.stderr)


def _load_trajectory(args, mech):
    from .trajectory import (
        incisor_to_task,
        read_incisor_csv,
        read_trajectory_csv,
        reference_trajectory,
    )

    traj_path = getattr(args, "trajectory", None)
    incisor = getattr(args, "incisor", None)
    smoothing = getattr(args, "smoothing", 0.0)
    if traj_path and incisor:
        raise RapmError("give either --trajectory or --incisor, not both")
    if not (incisor or traj_path):
        return reference_trajectory()
    import warnings

    from .errors import IrregularSamplingWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IrregularSamplingWarning)
        if incisor:
            t, p, f = read_incisor_csv(incisor)
            traj = incisor_to_task(mech, t, p, f, source=str(incisor))
        else:
            traj = read_trajectory_csv(traj_path, smoothing=smoothing)
    for w in caught:
        if issubclass(w.category, IrregularSamplingWarning):
            _warn(args, str(w.message))
    return traj


def _check_workspace(mech, traj) -> None:
    """The whole trajectory inside the workspace (cranks, condyle limits, conditioning)."""
    from .trajectory import check_workspace

    check_workspace(mech, traj.q, traj.t, traj.source)


def _checked_distribution(args, mech) -> dict:
    """The distribution options of the command line, validated before any work."""
    from .validation import check_distribution

    opts = _distribution_options(args)
    check_distribution("min-norm", opts, n_chains=mech.n_chains)  # values, whatever the strategy
    return check_distribution(
        getattr(args, "distribution", "min-norm"),
        opts,
        counterpart=getattr(args, "counterpart", False),
        n_chains=mech.n_chains,
        mechanism_limits=mech.torque_limits,
    )


def _plain(options: dict) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in options.items()}


# ---------------------------------------------------------------------------------------
# subcommands
# ---------------------------------------------------------------------------------------
def cmd_solve(args) -> int:
    """``rapm solve``: one method (``--check-methods``: all three) into an output run."""
    import warnings

    from .errors import NearSingularWarning
    from .outputs import OutputRun, write_solution
    from .solve import METHODS, inverse_dynamics, task_motion_6d

    mech = _load_mechanism(args)
    _checked_distribution(args, mech)
    traj = _load_trajectory(args, mech)
    label = f"{args.method} {'6RSS' if args.counterpart else 'RAPM'}"
    options = _distribution_options(args)
    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="solve") as run:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", NearSingularWarning)
            sol = inverse_dynamics(
                mech,
                traj,
                args.method,
                counterpart=args.counterpart,
                progress=Progress(label, args.quiet),
                allow_near_singular=args.allow_near_singular,
                distribution=args.distribution,
                distribution_options=options,
                sanity_factor=args.sanity_factor,
            )
            # the independent methods, only on request (--check-methods): same torques expected
            checks = {}
            if args.check_methods:
                for m in (m for m in METHODS if m != args.method):
                    checks[m] = inverse_dynamics(
                        mech,
                        traj,
                        m,
                        counterpart=args.counterpart,
                        progress=Progress(f"{m} (check)", args.quiet),
                        allow_near_singular=args.allow_near_singular,
                        distribution=args.distribution,
                        distribution_options=options,
                        sanity_factor=args.sanity_factor,
                    )
        near_singular = sorted(
            {str(w.message) for w in caught if issubclass(w.category, NearSingularWarning)}
        )
        for msg in near_singular:
            _warn(args, msg)
        x6, _, _ = task_motion_6d(mech, traj)
        differences = {m: _differences(sol, c) for m, c in checks.items()}
        settings = dict(
            command="solve",
            method=args.method,
            counterpart=args.counterpart,
            format=args.format,
            trajectory=str(args.trajectory or args.incisor or "reference"),
            smoothing=args.smoothing,
            check_methods=sorted(checks),
            allow_near_singular=args.allow_near_singular,
            near_singular_warnings=near_singular,
            distribution=args.distribution,
            distribution_options=_plain(options),
            sanity_factor=None if np.isinf(args.sanity_factor) else args.sanity_factor,
            sampling=traj.sampling,
            infeasible_samples=(
                np.nonzero(sol.extras["infeasible"])[0].tolist()
                if "infeasible" in sol.extras
                else []
            ),
        )
        out = run.path
        run.clear()
        write_solution(
            out,
            sol,
            mech,
            traj,
            x6,
            settings,
            args.format,
            extra={"method_check": differences} if checks else None,
        )
        _plots(
            out,
            mech,
            traj,
            x6,
            {label: sol},
            sol,
            {f"{m} - {args.method}": c for m, c in checks.items()},
        )
        run.finish(settings)
    lines = [f"{label}: {traj.n_samples} samples in {sol.elapsed:.3f} s, F = {sol.F:.6g} N*m"]
    lines += [
        f"max |tau_{m} - tau_{args.method}| / max |tau| = {d['tau_rel']:.3e}"
        for m, d in differences.items()
    ]
    _say(args, *lines, f"results in {out}/")
    return 0


def _differences(sol, other) -> dict:
    """Largest differences of ``other`` from ``sol``: absolute and relative to ``sol``'s peak."""
    d = float(np.max(np.abs(other.tau - sol.tau)))
    out = {"tau_abs": d, "tau_rel": d / max(float(np.max(np.abs(sol.tau))), 1e-300)}
    if sol.hkp_force is not None and other.hkp_force is not None:
        dh = float(np.max(np.abs(other.hkp_force - sol.hkp_force)))
        out |= {"hkp_abs": dh, "hkp_rel": dh / max(float(np.max(np.abs(sol.hkp_force))), 1e-300)}
    return out


def _distribution_options(args) -> dict:
    opts = {}
    if getattr(args, "torque_limit", None) is not None:
        opts["torque_limit"] = args.torque_limit
    if getattr(args, "weights", None) is not None:
        opts["weights"] = args.weights
    if getattr(args, "margin", None) is not None:
        opts["margin"] = args.margin
    if getattr(args, "fallback", False):
        opts["fallback"] = True
    return opts


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values


def _number(
    text: str, *, lo: float = -np.inf, lo_open: bool = False, allow_inf: bool = False
) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if np.isnan(v) or (np.isinf(v) and not allow_inf):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    if v < lo or (lo_open and v == lo):
        raise argparse.ArgumentTypeError(
            f"expected a number {'>' if lo_open else '>='} {lo:g}, got {text!r}"
        )
    return v


def _finite(text: str) -> float:
    return _number(text)


def _positive(text: str) -> float:
    return _number(text, lo=0.0, lo_open=True)


def _non_negative(text: str) -> float:
    return _number(text, lo=0.0)


def _sanity(text: str) -> float:
    return _number(text, lo=0.0, lo_open=True, allow_inf=True)


#: Encoder resolutions accepted by ``simulate --encoder-bits`` (counts = 2^bits per turn).
ENCODER_BITS = (1, 48)


def _encoder_bits(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not ENCODER_BITS[0] <= v <= ENCODER_BITS[1]:
        raise argparse.ArgumentTypeError(
            f"expected {ENCODER_BITS[0]} to {ENCODER_BITS[1]} bits, got {v}"
        )
    return v


def _plots(out: Path, mech, traj, x6, torque_series: dict, reference, others: dict) -> None:
    from . import plots

    names = mech.chain_names
    plots.plot_torques(
        out / "torques.png", traj.t, {k: s.tau for k, s in torque_series.items()}, names
    )
    if others:
        plots.plot_differences(
            out / "method_differences.png",
            traj.t,
            reference.tau,
            {k: s.tau for k, s in others.items()},
            names,
        )
    sol_hkp = next((s for s in torque_series.values() if s.hkp_force is not None), None)
    if sol_hkp is not None:
        plots.plot_hkp(out / "hkp_forces.png", traj.t, sol_hkp.hkp_force)
    plots.plot_pose(out / "pose.png", traj.t, x6)
    plots.plot_bite_force(out / "bite_force.png", traj.t, traj.bite_force)


def _run_all(args, mech, traj, methods):
    from .solve import inverse_dynamics

    sols = {}
    for kind in ("RAPM", "6RSS"):
        for m in methods:
            sols[(m, kind)] = inverse_dynamics(
                mech,
                traj,
                m,
                counterpart=(kind == "6RSS"),
                progress=Progress(f"{m} {kind}", args.quiet),
            )
    return sols


def _table1(sols, methods) -> list[str]:
    F_r, F_6 = sols[("denoc", "RAPM")].F, sols[("denoc", "6RSS")].F
    w = 14
    lines = [
        f"{'':<34}{'RAPM':>{w}}{'6RSS':>{w}}",
        f"{'matrices in the NOC':<34}{NOC_FACTORS['RAPM']:>{w}}{NOC_FACTORS['6RSS']:>{w}}",
    ]
    for m in methods:
        a, b = sols[(m, "RAPM")].elapsed, sols[(m, "6RSS")].elapsed
        lines.append(f"{'time, ' + m + ' (s)':<34}{a:>{w}.4f}{b:>{w}.4f}")
    lines.append(f"{'F (N*m), Eq. (39)':<34}{F_r:>{w}.6f}{F_6:>{w}.6f}")
    lines.append(f"{'F_6RSS / F_RAPM':<34}{F_6 / F_r:>{w}.4f}")
    lines.append(f"{'(paper: 22.709 s / 2.526 s, F 0.1985 / 0.2727 N*m, ratio 1.37)':<34}")
    return lines


def cmd_demo(args) -> int:
    """``rapm demo``: the main job on the packaged reference model."""
    from .outputs import OutputRun

    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="demo") as run:
        _demo(args, run)
        run.finish({"command": "demo", "trajectory": "reference"})
    return 0


def _demo(args, run) -> None:
    from . import plots
    from .mechanism import load_mechanism
    from .outputs import write_json, write_npz, write_solution
    from .solve import task_motion_6d
    from .trajectory import reference_trajectory

    out = run.path
    mech = load_mechanism()
    traj = reference_trajectory()
    methods = ("denoc", "pinocchio", "lagrange")
    sols = _run_all(args, mech, traj, methods)
    x6, _, _ = task_motion_6d(mech, traj)
    lines = [
        "",
        f"Reference chew: {traj.n_samples} samples over {traj.t[-1]:.1f} s, "
        f"mechanism {Path(mech.source).name}",
        "",
        *_table1(sols, methods),
        "",
        "Largest differences from DeNOC (max |difference| / max |DeNOC|):",
    ]
    diffs = {}
    for kind in ("RAPM", "6RSS"):
        ref = sols[("denoc", kind)]
        for m in methods[1:]:
            s = sols[(m, kind)]
            d = float(np.max(np.abs(s.tau - ref.tau)))
            rel = d / float(np.max(np.abs(ref.tau)))
            entry = {"tau_abs": d, "tau_rel": rel}
            text = f"  {kind} {m:<10} tau {d:.3e} N*m ({rel:.2e})"
            if ref.hkp_force is not None:
                dh = float(np.max(np.abs(s.hkp_force - ref.hkp_force)))
                entry["hkp_abs"] = dh
                text += f", HKP {dh:.3e} N"
            diffs[f"{kind}/{m}"] = entry
            lines.append(text)
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    lines += ["", f"{'peak |torque| (N*m)':<20}{'RAPM':>10}{'6RSS':>10}"]
    for k, name in enumerate(mech.chain_names):
        lines.append(
            f"{name:<20}{np.abs(rapm.tau[:, k]).max():>10.4f}{np.abs(six.tau[:, k]).max():>10.4f}"
        )
    lines += [
        "",
        "HKP normal forces (N, + along n): "
        + ", ".join(
            f"{side} [{rapm.hkp_force[:, j].min():.3f}, {rapm.hkp_force[:, j].max():.3f}]"
            for j, side in enumerate(("left", "right"))
        ),
    ]
    settings = dict(command="demo", trajectory="reference")
    run.clear()
    write_solution(out, rapm, mech, traj, x6, settings)
    write_solution(out / "6rss", six, mech, traj, x6, settings)
    table = {
        "noc_factors": NOC_FACTORS,
        "time_s": {f"{m}/{k}": sols[(m, k)].elapsed for m in methods for k in ("RAPM", "6RSS")},
        "F": {"RAPM": rapm.F, "6RSS": six.F},
        "F_ratio": six.F / rapm.F,
        "paper": {
            "time_s": {"RAPM": 22.709, "6RSS": 2.526},
            "F": {"RAPM": 0.1985, "6RSS": 0.2727},
            "F_ratio": 1.37,
        },
        "differences_from_denoc": diffs,
    }
    write_json(out / "comparison.json", table)  # holds the timings of Table 1
    write_npz(
        out / "comparison.npz",
        {f"tau_{m}_{k.lower()}": sols[(m, k)].tau for m in methods for k in ("RAPM", "6RSS")}
        | {
            "t": traj.t,
            "hkp_denoc": rapm.hkp_force,
            "hkp_pinocchio": sols[("pinocchio", "RAPM")].hkp_force,
            "hkp_lagrange": sols[("lagrange", "RAPM")].hkp_force,
        },
    )
    _plots(
        out,
        mech,
        traj,
        x6,
        {"RAPM (DeNOC, minimum norm)": rapm, "6RSS counterpart (DeNOC)": six},
        rapm,
        {f"{m} - DeNOC, RAPM": sols[(m, "RAPM")] for m in methods[1:]},
    )
    plots.plot_differences(
        out / "6rss" / "method_differences.png",
        traj.t,
        six.tau,
        {f"{m} - DeNOC, 6RSS": sols[(m, "6RSS")].tau for m in methods[1:]},
        mech.chain_names,
    )
    lines += ["", f"results in {out}/"]
    _say(args, *lines)


def cmd_compare(args) -> int:
    """``rapm compare``: Table 1 (or ``--distributions``) into an output run."""
    from .mechanism import load_mechanism
    from .outputs import OutputRun

    mech = load_mechanism(args.mechanism)
    _checked_distribution(args, mech)
    traj = _load_trajectory(args, mech)
    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="compare") as run:
        if args.distributions:
            _compare_distributions(args, mech, traj, run)
        else:
            _compare_table1(args, mech, traj, run)
        run.finish(
            {
                "command": "compare",
                "distributions": args.distributions,
                "trajectory": str(args.trajectory or "reference"),
                "distribution_options": _plain(_distribution_options(args)),
            }
        )
    return 0


def _compare_table1(args, mech, traj, run) -> None:
    from . import plots
    from .outputs import write_json

    methods = ("denoc", "lagrange")
    sols = _run_all(args, mech, traj, methods)
    run.clear()
    out = run.path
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
    write_json(
        out / "table1.json",
        {
            "noc_factors": NOC_FACTORS,
            "time_s": {f"{m}/{k}": sols[(m, k)].elapsed for m in methods for k in ("RAPM", "6RSS")},
            "F": {"RAPM": rapm.F, "6RSS": six.F},
            "F_ratio": six.F / rapm.F,
            "max_abs_denoc_minus_lagrange": {
                k: float(np.max(np.abs(sols[("denoc", k)].tau - sols[("lagrange", k)].tau)))
                for k in ("RAPM", "6RSS")
            },
        },
    )
    _say(args, *_table1(sols, methods), f"results in {out}/")


def _compare_distributions(args, mech, traj, run) -> None:
    from . import plots
    from .distribution import STRATEGIES
    from .outputs import write_json
    from .solve import inverse_dynamics

    opts = _distribution_options(args)
    limit = opts.get("torque_limit", mech.torque_limits)
    rows, sols = {}, {}
    for strategy in STRATEGIES:
        if strategy in ("bounded", "min-hkp-load") and limit is None:
            rows[strategy] = {
                "skipped": "needs torque limits (--torque-limit or torque_limit in the file)"
            }
            continue
        o = {k: v for k, v in opts.items() if k != "torque_limit"} | (
            {"torque_limit": limit} if limit is not None else {}
        )
        o = {k: v for k, v in o.items() if (k != "weights" or strategy == "weighted")}
        sol = inverse_dynamics(
            mech,
            traj,
            distribution=strategy,
            distribution_options=o,
            progress=Progress(strategy, args.quiet),
        )
        sols[strategy] = sol
        flags = sol.extras.get("infeasible")
        rows[strategy] = {
            "F": sol.F,
            "peak_abs_torque": float(np.abs(sol.tau).max()),
            "hkp_min": float(sol.hkp_force.min()),
            "hkp_max": float(sol.hkp_force.max()),
            "hkp_rms": float(np.sqrt(np.mean(sol.hkp_force**2))),
            "infeasible_samples": int(flags.sum()) if flags is not None else 0,
        }
    run.clear()
    out = run.path
    write_json(
        out / "distributions.json",
        {
            "options": {
                k: (list(v) if isinstance(v, (list, np.ndarray)) else v) for k, v in opts.items()
            },
            "strategies": rows,
        },
    )
    plots.plot_distributions(out / "distributions.png", traj.t, sols)
    w = 12
    lines = [
        f"{'strategy':<17}{'F (N*m)':>{w}}{'peak |tau|':>{w}}{'HKP min':>{w}}{'HKP max':>{w}}"
        f"{'HKP rms':>{w}}{'flagged':>9}"
    ]
    for strategy, r in rows.items():
        if "skipped" in r:
            lines.append(f"{strategy:<17}  skipped: {r['skipped']}")
            continue
        lines.append(
            f"{strategy:<17}{r['F']:>{w}.5f}{r['peak_abs_torque']:>{w}.4f}{r['hkp_min']:>{w}.3f}"
            f"{r['hkp_max']:>{w}.3f}{r['hkp_rms']:>{w}.3f}{r['infeasible_samples']:>9}"
        )
    _say(args, *lines, f"results in {out}/")


def _model_error(text: str) -> float:
    """``mass=+10%`` -> 0.10 (relative change of the controller's mandible mass)."""
    key, _, value = text.partition("=")
    if key.strip() != "mass" or not value:
        raise argparse.ArgumentTypeError(
            f"expected mass=+10% (only the mandible mass is supported), got {text!r}"
        )
    v = value.strip()
    try:
        rel = float(v[:-1]) / 100 if v.endswith("%") else float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected mass=+10%, got {text!r}") from None
    if not (np.isfinite(rel) and rel > -1.0):
        raise argparse.ArgumentTypeError(
            f"the mass change must be finite and above -100% (a positive mass), got {text!r}"
        )
    return rel


def cmd_simulate(args) -> int:
    """``rapm simulate``: closed-loop control of the chew into an output run."""
    from .outputs import OutputRun

    mech = _load_mechanism(args)
    _checked_distribution(args, mech)
    traj = _load_trajectory(args, mech)
    if traj.n_samples < 2:
        raise RapmError(
            f"{traj.source}: simulate needs at least 2 samples (the control period), "
            f"got {traj.n_samples}"
        )
    if args.duration is not None:
        n = int(np.searchsorted(traj.t, traj.t[0] + args.duration, side="right"))
        traj = traj.slice(0, max(n, 2))
    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="simulate") as run:
        _simulate(args, mech, traj, run)
        run.finish(
            {
                "command": "simulate",
                "samples": int(traj.n_samples),
                "model_error_mass": args.model_error,
                "encoder_bits": args.encoder_bits,
                "noise_rad": args.noise,
                "seed": args.seed,
                "controller": args.controller,
                "distribution": args.distribution,
            }
        )
    return 0


def _simulate(args, mech, traj, run) -> None:
    from . import plots
    from . import simulation as S
    from .io import atomic_write_text, csv_text
    from .outputs import write_json
    from .viz import RapmViewer

    dt = float(np.median(np.diff(traj.t)))
    if not np.allclose(np.diff(traj.t), dt, rtol=1e-6, atol=1e-12):
        raise RapmError(
            f"{traj.source}: simulate needs a uniformly sampled trajectory (the control period)"
        )
    model = S.with_model_error(mech, args.model_error) if args.model_error else mech
    encoders = S.Encoders(bits=args.encoder_bits, sigma=args.noise, seed=args.seed)
    plant = S.LeanPlant(mech) if args.plant == "lean" else S.Plant(mech)
    controllers = {
        "computed-torque": lambda: S.ComputedTorque(
            model,
            distribution=args.distribution,
            distribution_options=_distribution_options(args),
            hold=dt,
        ),
        "pd": lambda: S.PDOnly(),
    }
    chosen = list(controllers) if args.controller == "both" else [args.controller]
    results = {}
    for name in chosen:
        results[name] = S.simulate(
            plant,
            controllers[name](),
            traj,
            dt=dt,
            encoders=encoders,
            progress=Progress(f"simulate {name}", args.quiet),
        )
    run.clear()
    out = run.path
    summary = {
        "mechanism": {"file": mech.source, "sha256": mech.sha256},
        "samples": int(traj.n_samples),
        "control_period_s": dt,
        "model_error_mass": args.model_error,
        "encoders": {"bits": args.encoder_bits, "noise_rad": args.noise, "seed": args.seed},
        "velocity_filter_hz": 40.0,
        "plant": args.plant,
        "max_constraint_residual_m": max(r.max_constraint_residual for r in results.values()),
        "tracking": {k: r.tracking() for k, r in results.items()},
    }
    if len(results) == 2:
        ct, pd = (results[k].tracking()["incisor_rms_m"] for k in ("computed-torque", "pd"))
        summary["pd_over_computed_torque_incisor_rms"] = pd / ct
    write_json(out / "simulation.json", summary)
    names = list(mech.chain_names)
    for k, r in results.items():
        cols = ["t", "X", "Y", "alpha", "beta", "X_ref", "Y_ref", "alpha_ref", "beta_ref"] + [
            f"tau_{c}" for c in names
        ]
        data = [r.t, r.x, r.x_ref, r.tau]
        if r.hkp_force is not None:
            cols += ["hkp_left", "hkp_right"]
            data.append(r.hkp_force)
        atomic_write_text(out / f"simulation_{k}.csv", csv_text(cols, data))
    plots.plot_tracking(out / "tracking.png", results)
    first = results[chosen[0]]
    plots.plot_torques(
        out / "torques.png",
        first.t,
        {f"{k}: applied torques": r.tau for k, r in results.items()},
        names,
    )
    if first.hkp_force is not None:
        plots.plot_hkp(out / "hkp_forces.png", first.t, first.hkp_force)
    step = max(1, int(round(1.0 / (25.0 * dt))))
    with RapmViewer(mech) as viewer:
        viewer.add_reference()
        viewer.show(first.x[0])
        viewer.animate(first.x[::step], fps=25.0, repetitions=1000, q_reference=first.x_ref[::step])
        atomic_write_text(out / "simulation.html", viewer.static_html())
    lines = [
        f"{'controller':<18}{'incisor rms (mm)':>18}{'incisor max (mm)':>18}{'max |q err|':>14}"
    ]
    for k, r in results.items():
        tr = r.tracking()
        lines.append(
            f"{k:<18}{tr['incisor_rms_m'] * 1e3:>18.5f}{tr['incisor_max_m'] * 1e3:>18.5f}"
            f"{max(tr['q_max']):>14.3e}"
        )
    if "pd_over_computed_torque_incisor_rms" in summary:
        lines.append(
            "PD-only / computed torque (incisor RMS): "
            f"{summary['pd_over_computed_torque_incisor_rms']:.1f}"
        )
    lines.append(
        f"largest constraint residual in the plant: {summary['max_constraint_residual_m']:.1e} m"
    )
    _say(
        args, *lines, f"results in {out}/ (simulation.html: simulated motion beside the reference)"
    )


def cmd_check(args) -> int:
    """``rapm check``: validate a mechanism file, print its workspace summary."""
    from . import kinematics as K
    from .trajectory import reference_trajectory

    mech = _load_mechanism(args)
    traj = reference_trajectory()
    m = K.ee_motion(mech, traj.q, traj.qd, traj.qdd)
    ck = K.chain_kinematics(mech, m)
    inc = K.point_position(m, mech.end_effector.incisor)
    lines = [
        f"{mech.source}: valid ({mech.n_chains} chains, sha256 {mech.sha256[:16]})",
        f"workspace over the reference chew ({traj.n_samples} samples):",
        f"  parasitic Z [{m.x6[:, 2].min() * 1e3:.3f}, {m.x6[:, 2].max() * 1e3:.3f}] mm, "
        f"gamma [{np.degrees(m.x6[:, 5].min()):.3f}, {np.degrees(m.x6[:, 5].max()):.3f}] deg",
        "  incisor range "
        + ", ".join(f"{a} {np.ptp(inc[:, k]) * 1e3:.2f} mm" for k, a in enumerate("xyz")),
        f"  cond(J_EE) max {np.linalg.cond(ck.J_EE).max():.2f}, "
        f"cond(J_theta1) max {np.linalg.cond(ck.J_theta1).max():.2f}"
        f" (limit {K.COND_LIMIT:.0e})",
        f"  {'chain':<14}{'crank min':>11}{'crank max':>11}{'|rate| max':>12}  (deg, deg/s)",
    ]
    for k, name in enumerate(mech.chain_names):
        th = np.degrees(ck.theta[:, k])
        lines.append(
            f"  {name:<14}{th.min():>11.3f}{th.max():>11.3f}"
            f"{np.degrees(np.abs(ck.theta_d[:, k]).max()):>12.2f}"
        )
    _say(args, *lines)
    return 0


def cmd_urdf(args) -> int:
    """``rapm urdf``: write the URDF tree (an existing file needs ``--force``)."""
    from .outputs import check_output_file
    from .urdf import write_urdf

    out = check_output_file(args.out, args.force)
    mech = _load_mechanism(args)
    _say(args, str(write_urdf(mech, out)))
    return 0


def _frame_step(traj, fps: float) -> int:
    """Every how many samples a frame is drawn at ``fps`` (1 for a single pose)."""
    if traj.n_samples < 2:
        return 1
    return max(1, int(round(1.0 / (fps * float(np.median(np.diff(traj.t)))))))


def cmd_view(args) -> int:
    """``rapm view``: a live meshcat viewer; the server lives as long as the command."""
    from .viz import RapmViewer, start_detached_server

    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    _check_workspace(mech, traj)
    step = _frame_step(traj, args.fps)
    if args.no_wait:
        # the server must outlive this command: our own, in its own session, stopped by its pid
        proc, zmq_url, _ = start_detached_server()
        try:
            viewer = RapmViewer(mech, zmq_url=zmq_url)
            viewer.show(traj.q[0])
            viewer.animate(traj.q[::step], fps=args.fps, repetitions=1000)
        except BaseException:
            proc.terminate()
            raise
        print(f"meshcat viewer: {viewer.url}", flush=True)
        _say(
            args,
            f"the meshcat server (pid {proc.pid}) keeps running; stop it with: kill {proc.pid}",
        )
        return 0
    viewer = RapmViewer(mech)
    try:
        viewer.show(traj.q[0])
        viewer.animate(traj.q[::step], fps=args.fps, repetitions=1000)
        print(f"meshcat viewer: {viewer.url}", flush=True)
        print("press Ctrl-C to stop", flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.close()  # also on SIGTERM (raised as Terminated): no orphaned server


def cmd_animate(args) -> int:
    """``rapm animate``: a self-contained HTML animation."""
    from .io import atomic_write_text
    from .outputs import check_output_file
    from .viz import RapmViewer

    out = check_output_file(args.html, args.force)
    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    _check_workspace(mech, traj)
    step = _frame_step(traj, args.fps)
    with RapmViewer(mech) as viewer:
        viewer.show(traj.q[0])
        viewer.animate(traj.q[::step], fps=args.fps, repetitions=1000)
        html = viewer.static_html()
    atomic_write_text(out, html)
    _say(
        args,
        f"{out}: {len(traj.q[::step])} frames at {args.fps:g} fps "
        f"({len(html) / 1e6:.1f} MB, self-contained)",
    )
    return 0


def cmd_bench(args) -> int:
    """``rapm bench``: the benchmark (an existing report needs ``--force``)."""
    from .benchmark import main as bench_main
    from .outputs import check_output_file

    out = check_output_file(args.json or "benchmark.json", args.force)
    return bench_main(
        (["--smoke"] if args.smoke else [])
        + ["--json", str(out)]
        + (["--quiet"] if args.quiet else [])
    )


def _distribution_arguments(p) -> None:
    from .distribution import STRATEGIES

    p.add_argument(
        "--distribution",
        choices=STRATEGIES,
        default="min-norm",
        help="how the redundant torques are chosen (default: min-norm, Eq. 38)",
    )
    p.add_argument(
        "--torque-limit",
        type=_floats,
        help="N*m, one value or six (bounded, min-hkp-load); "
        "default: torque_limit of the mechanism file",
    )
    p.add_argument("--weights", type=_floats, help="six positive torque weights (weighted)")
    p.add_argument(
        "--margin", type=_finite, help="N, smallest HKP normal force (compressive-hkp; default 0)"
    )
    p.add_argument(
        "--fallback",
        action="store_true",
        help="keep the minimum-norm torques at infeasible samples and flag them instead of failing",
    )


def _smoothing(text: str):
    if text.strip().lower() == "gcv":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'gcv' or a number >= 0, got {text!r}") from None
    if not (np.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"expected 'gcv' or a finite number >= 0, got {text!r}")
    return value


# ---------------------------------------------------------------------------------------
def _sub(sub, name, help, example, func):
    p = sub.add_parser(
        name,
        help=help,
        description=f"{help[0].upper()}{help[1:]}.\n\nexample:\n  {example}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    """The ``rapm`` argument parser with every subcommand."""
    p = argparse.ArgumentParser(
        prog="rapm",
        description="Dynamics of the redundantly actuated chewing robot (6 RSS chains + 2 HKPs).",
    )
    p.add_argument("--version", action="version", version=f"rapm-pin {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = _sub(
        sub,
        "demo",
        "run the main job on the packaged reference model: the reference chew through DeNOC, "
        "Pinocchio and Lagrange for the RAPM and the 6RSS",
        "rapm demo --out results",
        cmd_demo,
    )
    d.add_argument("--out", default="results", help="output directory (default: results)")
    d.add_argument(
        "--force",
        action="store_true",
        help="replace the files of a previous run (listed in its manifest.json)",
    )
    d.add_argument(
        "--force-all",
        action="store_true",
        help="remove every file of a non-empty output directory, also files no manifest lists",
    )

    s = _sub(
        sub,
        "solve",
        "solve the inverse dynamics of a mechanism along a trajectory",
        "rapm solve --mechanism models/rapm_reference.toml --trajectory chew.csv --out out",
        cmd_solve,
    )
    s.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    s.add_argument(
        "--trajectory", help="task trajectory CSV: t,X,Y,alpha,beta[,X_d..,X_dd..][,Fx,Fy,Fz]"
    )
    s.add_argument(
        "--incisor", help="incisor path CSV: t,x,y,z[,Fx,Fy,Fz] (turned into q_EE by min-norm IK)"
    )
    s.add_argument("--method", choices=("denoc", "lagrange", "pinocchio"), default="denoc")
    s.add_argument(
        "--counterpart",
        action="store_true",
        help="solve the 6RSS counterpart on the same 6-D motion",
    )
    s.add_argument("--format", choices=("csv", "npz", "both"), default="both")
    s.add_argument(
        "--smoothing",
        type=_smoothing,
        default=0.0,
        help="derivative estimate for CSVs without derivatives: 0 = interpolating quintic spline "
        "(exact data, default), 'gcv' = smoothing spline with the penalty by cross-validation "
        "(measured data), or a penalty > 0",
    )
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument(
        "--force",
        action="store_true",
        help="replace the files of a previous run (listed in its manifest.json)",
    )
    s.add_argument(
        "--force-all",
        action="store_true",
        help="remove every file of a non-empty output directory, also files no manifest lists",
    )
    s.add_argument(
        "--check-methods",
        action="store_true",
        help="also solve with the other two methods; their largest differences go into "
        "summary.json",
    )
    s.add_argument(
        "--sanity-factor",
        type=_sanity,
        default=SANITY_FACTOR_DEFAULT,
        help="fail where a torque or HKP force exceeds this many static scales (rapm_pin.sanity; "
        "default %(default)g, inf: no bound)",
    )
    _distribution_arguments(s)
    s.add_argument(
        "--allow-near-singular",
        action="store_true",
        help=f"warn instead of failing where cond(J_EE) or cond(J_theta1) >= {1e4:.0e} "
        "(samples are listed)",
    )

    c = _sub(
        sub,
        "compare",
        "reproduce Table 1: RAPM vs 6RSS (NOC factors, time, F, ratio) with plots",
        "rapm compare --out table1",
        cmd_compare,
    )
    c.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    c.add_argument("--trajectory", help="task trajectory CSV (default: the reference chew)")
    c.add_argument("--out", default="results/table1", help="output directory")
    c.add_argument(
        "--force",
        action="store_true",
        help="replace the files of a previous run (listed in its manifest.json)",
    )
    c.add_argument(
        "--force-all",
        action="store_true",
        help="remove every file of a non-empty output directory, also files no manifest lists",
    )
    c.add_argument(
        "--distributions",
        action="store_true",
        help="compare the torque distributions instead (peak torque, F, HKP loads) with a plot",
    )
    _distribution_arguments(c)

    k = _sub(
        sub,
        "check",
        "validate a mechanism file and print its workspace summary",
        "rapm check models/rapm_reference.toml",
        cmd_check,
    )
    k.add_argument("mechanism", help="mechanism TOML file")

    u = _sub(
        sub,
        "urdf",
        "generate the URDF kinematic tree of a mechanism file",
        "rapm urdf models/rapm_reference.toml -o rapm.urdf",
        cmd_urdf,
    )
    u.add_argument("mechanism", help="mechanism TOML file")
    u.add_argument("-o", "--out", required=True, help="output URDF file")
    u.add_argument("--force", action="store_true", help="overwrite an existing file")

    v = _sub(
        sub,
        "view",
        "open a live meshcat viewer of the chew (prints its URL)",
        "rapm view",
        cmd_view,
    )
    v.add_argument("--mechanism")
    v.add_argument("--trajectory")
    v.add_argument("--fps", type=_positive, default=30.0, help="frames per second (> 0)")
    v.add_argument(
        "--no-wait",
        action="store_true",
        help="exit after printing the URL, leaving the meshcat server running (its pid is printed)",
    )

    a = _sub(
        sub,
        "animate",
        "write a self-contained HTML animation of the chew",
        "rapm animate --html chew.html",
        cmd_animate,
    )
    a.add_argument("--mechanism")
    a.add_argument("--trajectory")
    a.add_argument("--html", required=True, help="output HTML file")
    a.add_argument("--fps", type=_positive, default=25.0, help="frames per second (> 0)")
    a.add_argument("--force", action="store_true", help="overwrite an existing file")

    m = _sub(
        sub,
        "simulate",
        "simulate joint-space control of the chew: computed torque from encoder angles vs "
        "PD only, with model error and encoder noise",
        "rapm simulate --duration 1 --model-error mass=+10% --noise 2e-5 --out sim",
        cmd_simulate,
    )
    m.add_argument("--mechanism", help="the plant (default: the packaged reference)")
    m.add_argument("--trajectory", help="reference trajectory CSV (default: the reference chew)")
    m.add_argument(
        "--duration", type=_positive, help="simulate only the first DURATION seconds (> 0)"
    )
    m.add_argument(
        "--model-error",
        type=_model_error,
        default=0.0,
        metavar="mass=+10%",
        help="error of the controller's model: relative mandible mass (and inertia) change",
    )
    m.add_argument(
        "--noise", type=_non_negative, default=0.0, help="encoder noise, standard deviation (rad)"
    )
    m.add_argument(
        "--encoder-bits",
        type=_encoder_bits,
        default=17,
        help="encoder resolution, counts = 2^bits per turn "
        f"({ENCODER_BITS[0]} to {ENCODER_BITS[1]})",
    )
    m.add_argument("--seed", type=int, default=0, help="noise seed")
    m.add_argument("--controller", choices=("both", "computed-torque", "pd"), default="both")
    m.add_argument("--plant", choices=("lean", "pinocchio"), default="lean",
                   help="forward dynamics of the plant: lean = the compiled DeNOC in task coordinates "
                        "(fast); pinocchio = the constrained Pinocchio tree (independent of the controller's model)")
    _distribution_arguments(m)
    m.add_argument("--out", required=True, help="output directory")
    m.add_argument(
        "--force",
        action="store_true",
        help="replace the files of a previous run (listed in its manifest.json)",
    )
    m.add_argument(
        "--force-all",
        action="store_true",
        help="remove every file of a non-empty output directory, also files no manifest lists",
    )

    b = _sub(
        sub,
        "bench",
        "time every method on the reference chew at 1 kHz, as ratios to one pin.rnea call",
        "rapm bench --json benchmark.json",
        cmd_bench,
    )
    b.add_argument("--smoke", action="store_true", help="a few samples only")
    b.add_argument("--json", help="report file (default: benchmark.json)")
    b.add_argument("--force", action="store_true", help="overwrite an existing report file")
    return p


class Terminated(BaseException):
    """SIGTERM as an exception.

    Raised in the main thread so that every ``finally`` (temporary files, output
    rollback, the meshcat server) runs as for Ctrl-C.
    """


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rapm`` command line; returns the exit status (2: bad input, 130/143: signal)."""
    import signal
    import threading

    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return args.func(args)
    except (RapmError, OSError) as exc:
        print(f"rapm {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rapm: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("rapm: terminated", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split("\n")).strip()


if __name__ == "__main__":
    sys.exit(main())
