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


class Progress:
    """``progress(done, total)`` callback printing to stderr (a bar on a terminal, a line per
    quarter otherwise); silent with ``quiet``."""

    def __init__(self, label: str, quiet: bool = False):
        self.label, self.quiet = label, quiet
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        self._last_quarter = -1

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        frac = done / max(total, 1)
        if self.tty:
            bar = "#" * int(30 * frac)
            end = "\n" if done >= total else ""
            sys.stderr.write(f"\r{self.label:<24} [{bar:<30}] {done}/{total} {time.perf_counter() - self.start:6.2f} s{end}")
            sys.stderr.flush()
        else:
            quarter = int(4 * frac)
            if quarter != self._last_quarter and (quarter > 0 or done >= total):
                self._last_quarter = quarter
                sys.stderr.write(f"{self.label}: {done}/{total} samples ({time.perf_counter() - self.start:.2f} s)\n")


def _say(args, *lines: str) -> None:
    if not getattr(args, "quiet", False):
        print(*lines, sep="\n")


# ---------------------------------------------------------------------------------------
# loading inputs (all validation happens before any output is written)
# ---------------------------------------------------------------------------------------
def _load_mechanism(args):
    from .mechanism import load_mechanism

    return load_mechanism(getattr(args, "mechanism", None))


def _load_trajectory(args, mech):
    from .trajectory import incisor_to_task, read_incisor_csv, read_trajectory_csv, reference_trajectory

    traj_path = getattr(args, "trajectory", None)
    incisor = getattr(args, "incisor", None)
    smoothing = getattr(args, "smoothing", 0.0)
    if traj_path and incisor:
        raise RapmError("give either --trajectory or --incisor, not both")
    if incisor:
        t, p, f = read_incisor_csv(incisor)
        return incisor_to_task(mech, t, p, f, source=str(incisor))
    if traj_path:
        return read_trajectory_csv(traj_path, smoothing=smoothing)
    return reference_trajectory()


# ---------------------------------------------------------------------------------------
# subcommands
# ---------------------------------------------------------------------------------------
def cmd_solve(args) -> int:
    from .outputs import check_output_dir, prepare_output_dir, write_solution
    from .solve import inverse_dynamics, task_motion_6d

    check_output_dir(Path(args.out), args.force)
    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    label = f"{args.method} {'6RSS' if args.counterpart else 'RAPM'}"
    import warnings

    from .errors import NearSingularWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NearSingularWarning)
        sol = inverse_dynamics(mech, traj, args.method, counterpart=args.counterpart,
                               progress=Progress(label, args.quiet), allow_near_singular=args.allow_near_singular,
                               distribution=args.distribution, distribution_options=_distribution_options(args))
        # a second method for the differences plot: DeNOC, or Lagrange when DeNOC was asked
        ref_method = "lagrange" if args.method == "denoc" else "denoc"
        ref = inverse_dynamics(mech, traj, ref_method, counterpart=args.counterpart,
                               progress=Progress(f"{ref_method} (check)", args.quiet),
                               allow_near_singular=args.allow_near_singular)
    near_singular = sorted({str(w.message) for w in caught if issubclass(w.category, NearSingularWarning)})
    for msg in near_singular:
        print(f"rapm solve: warning: {msg}", file=sys.stderr)
    out = prepare_output_dir(Path(args.out), args.force)
    x6, _, _ = task_motion_6d(mech, traj)
    settings = dict(command="solve", method=args.method, counterpart=args.counterpart, format=args.format,
                    trajectory=str(args.trajectory or args.incisor or "reference"), smoothing=args.smoothing,
                    check_method=ref_method, allow_near_singular=args.allow_near_singular,
                    near_singular_warnings=near_singular, distribution=args.distribution,
                    distribution_options={k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                          for k, v in _distribution_options(args).items()},
                    infeasible_samples=(np.nonzero(sol.extras["infeasible"])[0].tolist()
                                        if "infeasible" in sol.extras else []))
    write_solution(out, sol, mech, traj, x6, settings, args.format)
    _plots(out, mech, traj, x6, {label: sol}, sol, {f"{ref_method} - {args.method}": ref})
    diff = float(np.max(np.abs(ref.tau - sol.tau)))
    _say(args, f"{label}: {traj.n_samples} samples in {sol.elapsed:.3f} s, F = {sol.F:.6g} N*m",
         f"max |tau_{ref_method} - tau_{args.method}| = {diff:.3e} N*m", f"results in {out}/")
    return 0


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
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _plots(out: Path, mech, traj, x6, torque_series: dict, reference, others: dict) -> None:
    from . import plots

    names = mech.chain_names
    plots.plot_torques(out / "torques.png", traj.t, {k: s.tau for k, s in torque_series.items()}, names)
    plots.plot_differences(out / "method_differences.png", traj.t, reference.tau,
                           {k: s.tau for k, s in others.items()}, names)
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
            sols[(m, kind)] = inverse_dynamics(mech, traj, m, counterpart=(kind == "6RSS"),
                                               progress=Progress(f"{m} {kind}", args.quiet))
    return sols


def _table1(sols, methods) -> list[str]:
    F_r, F_6 = sols[("denoc", "RAPM")].F, sols[("denoc", "6RSS")].F
    w = 14
    lines = [f"{'':<34}{'RAPM':>{w}}{'6RSS':>{w}}",
             f"{'matrices in the NOC':<34}{NOC_FACTORS['RAPM']:>{w}}{NOC_FACTORS['6RSS']:>{w}}"]
    for m in methods:
        a, b = sols[(m, "RAPM")].elapsed, sols[(m, "6RSS")].elapsed
        lines.append(f"{'time, ' + m + ' (s)':<34}{a:>{w}.4f}{b:>{w}.4f}")
    lines.append(f"{'F (N*m), Eq. (39)':<34}{F_r:>{w}.6f}{F_6:>{w}.6f}")
    lines.append(f"{'F_6RSS / F_RAPM':<34}{F_6 / F_r:>{w}.4f}")
    lines.append(f"{'(paper: 22.709 s / 2.526 s, F 0.1985 / 0.2727 N*m, ratio 1.37)':<34}")
    return lines


def cmd_demo(args) -> int:
    from . import plots
    from .mechanism import load_mechanism
    from .outputs import prepare_output_dir, write_json, write_npz, write_solution
    from .solve import task_motion_6d
    from .trajectory import reference_trajectory

    out = prepare_output_dir(Path(args.out), args.force)
    mech = load_mechanism()
    traj = reference_trajectory()
    methods = ("denoc", "pinocchio", "lagrange")
    sols = _run_all(args, mech, traj, methods)
    x6, _, _ = task_motion_6d(mech, traj)
    lines = ["", f"Reference chew: {traj.n_samples} samples over {traj.t[-1]:.1f} s, mechanism {Path(mech.source).name}",
             "", *_table1(sols, methods), "", "Largest differences from DeNOC (max |difference| / max |DeNOC|):"]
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
        lines.append(f"{name:<20}{np.abs(rapm.tau[:, k]).max():>10.4f}{np.abs(six.tau[:, k]).max():>10.4f}")
    lines += ["", "HKP normal forces (N, + along n): "
              + ", ".join(f"{side} [{rapm.hkp_force[:, j].min():.3f}, {rapm.hkp_force[:, j].max():.3f}]"
                          for j, side in enumerate(("left", "right")))]
    settings = dict(command="demo", trajectory="reference")
    write_solution(out, rapm, mech, traj, x6, settings)
    write_solution(out / "6rss", six, mech, traj, x6, settings)
    table = {
        "noc_factors": NOC_FACTORS,
        "time_s": {f"{m}/{k}": sols[(m, k)].elapsed for m in methods for k in ("RAPM", "6RSS")},
        "F": {"RAPM": rapm.F, "6RSS": six.F}, "F_ratio": six.F / rapm.F,
        "paper": {"time_s": {"RAPM": 22.709, "6RSS": 2.526}, "F": {"RAPM": 0.1985, "6RSS": 0.2727}, "F_ratio": 1.37},
        "differences_from_denoc": diffs,
    }
    write_json(out / "comparison.json", table)  # holds the timings of Table 1
    write_npz(out / "comparison.npz", {f"tau_{m}_{k.lower()}": sols[(m, k)].tau for m in methods for k in ("RAPM", "6RSS")}
              | {"t": traj.t, "hkp_denoc": rapm.hkp_force, "hkp_pinocchio": sols[("pinocchio", "RAPM")].hkp_force,
                 "hkp_lagrange": sols[("lagrange", "RAPM")].hkp_force})
    _plots(out, mech, traj, x6, {"RAPM (DeNOC, minimum norm)": rapm, "6RSS counterpart (DeNOC)": six}, rapm,
           {f"{m} - DeNOC, RAPM": sols[(m, "RAPM")] for m in methods[1:]})
    plots.plot_differences(out / "6rss" / "method_differences.png", traj.t, six.tau,
                           {f"{m} - DeNOC, 6RSS": sols[(m, "6RSS")].tau for m in methods[1:]}, mech.chain_names)
    lines += ["", f"results in {out}/"]
    _say(args, *lines)
    return 0


def cmd_compare(args) -> int:
    from . import plots
    from .mechanism import load_mechanism
    from .outputs import check_output_dir, prepare_output_dir, write_json
    from .trajectory import reference_trajectory

    check_output_dir(Path(args.out), args.force)
    mech = load_mechanism(args.mechanism)
    traj = _load_trajectory(args, mech) if args.trajectory else reference_trajectory()
    if args.distributions:
        return _compare_distributions(args, mech, traj)
    methods = ("denoc", "lagrange")
    sols = _run_all(args, mech, traj, methods)
    out = prepare_output_dir(Path(args.out), args.force)
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    plots.plot_torques(out / "table1_torques.png", traj.t, {"RAPM (DeNOC)": rapm.tau, "6RSS (DeNOC)": six.tau},
                       mech.chain_names)
    plots.plot_differences(out / "table1_denoc_lagrange.png", traj.t, rapm.tau,
                           {"Lagrange - DeNOC, RAPM": sols[("lagrange", "RAPM")].tau}, mech.chain_names)
    write_json(out / "table1.json", {
        "noc_factors": NOC_FACTORS,
        "time_s": {f"{m}/{k}": sols[(m, k)].elapsed for m in methods for k in ("RAPM", "6RSS")},
        "F": {"RAPM": rapm.F, "6RSS": six.F}, "F_ratio": six.F / rapm.F,
        "max_abs_denoc_minus_lagrange": {k: float(np.max(np.abs(sols[("denoc", k)].tau - sols[("lagrange", k)].tau)))
                                         for k in ("RAPM", "6RSS")},
    })
    _say(args, *_table1(sols, methods), f"results in {out}/")
    return 0


def _compare_distributions(args, mech, traj) -> int:
    from . import plots
    from .distribution import STRATEGIES
    from .outputs import prepare_output_dir, write_json
    from .solve import inverse_dynamics

    opts = _distribution_options(args)
    limit = opts.get("torque_limit", mech.torque_limits)
    rows, sols = {}, {}
    for strategy in STRATEGIES:
        if strategy in ("bounded", "min-hkp-load") and limit is None:
            rows[strategy] = {"skipped": "needs torque limits (--torque-limit or torque_limit in the file)"}
            continue
        o = {k: v for k, v in opts.items() if k != "torque_limit"} | ({"torque_limit": limit} if limit is not None else {})
        o = {k: v for k, v in o.items() if (k != "weights" or strategy == "weighted")}
        sol = inverse_dynamics(mech, traj, distribution=strategy, distribution_options=o,
                               progress=Progress(strategy, args.quiet))
        sols[strategy] = sol
        flags = sol.extras.get("infeasible")
        rows[strategy] = {
            "F": sol.F, "peak_abs_torque": float(np.abs(sol.tau).max()),
            "hkp_min": float(sol.hkp_force.min()), "hkp_max": float(sol.hkp_force.max()),
            "hkp_rms": float(np.sqrt(np.mean(sol.hkp_force**2))),
            "infeasible_samples": int(flags.sum()) if flags is not None else 0,
        }
    out = prepare_output_dir(Path(args.out), args.force)
    write_json(out / "distributions.json", {"options": {k: (list(v) if isinstance(v, (list, np.ndarray)) else v)
                                                         for k, v in opts.items()}, "strategies": rows})
    plots.plot_distributions(out / "distributions.png", traj.t, sols)
    w = 12
    lines = [f"{'strategy':<17}{'F (N*m)':>{w}}{'peak |tau|':>{w}}{'HKP min':>{w}}{'HKP max':>{w}}{'HKP rms':>{w}}{'flagged':>9}"]
    for strategy, r in rows.items():
        if "skipped" in r:
            lines.append(f"{strategy:<17}  skipped: {r['skipped']}")
            continue
        lines.append(f"{strategy:<17}{r['F']:>{w}.5f}{r['peak_abs_torque']:>{w}.4f}{r['hkp_min']:>{w}.3f}"
                     f"{r['hkp_max']:>{w}.3f}{r['hkp_rms']:>{w}.3f}{r['infeasible_samples']:>9}")
    _say(args, *lines, f"results in {out}/")
    return 0


def _model_error(text: str) -> float:
    """``mass=+10%`` -> 0.10 (relative change of the controller's mandible mass)."""
    key, _, value = text.partition("=")
    if key.strip() != "mass" or not value:
        raise argparse.ArgumentTypeError(f"expected mass=+10% (only the mandible mass is supported), got {text!r}")
    v = value.strip()
    try:
        return float(v[:-1]) / 100 if v.endswith("%") else float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected mass=+10%, got {text!r}") from None


def cmd_simulate(args) -> int:
    from . import plots
    from . import simulation as S
    from .io import atomic_write_text
    from .io import csv_text
    from .outputs import check_output_dir, prepare_output_dir, write_json
    from .viz import RapmViewer

    check_output_dir(Path(args.out), args.force)
    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    if args.duration is not None:
        n = int(np.searchsorted(traj.t, traj.t[0] + args.duration, side="right"))
        traj = traj.slice(0, max(n, 2))
    dt = float(np.median(np.diff(traj.t)))
    if not np.allclose(np.diff(traj.t), dt, rtol=1e-6, atol=1e-12):
        raise RapmError(f"{traj.source}: simulate needs a uniformly sampled trajectory (the control period)")
    model = S.with_model_error(mech, args.model_error) if args.model_error else mech
    encoders = S.Encoders(bits=args.encoder_bits, sigma=args.noise, seed=args.seed)
    plant = S.LeanPlant(mech) if args.plant == "lean" else S.Plant(mech)
    controllers = {
        "computed-torque": lambda: S.ComputedTorque(model, distribution=args.distribution,
                                                    distribution_options=_distribution_options(args), hold=dt),
        "pd": lambda: S.PDOnly(),
    }
    chosen = list(controllers) if args.controller == "both" else [args.controller]
    results = {}
    for name in chosen:
        results[name] = S.simulate(plant, controllers[name](), traj, dt=dt, encoders=encoders,
                                   progress=Progress(f"simulate {name}", args.quiet))
    out = prepare_output_dir(Path(args.out), args.force)
    summary = {"mechanism": {"file": mech.source, "sha256": mech.sha256}, "samples": int(traj.n_samples),
               "control_period_s": dt, "model_error_mass": args.model_error,
               "encoders": {"bits": args.encoder_bits, "noise_rad": args.noise, "seed": args.seed},
               "velocity_filter_hz": 40.0, "plant": args.plant, "max_constraint_residual_m": max(r.max_constraint_residual for r in results.values()),
               "tracking": {k: r.tracking() for k, r in results.items()}}
    if len(results) == 2:
        ct, pd = (results[k].tracking()["incisor_rms_m"] for k in ("computed-torque", "pd"))
        summary["pd_over_computed_torque_incisor_rms"] = pd / ct
    write_json(out / "simulation.json", summary)
    names = list(mech.chain_names)
    for k, r in results.items():
        cols = ["t", "X", "Y", "alpha", "beta", "X_ref", "Y_ref", "alpha_ref", "beta_ref"] + [f"tau_{c}" for c in names]
        data = [r.t, r.x, r.x_ref, r.tau]
        if r.hkp_force is not None:
            cols += ["hkp_left", "hkp_right"]
            data.append(r.hkp_force)
        atomic_write_text(out / f"simulation_{k}.csv", csv_text(cols, data))
    plots.plot_tracking(out / "tracking.png", results)
    first = results[chosen[0]]
    plots.plot_torques(out / "torques.png", first.t, {f"{k}: applied torques": r.tau for k, r in results.items()}, names)
    if first.hkp_force is not None:
        plots.plot_hkp(out / "hkp_forces.png", first.t, first.hkp_force)
    step = max(1, int(round(1.0 / (25.0 * dt))))
    with RapmViewer(mech) as viewer:
        viewer.add_reference()
        viewer.show(first.x[0])
        viewer.animate(first.x[::step], fps=25.0, repetitions=1000, q_reference=first.x_ref[::step])
        atomic_write_text(out / "simulation.html", viewer.static_html())
    lines = [f"{'controller':<18}{'incisor rms (mm)':>18}{'incisor max (mm)':>18}{'max |q err|':>14}"]
    for k, r in results.items():
        tr = r.tracking()
        lines.append(f"{k:<18}{tr['incisor_rms_m'] * 1e3:>18.5f}{tr['incisor_max_m'] * 1e3:>18.5f}{max(tr['q_max']):>14.3e}")
    if "pd_over_computed_torque_incisor_rms" in summary:
        lines.append(f"PD-only / computed torque (incisor RMS): {summary['pd_over_computed_torque_incisor_rms']:.1f}")
    lines.append(f"largest constraint residual in the plant: {summary['max_constraint_residual_m']:.1e} m")
    _say(args, *lines, f"results in {out}/ (simulation.html: simulated motion beside the reference)")
    return 0


def cmd_check(args) -> int:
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
        "  incisor range " + ", ".join(f"{a} {np.ptp(inc[:, k]) * 1e3:.2f} mm" for k, a in enumerate("xyz")),
        f"  cond(J_EE) max {np.linalg.cond(ck.J_EE).max():.2f}, cond(J_theta1) max {np.linalg.cond(ck.J_theta1).max():.2f}"
        f" (limit {K.COND_LIMIT:.0e})",
        f"  {'chain':<14}{'crank min':>11}{'crank max':>11}{'|rate| max':>12}  (deg, deg/s)",
    ]
    for k, name in enumerate(mech.chain_names):
        th = np.degrees(ck.theta[:, k])
        lines.append(f"  {name:<14}{th.min():>11.3f}{th.max():>11.3f}{np.degrees(np.abs(ck.theta_d[:, k]).max()):>12.2f}")
    _say(args, *lines)
    return 0


def cmd_urdf(args) -> int:
    from .urdf import write_urdf

    mech = _load_mechanism(args)
    _say(args, str(write_urdf(mech, args.out)))
    return 0


def cmd_view(args) -> int:
    from .viz import RapmViewer

    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    viewer = RapmViewer(mech)
    try:
        step = max(1, int(round(1.0 / (args.fps * np.median(np.diff(traj.t))))))
        viewer.show(traj.q[0])
        viewer.animate(traj.q[::step], fps=args.fps, repetitions=1000)
        print(f"meshcat viewer: {viewer.url}", flush=True)
        if args.no_wait:
            return 0
        print("press Ctrl-C to stop", flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.close()


def cmd_animate(args) -> int:
    from .io import atomic_write_text
    from .viz import RapmViewer

    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    out = Path(args.html)
    if out.exists() and not args.force:
        raise RapmError(f"{out}: exists (use --force to overwrite)")
    step = max(1, int(round(1.0 / (args.fps * np.median(np.diff(traj.t))))))
    with RapmViewer(mech) as viewer:
        viewer.show(traj.q[0])
        viewer.animate(traj.q[::step], fps=args.fps, repetitions=1000)
        html = viewer.static_html()
    atomic_write_text(out, html)
    _say(args, f"{out}: {len(traj.q[::step])} frames at {args.fps:g} fps ({len(html) / 1e6:.1f} MB, self-contained)")
    return 0


def cmd_bench(args) -> int:
    from .benchmark import main as bench_main

    return bench_main((["--smoke"] if args.smoke else []) + (["--json", args.json] if args.json else [])
                      + (["--quiet"] if args.quiet else []))


def _distribution_arguments(p) -> None:
    from .distribution import STRATEGIES

    p.add_argument("--distribution", choices=STRATEGIES, default="min-norm",
                   help="how the redundant torques are chosen (default: min-norm, Eq. 38)")
    p.add_argument("--torque-limit", type=_floats, help="N*m, one value or six (bounded, min-hkp-load); "
                   "default: torque_limit of the mechanism file")
    p.add_argument("--weights", type=_floats, help="six positive torque weights (weighted)")
    p.add_argument("--margin", type=float, help="N, smallest HKP normal force (compressive-hkp; default 0)")
    p.add_argument("--fallback", action="store_true",
                   help="keep the minimum-norm torques at infeasible samples and flag them instead of failing")


def _smoothing(text: str):
    if text.strip().lower() == "gcv":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'gcv' or a number >= 0, got {text!r}") from None
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"expected 'gcv' or a number >= 0, got {text!r}")
    return value


# ---------------------------------------------------------------------------------------
def _sub(sub, name, help, example, func):
    p = sub.add_parser(name, help=help, description=f"{help[0].upper()}{help[1:]}.\n\nexample:\n  {example}",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors")
    p.set_defaults(func=func)
    return p


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rapm",
        description="Dynamics of the redundantly actuated chewing robot (6 RSS chains + 2 HKPs).",
    )
    p.add_argument("--version", action="version", version=f"rapm-pin {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = _sub(sub, "demo", "run the main job on the packaged reference model: the reference chew through DeNOC, "
             "Pinocchio and Lagrange for the RAPM and the 6RSS", "rapm demo --out results", cmd_demo)
    d.add_argument("--out", default="results", help="output directory (default: results)")
    d.add_argument("--force", action="store_true", help="overwrite files in a non-empty output directory")

    s = _sub(sub, "solve", "solve the inverse dynamics of a mechanism along a trajectory",
             "rapm solve --mechanism models/rapm_reference.toml --trajectory chew.csv --out out", cmd_solve)
    s.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    s.add_argument("--trajectory", help="task trajectory CSV: t,X,Y,alpha,beta[,X_d..,X_dd..][,Fx,Fy,Fz]")
    s.add_argument("--incisor", help="incisor path CSV: t,x,y,z[,Fx,Fy,Fz] (turned into q_EE by min-norm IK)")
    s.add_argument("--method", choices=("denoc", "lagrange", "pinocchio"), default="denoc")
    s.add_argument("--counterpart", action="store_true", help="solve the 6RSS counterpart on the same 6-D motion")
    s.add_argument("--format", choices=("csv", "npz", "both"), default="both")
    s.add_argument("--smoothing", type=_smoothing, default=0.0,
                   help="derivative estimate for CSVs without derivatives: 0 = interpolating quintic spline "
                        "(exact data, default), 'gcv' = smoothing spline with the penalty by cross-validation "
                        "(measured data), or a penalty > 0")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--force", action="store_true", help="overwrite files in a non-empty output directory")
    _distribution_arguments(s)
    s.add_argument("--allow-near-singular", action="store_true",
                   help=f"warn instead of failing where cond(J_EE) or cond(J_theta1) >= {1e4:.0e} (samples are listed)")

    c = _sub(sub, "compare", "reproduce Table 1: RAPM vs 6RSS (NOC factors, time, F, ratio) with plots",
             "rapm compare --out table1", cmd_compare)
    c.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    c.add_argument("--trajectory", help="task trajectory CSV (default: the reference chew)")
    c.add_argument("--out", default="results/table1", help="output directory")
    c.add_argument("--force", action="store_true")
    c.add_argument("--distributions", action="store_true",
                   help="compare the torque distributions instead (peak torque, F, HKP loads) with a plot")
    _distribution_arguments(c)

    k = _sub(sub, "check", "validate a mechanism file and print its workspace summary",
             "rapm check models/rapm_reference.toml", cmd_check)
    k.add_argument("mechanism", help="mechanism TOML file")

    u = _sub(sub, "urdf", "generate the URDF kinematic tree of a mechanism file",
             "rapm urdf models/rapm_reference.toml -o rapm.urdf", cmd_urdf)
    u.add_argument("mechanism", help="mechanism TOML file")
    u.add_argument("-o", "--out", required=True, help="output URDF file")

    v = _sub(sub, "view", "open a live meshcat viewer of the chew (prints its URL)", "rapm view", cmd_view)
    v.add_argument("--mechanism")
    v.add_argument("--trajectory")
    v.add_argument("--fps", type=float, default=30.0)
    v.add_argument("--no-wait", action="store_true", help="exit after printing the URL")

    a = _sub(sub, "animate", "write a self-contained HTML animation of the chew",
             "rapm animate --html chew.html", cmd_animate)
    a.add_argument("--mechanism")
    a.add_argument("--trajectory")
    a.add_argument("--html", required=True, help="output HTML file")
    a.add_argument("--fps", type=float, default=25.0)
    a.add_argument("--force", action="store_true")

    m = _sub(sub, "simulate", "simulate joint-space control of the chew: computed torque from encoder angles vs "
             "PD only, with model error and encoder noise", "rapm simulate --duration 1 --model-error mass=+10% "
             "--noise 2e-5 --out sim", cmd_simulate)
    m.add_argument("--mechanism", help="the plant (default: the packaged reference)")
    m.add_argument("--trajectory", help="reference trajectory CSV (default: the reference chew)")
    m.add_argument("--duration", type=float, help="simulate only the first DURATION seconds")
    m.add_argument("--model-error", type=_model_error, default=0.0, metavar="mass=+10%",
                   help="error of the controller's model: relative mandible mass (and inertia) change")
    m.add_argument("--noise", type=float, default=0.0, help="encoder noise, standard deviation (rad)")
    m.add_argument("--encoder-bits", type=int, default=17, help="encoder resolution, counts = 2^bits per turn")
    m.add_argument("--seed", type=int, default=0, help="noise seed")
    m.add_argument("--controller", choices=("both", "computed-torque", "pd"), default="both")
    m.add_argument("--plant", choices=("lean", "pinocchio"), default="lean",
                   help="forward dynamics of the plant: lean = the compiled DeNOC in task coordinates "
                        "(fast); pinocchio = the constrained Pinocchio tree (independent of the controller's model)")
    _distribution_arguments(m)
    m.add_argument("--out", required=True, help="output directory")
    m.add_argument("--force", action="store_true")

    b = _sub(sub, "bench", "time every method on the reference chew at 1 kHz, as ratios to one pin.rnea call",
             "rapm bench --json benchmark.json", cmd_bench)
    b.add_argument("--smoke", action="store_true", help="a few samples only")
    b.add_argument("--json", help="report file (default: benchmark.json)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (RapmError, OSError) as exc:
        print(f"rapm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rapm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
