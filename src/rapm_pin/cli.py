"""The ``rapm`` command and its subcommands.

demo, solve, compare, check, urdf, mjcf, view, animate, simulate, excite, identify, bench. Each
``cmd_*`` parses, calls the library and prints: the reports come from ``rapm_pin.reports``, the
file layouts from ``rapm_pin.outputs``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Sequence

import numpy as np

from . import __version__, benchmark, physical, reports, solve
from .distribution import STRATEGIES
from .errors import IncisorRollWarning, IrregularSamplingWarning, OptionError, RapmError
from .io import atomic_write_text
from .joint_input import read_joints_trajectory
from .mechanism import kind_label, load_mechanism, reference_mechanism_path
from .outputs import (
    SOLUTION_FORMATS,
    OutputRun,
    check_inputs_outside,
    check_output_file,
    previous_command,
    write_demo,
    write_distributions,
    write_json,
    write_simulation,
    write_solve,
    write_surfaces,
    write_table1,
)
from .sanity import SANITY_FACTOR
from .trajectory import (
    check_workspace,
    incisor_to_task,
    read_incisor_csv,
    read_trajectory_csv,
    reference_trajectory,
)
from .urdf import write_urdf
from .validation import check_distribution


class Progress:
    """``progress(done, total)`` callback printing to stderr.

    A bar on a terminal, a line per quarter otherwise; silent with ``quiet``.

    Args:
        label: what is progressing (printed first).
        quiet: print nothing.
        unit: what ``done`` and ``total`` count (samples, arrays, plots).
    """

    def __init__(self, label: str, quiet: bool = False, unit: str = "samples"):  # noqa: D107
        self.label, self.quiet, self.unit = label, quiet, unit
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        self._last_quarter = -1

    def __call__(self, done: int, total: int) -> None:
        """Report progress.

        Args:
            done: samples done.
            total: samples in all.
        """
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
                    f"{self.label}: {done}/{total} {self.unit} "
                    f"({time.perf_counter() - self.start:.2f} s)\n"
                )


def _progress_for(args):
    """``label -> Progress`` for the library's report functions."""
    return lambda label, unit="samples": Progress(label, args.quiet, unit)


def _stage_messages(args):
    """``say(line)`` for the library's stage messages (stderr), or None with ``--quiet``."""
    return None if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))


def _say(args, *lines: str) -> None:
    if not getattr(args, "quiet", False):
        print(*lines, sep="\n")


def _warn(args, message: str) -> None:
    print(f"rapm {args.command}: warning: {message}", file=sys.stderr)


# ---------------------------------------------------------------------------------------
# loading inputs (all validation happens before any output is written)
# ---------------------------------------------------------------------------------------
def _load_mechanism(args):
    return load_mechanism(getattr(args, "mechanism", None))


def _load_trajectory(args, mech):
    traj_path = getattr(args, "trajectory", None)
    incisor = getattr(args, "incisor", None)
    joints = getattr(args, "joints", None)
    smoothing = getattr(args, "smoothing", 0.0)
    given = [name for name, v in (("--trajectory", traj_path), ("--incisor", incisor),
                                  ("--joints", joints)) if v]  # fmt: skip
    if len(given) > 1:
        raise RapmError(f"give one of --trajectory, --incisor, --joints, not {' and '.join(given)}")
    if getattr(args, "bite", None) and not joints:
        raise RapmError("--bite goes with --joints (the other inputs hold Fx,Fy,Fz columns)")
    if not given:
        return reference_trajectory()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IrregularSamplingWarning)
        if joints:
            traj = read_joints_trajectory(mech, joints, bite=args.bite, smoothing=smoothing)
        elif incisor:
            warnings.simplefilter("always", IncisorRollWarning)
            t, p, roll, f = read_incisor_csv(incisor, with_roll=True)
            traj = incisor_to_task(mech, t, p, f, source=str(incisor), roll=roll)
        else:
            traj = read_trajectory_csv(traj_path, smoothing=smoothing)
    for w in caught:
        if issubclass(w.category, (IrregularSamplingWarning, IncisorRollWarning)):
            _warn(args, str(w.message))
    return traj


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


def _checked_distribution(args, mech) -> dict:
    """The distribution options of the command line, validated before any work."""
    opts = _distribution_options(args)
    check_distribution("min-norm", opts, n_chains=mech.n_chains)  # values, whatever the strategy
    strategy = getattr(args, "distribution", "min-norm")
    if "weights" in opts and strategy != "weighted":  # never silently ignored
        raise OptionError(
            f"--weights applies to --distribution weighted only (got --distribution {strategy})"
        )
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
    """``rapm solve``: one method (``--check-methods``: all of them) into an output run."""
    mech = _load_mechanism(args)
    _checked_distribution(args, mech)
    traj = _load_trajectory(args, mech)
    label = f"{args.method} {kind_label(args.counterpart)}"
    options = _distribution_options(args)
    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="solve") as run:
        checked = reports.solve_checked(
            mech,
            traj,
            args.method,
            check_methods=args.check_methods,
            progress_for=_progress_for(args),
            counterpart=args.counterpart,
            allow_near_singular=args.allow_near_singular,
            distribution=args.distribution,
            distribution_options=options,
            sanity_factor=args.sanity_factor,
        )
        sol, checks, near_singular = checked.solution, checked.checks, checked.near_singular
        for msg in near_singular:
            _warn(args, msg)
        x6, _, _ = solve.task_motion_6d(mech, traj)
        differences = checked.differences
        settings = dict(
            command="solve",
            method=args.method,
            counterpart=args.counterpart,
            format=args.format,
            trajectory=str(args.trajectory or args.incisor or args.joints or "reference"),
            bite=None if args.bite is None else str(args.bite),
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
        run.clear()
        write_solve(
            run.path,
            label,
            sol,
            mech,
            traj,
            x6,
            settings,
            args.format,
            checks,
            differences,
            progress_for=_progress_for(args),
        )
        run.finish(settings)
    lines = reports.solve_lines(label, sol, traj.n_samples, differences)
    lines += reports.friction_lines(mech, traj, sol)
    _say(args, *lines, f"results in {run.path}/")
    for line in sol.physical_warnings():
        _warn(args, line)
    return 0


def cmd_demo(args) -> int:
    """``rapm demo``: the main job on the packaged reference model.

    A previous demo run in ``--out`` is replaced without ``--force`` (the quick start re-runs);
    any other content is refused as by every command.
    """
    again = previous_command(args.out) == "demo"
    if again:
        _say(args, f"replacing the previous demo run in {args.out}/")
    force = args.force or again
    with OutputRun(args.out, force=force, force_all=args.force_all, command="demo") as run:
        mech = load_mechanism()
        traj = reference_trajectory()
        methods = reports.DEMO_METHODS
        sols = reports.solve_both(mech, traj, methods, _progress_for(args))
        x6, _, _ = solve.task_motion_6d(mech, traj)
        run.clear()
        write_demo(run.path, mech, traj, x6, sols, methods)
        run.finish({"command": "demo", "trajectory": "reference"})
    _say(args, *reports.demo_lines(mech, traj, sols, methods), "", f"results in {run.path}/")
    for line in sols[(reports.REFERENCE_METHOD, "RAPM")].physical_warnings():
        _warn(args, line)
    return 0


def cmd_compare(args) -> int:
    """``rapm compare``: Table 1 (or ``--distributions``) into an output run."""
    mech = load_mechanism(args.mechanism)
    _checked_distribution(args, mech)
    traj = _load_trajectory(args, mech)
    options = _distribution_options(args)
    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="compare") as run:
        if args.surfaces:
            rows, sols, poses = reports.compare_surfaces(
                mech, traj, args.curvature, progress_for=_progress_for(args)
            )
            run.clear()
            write_surfaces(run.path, traj, rows, sols, poses)
            lines = reports.surfaces_lines(rows, mech.chain_names)
            physical_warnings = [
                f"{surface}: {line}"
                for surface, sol in sols.items()
                for line in sol.physical_warnings()
            ]
        elif args.distributions:
            rows, sols = reports.compare_distributions(mech, traj, options, _progress_for(args))
            run.clear()
            write_distributions(run.path, traj, reports.distributions_summary(options, rows), sols)
            lines = reports.distributions_lines(rows)
            physical_warnings = []  # the table lists each strategy's HKP minimum and peak
        else:
            sols = reports.solve_both(mech, traj, reports.TABLE1_METHODS, _progress_for(args))
            friction = reports.friction_table(mech, traj, sols)
            run.clear()
            write_table1(run.path, mech, traj, sols, friction)
            lines = reports.table1_lines(sols, reports.TABLE1_METHODS)
            lines += reports.friction_table_lines(friction)
            physical_warnings = [
                f"Table 1's RAPM: {line}" for line in sols[("denoc", "RAPM")].physical_warnings()
            ]
        run.finish(
            {
                "command": "compare",
                "distributions": args.distributions,
                "surfaces": args.surfaces,
                "trajectory": str(args.trajectory or "reference"),
                "distribution_options": _plain(options),
            }
        )
    _say(args, *lines, f"results in {run.path}/")
    for line in physical_warnings:
        _warn(args, line)
    return 0


def cmd_simulate(args) -> int:
    """``rapm simulate``: closed-loop control of the chew into an output run."""
    from . import simulation  # Pinocchio (the plant): loaded only by the command that needs it

    mech = _load_mechanism(args)
    _checked_distribution(args, mech)
    if args.ideal_sensing and (args.noise or args.encoder_bits is not None):
        raise RapmError("--ideal-sensing reads exact angles: give no --noise or --encoder-bits")
    if args.ideal_sensing and args.velocity_filter != 40.0:
        raise RapmError("--ideal-sensing reads exact rates: give no --velocity-filter")
    gains = simulation.Gains(
        **{k: v for k in ("kp", "kd", "pd_kp", "pd_kd") if (v := getattr(args, k)) is not None}
    )
    encoder_bits = 17 if args.encoder_bits is None else args.encoder_bits
    encoders = (
        None
        if args.ideal_sensing
        else simulation.Encoders(bits=encoder_bits, sigma=args.noise, seed=args.seed)
    )
    traj = simulation.reference_window(_load_trajectory(args, mech), args.duration)
    with OutputRun(args.out, force=args.force, force_all=args.force_all, command="simulate") as run:
        results = simulation.run_chew(
            mech,
            traj,
            controllers=simulation.CONTROLLERS if args.controller == "both" else (args.controller,),
            plant=simulation.plant_name(mech, args.plant),
            model_error=args.model_error,
            encoders=encoders,
            distribution=args.distribution,
            distribution_options=_distribution_options(args),
            progress=lambda name: Progress(f"simulate {name}", args.quiet),
            gains=gains,
            velocity_cutoff=args.velocity_filter,
        )
        dt = float(np.median(np.diff(traj.t)))
        summary = reports.simulation_summary(
            mech,
            results,
            samples=traj.n_samples,
            dt=dt,
            model_error=args.model_error,
            encoder_bits=encoder_bits,
            noise=args.noise,
            seed=args.seed,
            plant=simulation.plant_name(mech, args.plant),
            velocity_filter=args.velocity_filter,
            ideal_sensing=args.ideal_sensing,
            gains=gains.as_dict(),
        )
        run.clear()
        write_simulation(run.path, mech, results, summary, dt)
        run.finish(
            {
                "command": "simulate",
                "samples": int(traj.n_samples),
                "model_error_mass": args.model_error,
                "encoder_bits": None if args.ideal_sensing else encoder_bits,
                "noise_rad": args.noise,
                "ideal_sensing": args.ideal_sensing,
                "velocity_filter_hz": None if args.ideal_sensing else args.velocity_filter,
                "gains": gains.as_dict(),
                "seed": args.seed,
                "controller": args.controller,
                "distribution": args.distribution,
            }
        )
    _say(
        args,
        *reports.simulation_lines(summary),
        f"results in {run.path}/ (simulation.html: simulated motion beside the reference)",
    )
    for name, found in summary["physical"].items():
        lines = physical.warning_lines(
            found, traj.n_samples, args.distribution, suggest=name == "computed-torque"
        )
        for line in lines:
            _warn(args, f"{name}: {line}")
    return 0


def cmd_check(args) -> int:
    """``rapm check``: validate a mechanism file, print its workspace (``--plot``: draw it)."""
    out = check_output_file(args.plot, args.force) if args.plot else None
    mech, traj = _load_mechanism(args), reference_trajectory()
    lines = reports.workspace_lines(mech, traj)
    if out is not None:
        lines.append(f"figure of the HKP surfaces: {reports.workspace_figure(mech, traj, out)}")
    _say(args, *lines)
    return 0


def cmd_urdf(args) -> int:
    """``rapm urdf``: write the URDF tree (an existing file needs ``--force``)."""
    out = check_output_file(args.out, args.force)
    mech = _load_mechanism(args)
    _say(args, str(write_urdf(mech, out)))
    return 0


def cmd_mjcf(args) -> int:
    """``rapm mjcf``: write the closed-loop MJCF (an existing file needs ``--force``)."""
    from .mjcf_export import write_mjcf

    out = check_output_file(args.out, args.force)
    mech = _load_mechanism(args)
    _say(args, str(write_mjcf(mech, out)))
    return 0


def _frame_step(traj, fps: float) -> int:
    """Every how many samples a frame is drawn at ``fps`` (1 for a single pose)."""
    if traj.n_samples < 2:
        return 1
    return max(1, int(round(1.0 / (fps * float(np.median(np.diff(traj.t)))))))


def cmd_view(args) -> int:
    """``rapm view``: a live meshcat viewer; the server lives as long as the command."""
    from .viz import RapmViewer, start_detached_server  # meshcat and Pinocchio: this command only

    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    check_workspace(mech, traj.q, traj.t, traj.source)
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
    from .viz import RapmViewer, with_overlay  # meshcat and Pinocchio: this command only

    out = check_output_file(args.html, args.force)
    mech = _load_mechanism(args)
    traj = _load_trajectory(args, mech)
    check_workspace(mech, traj.q, traj.t, traj.source)
    step = _frame_step(traj, args.fps)
    with RapmViewer(mech) as viewer:
        viewer.show(traj.q[0])
        viewer.animate(traj.q[::step], fps=args.fps, repetitions=1000)
        html = with_overlay(viewer.static_html(), [traj.source], traj.t[::step], args.fps)
    atomic_write_text(out, html)
    _say(
        args,
        f"{out}: {len(traj.q[::step])} frames at {args.fps:g} fps "
        f"({len(html) / 1e6:.1f} MB, self-contained)",
    )
    return 0


def cmd_excite(args) -> int:
    """``rapm excite``: an excitation trajectory optimised for identification."""
    from .identification.run import excite  # Pinocchio, scipy.optimize: this command only

    say = _stage_messages(args)
    report = excite(
        args.mechanism or reference_mechanism_path(),
        args.out,
        duration=args.duration,
        base_frequency=args.base_frequency,
        harmonics=args.harmonics,
        seed=args.seed,
        max_iter=args.iterations,
        force=args.force,
        force_all=args.force_all,
        progress=say,
    )
    _say(args, *reports.excitation_lines(report), f"results in {args.out}/")
    return 0


def cmd_identify(args) -> int:
    """``rapm identify``: base parameters and an identified mechanism file from measurements."""
    say = _stage_messages(args)
    with warnings.catch_warnings(record=True) as caught:  # printed as one line each
        warnings.simplefilter("always", IrregularSamplingWarning)
        report = _identify(args, say)
    for w in caught:
        if issubclass(w.category, IrregularSamplingWarning):
            _warn(args, str(w.message))
    for message in report.get("warnings", []):
        _warn(args, message)
    if report.get("validation", {}).get("hint"):
        _warn(args, f"validation: {report['validation']['hint']}")
    _say(args, *reports.identification_lines(report), f"results in {args.out}/")
    return 0


def _identify(args, say) -> dict:
    """The identification job of ``rapm identify``'s arguments."""
    from .identification.run import identify_files  # Pinocchio, scipy: this command only

    return identify_files(
        args.mechanism or reference_mechanism_path(),
        args.joints,
        args.torques,
        args.out,
        bite=args.bite,
        validate=tuple(args.validate) if args.validate else None,
        smoothing=args.smoothing,
        force=args.force,
        force_all=args.force_all,
        prior_width=None if args.prior_width == 0 else args.prior_width,
        mass_factor=args.mass_factor,
        force_fit=args.force_fit,
        progress=say,
    )


def cmd_bench(args) -> int:
    """``rapm bench``: the benchmark (an existing report needs ``--force``)."""
    out = check_output_file(args.json or "benchmark.json", args.force)
    say = _stage_messages(args)
    report = benchmark.run(args.smoke, say, args.long_samples)
    write_json(out, report)
    _say(args, benchmark.table(report), f"report: {out}")
    return 0


# ---------------------------------------------------------------------------------------
# argument types
# ---------------------------------------------------------------------------------------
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


def _cutoff(text: str) -> float | None:
    if text.strip().lower() == "none":
        return None
    return _positive(text)


def _sanity(text: str) -> float:
    return _number(text, lo=0.0, lo_open=True, allow_inf=True)


#: Encoder resolutions accepted by ``simulate --encoder-bits`` (counts = 2^bits per turn).
ENCODER_BITS = (1, 48)


def _integer(text: str, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < lo:
        raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}")
    return v


def _at_least_two(text: str) -> int:
    return _integer(text, 2)


def _positive_int(text: str) -> int:
    return _integer(text, 1)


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


def _model_error(text: str) -> float:
    """``mass=+10%`` or ``mass=x1.1`` -> 0.10 (relative change of the controller's mandible mass).

    A bare number is refused: ``mass=10`` could mean +10 % or x10.
    """
    key, _, value = text.partition("=")
    if key.strip() != "mass" or not value:
        raise argparse.ArgumentTypeError(
            f"expected mass=+10% or mass=x1.1 (only the mandible mass is supported), got {text!r}"
        )
    v = value.strip()
    try:
        if v.endswith("%"):
            rel = float(v[:-1]) / 100
        elif v[:1] in ("x", "*"):
            rel = float(v[1:]) - 1.0
        else:
            raise argparse.ArgumentTypeError(
                f"expected mass=+10% or mass=x1.1, got {text!r} (a bare number is ambiguous: "
                "a percentage or a factor?)"
            )
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected mass=+10% or mass=x1.1, got {text!r}") from None
    if not (np.isfinite(rel) and rel > -1.0):
        raise argparse.ArgumentTypeError(
            f"the mass change must be finite and above -100% (a positive mass), got {text!r}"
        )
    return rel


def _run_force_arguments(p) -> None:
    """``--force`` and ``--force-all`` of the commands that write an output run (``OutputRun``)."""
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the files of a previous run (listed in its manifest.json)",
    )
    p.add_argument(
        "--force-all",
        action="store_true",
        help="remove every file of a non-empty output directory, also files no manifest lists",
    )


def _distribution_arguments(p) -> None:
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
    """The ``rapm`` argument parser with every subcommand.

    Returns:
        The parser; each subcommand sets ``func`` to its ``cmd_*``.
    """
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
    _run_force_arguments(d)

    s = _sub(
        sub,
        "solve",
        "solve the inverse dynamics of a mechanism along a trajectory",
        "rapm solve --trajectory examples/data/reference_chew.csv --out out\n"
        "  rapm solve --joints examples/data/reference_chew_joints.csv "
        "--bite examples/data/reference_chew_bite.csv --out out",
        cmd_solve,
    )
    s.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    s.add_argument(
        "--trajectory",
        help="task trajectory CSV: t,X,Y,alpha,beta[,X_d..,X_dd..][,Fx,Fy,Fz] (m, rad; a "
        "task.csv or simulation_*.csv written by rapm reads back); default: the reference chew",
    )
    s.add_argument(
        "--incisor",
        help="incisor path CSV: t,x,y,z[,alpha][,Fx,Fy,Fz] (m, rad; turned into q_EE by "
        "inverse kinematics; without alpha the roll is chosen by minimum norm, with a warning)",
    )
    s.add_argument(
        "--joints",
        help="crank angles CSV: t,theta_<chain>..[,theta_d_<chain>..,theta_dd_<chain>..] (rad; "
        "a joints.csv written by rapm reads back); q_EE by forward kinematics",
    )
    s.add_argument(
        "--bite",
        help="bite force CSV for --joints: t,Fx,Fy,Fz (N, on the mandible, in {S}; the same "
        "sample times)",
    )
    s.add_argument(
        "--method",
        choices=tuple(solve.METHODS),
        default="denoc",
        help="; ".join(f"{name}: {text}" for name, text in solve.METHODS.items()),
    )
    s.add_argument(
        "--counterpart",
        action="store_true",
        help="solve the 6RSS counterpart on the same 6-D motion",
    )
    s.add_argument(
        "--format",
        choices=SOLUTION_FORMATS,
        default="both",
        help="the tables as CSV files, as one results.npz, both (default), or results.mat (MATLAB)",
    )
    s.add_argument(
        "--smoothing",
        type=_smoothing,
        default=0.0,
        help="derivative estimate for CSVs without derivatives (--trajectory, --joints without "
        "rates): 0 = interpolating quintic spline "
        "(exact data, default), 'gcv' = smoothing spline with the penalty by cross-validation "
        "(measured data), or a penalty > 0",
    )
    s.add_argument("--out", required=True, help="output directory")
    _run_force_arguments(s)
    s.add_argument(
        "--check-methods",
        action="store_true",
        help="also solve with every other method; their largest differences go into summary.json",
    )
    s.add_argument(
        "--sanity-factor",
        type=_sanity,
        default=SANITY_FACTOR,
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
    _run_force_arguments(c)
    c.add_argument(
        "--distributions",
        action="store_true",
        help="compare the torque distributions instead (peak torque, F, HKP loads) with a plot",
    )
    c.add_argument(
        "--surfaces",
        action="store_true",
        help="compare plane and second-order HKP surfaces with the same tangent plane at the "
        "home contact (F, peak torques, HKP forces, parasitic motion, time) with a plot",
    )
    c.add_argument(
        "--curvature",
        type=_finite,
        default=reports.DEFAULT_CURVATURE,
        help="with --surfaces and a plane mechanism: Z'' (1/m) of the quadric (default 16)",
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
    k.add_argument(
        "--plot",
        metavar="PNG",
        help="also draw the HKP surfaces over their ranges with the condyle paths of the chew",
    )
    k.add_argument("--force", action="store_true", help="overwrite an existing --plot file")

    for name, text, example, func, kind in (
        (
            "urdf",
            "generate the URDF kinematic tree of a mechanism file",
            "rapm urdf models/rapm_reference.toml -o rapm.urdf",
            cmd_urdf,
            "URDF",
        ),
        (
            "mjcf",
            "write the closed-loop mechanism as MJCF for MuJoCo (loops, HKP planes, six motors)",
            "rapm mjcf models/rapm_reference.toml -o rapm.xml",
            cmd_mjcf,
            "MJCF",
        ),
    ):  # the two model exports: a mechanism file in, one file out
        e = _sub(sub, name, text, example, func)
        e.add_argument("mechanism", help="mechanism TOML file")
        e.add_argument("-o", "--out", required=True, help=f"output {kind} file")
        e.add_argument("--force", action="store_true", help="overwrite an existing file")

    v = _sub(
        sub,
        "view",
        "open a live meshcat viewer of the chew (prints its URL)",
        "rapm view",
        cmd_view,
    )
    v.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    v.add_argument(
        "--trajectory", help="task trajectory CSV as for solve (default: the reference chew)"
    )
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
    a.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    a.add_argument(
        "--trajectory", help="task trajectory CSV as for solve (default: the reference chew)"
    )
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
        "--duration",
        type=_positive,
        help="simulate only the first DURATION seconds (> 0; past the trajectory's end: an error)",
    )
    m.add_argument(
        "--model-error",
        type=_model_error,
        default=0.0,
        metavar="mass=+10%",
        help="error of the controller's model: mandible mass (and inertia) change, as a "
        "percentage (mass=+10%%, mass=-5%%) or a factor (mass=x1.1); default: a perfect model",
    )
    m.add_argument(
        "--noise", type=_non_negative, default=0.0, help="encoder noise, standard deviation (rad)"
    )
    m.add_argument(
        "--encoder-bits",
        type=_encoder_bits,
        default=None,
        help="encoder resolution, counts = 2^bits per turn "
        f"({ENCODER_BITS[0]} to {ENCODER_BITS[1]}; default 17)",
    )
    m.add_argument(
        "--ideal-sensing",
        action="store_true",
        help="the controllers read the exact crank angles and rates (no encoders, no filter)",
    )
    m.add_argument(
        "--velocity-filter",
        type=_cutoff,
        default=40.0,
        metavar="HZ|none",
        help="cut-off of the first-order filter on the differenced encoder angles (Hz, default "
        "40), or 'none' for the raw differences",
    )
    m.add_argument(
        "--kp",
        type=_non_negative,
        help=f"computed torque's position gain (1/s^2; default (2 pi 15 Hz)^2 = "
        f"{(2 * np.pi * 15) ** 2:.0f})",
    )
    m.add_argument(
        "--kd",
        type=_non_negative,
        help=f"computed torque's rate gain (1/s; default 2 * 2 pi 15 Hz = {4 * np.pi * 15:.1f}, "
        "critically damped)",
    )
    m.add_argument(
        "--pd-kp", type=_non_negative, help="PD only's position gain (N*m/rad; default 5)"
    )
    m.add_argument(
        "--pd-kd", type=_non_negative, help="PD only's rate gain (N*m*s/rad; default 0.02)"
    )
    m.add_argument("--seed", type=int, default=0, help="seed of the encoder noise")
    m.add_argument(
        "--controller",
        choices=("both", "computed-torque", "pd"),
        default="both",
        help="which controller(s) to run (default both: computed torque from the model, and "
        "joint PD only)",
    )
    m.add_argument(
        "--plant",
        choices=("auto", "lean", "pinocchio"),
        default="auto",
        help="forward dynamics of the plant: lean = the compiled DeNOC in task coordinates "
        "(fast, friction included); pinocchio = the constrained Pinocchio tree (independent of "
        "the controller's model, the check); auto (default) = lean",
    )
    _distribution_arguments(m)
    m.add_argument("--out", required=True, help="output directory")
    _run_force_arguments(m)

    x = _sub(
        sub,
        "excite",
        "optimise an excitation trajectory for parameter identification (finite Fourier series "
        "at rest at both ends, inside the workspace margins)",
        "rapm excite --duration 10 --harmonics 5 --out excitation",
        cmd_excite,
    )
    x.add_argument("--mechanism", help="mechanism TOML file (default: the packaged reference)")
    x.add_argument("--duration", type=_positive, required=True, help="seconds (> 0)")
    x.add_argument(
        "--base-frequency", type=_positive, default=0.5, help="Hz, rounded to whole periods"
    )
    x.add_argument("--harmonics", type=_at_least_two, default=5, help="harmonics K (>= 2)")
    x.add_argument("--seed", type=int, default=0, help="seed of the starting coefficients")
    x.add_argument(
        "--iterations", type=_at_least_two, default=30, help="optimiser iterations (default 30)"
    )
    x.add_argument("--out", required=True, help="output directory")
    _run_force_arguments(x)

    i = _sub(
        sub,
        "identify",
        "identify the dynamic parameters from measured crank angles and motor torques",
        "rapm identify --joints joints.csv --torques torques.csv --out identified",
        cmd_identify,
    )
    i.add_argument("--mechanism", help="the nominal mechanism file (default: the reference)")
    i.add_argument("--joints", required=True, help="joints.csv: t, theta_* [, rates, accel.]")
    i.add_argument("--torques", required=True, help="torques.csv: t and one column per chain")
    i.add_argument("--bite", help="bite force CSV: t,Fx,Fy,Fz (N, on the mandible)")
    i.add_argument(
        "--validate",
        nargs="+",
        metavar="FILE",
        help="joints.csv torques.csv [bite.csv] of another motion, predicted and compared",
    )
    i.add_argument(
        "--smoothing",
        type=_smoothing,
        default=1e-6,
        help="spline penalty for the rates when joints.csv has none (default 1e-6; 'gcv' "
        "over-smooths quantised angles)",
    )
    i.add_argument(
        "--prior-width",
        type=float,
        default=1.0,
        help="relative standard deviation of the nominal file as the prior of the base "
        "parameters (default 1 = 100 %%); with a prior no task coordinate is fitted worse than "
        "by the nominal (0: no prior, plain weighted least squares)",
    )
    i.add_argument(
        "--mass-factor",
        type=float,
        default=10.0,
        help="identified masses and inertias must lie within this factor of the nominal "
        "(default 10)",
    )
    i.add_argument(
        "--force-fit",
        action="store_true",
        help="write the model even when the fit fails its credibility checks (warnings in "
        "identification.json)",
    )
    i.add_argument("--out", required=True, help="output directory")
    _run_force_arguments(i)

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
    b.add_argument(
        "--long-samples", type=_positive_int, default=None, help=benchmark.LONG_SAMPLES_HELP
    )
    return p


class Terminated(BaseException):
    """SIGTERM as an exception.

    Raised in the main thread so that every ``finally`` (temporary files, output
    rollback, the meshcat server) runs as for Ctrl-C.
    """


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


#: Options naming the files a command reads, and those naming what it writes: no output may
#: be or hold an input (``outputs.check_inputs_outside``, checked for every command).
INPUT_OPTIONS = ("mechanism", "trajectory", "incisor", "joints", "torques", "bite", "validate")
OUTPUT_OPTIONS = ("out", "html", "json")


def _paths(args, options: Sequence[str]) -> list[str]:
    """The paths given to ``options`` (an option may take several)."""
    paths = []
    for key in options:
        value = getattr(args, key, None)
        if value:
            paths += list(value) if isinstance(value, (list, tuple)) else [value]
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rapm`` command line.

    Args:
        argv: the arguments (None: ``sys.argv[1:]``).

    Returns:
        The exit status: 0, 2 for bad input (a one-line message, no traceback), 130/143 after
        SIGINT/SIGTERM (the output directory rolled back).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        check_inputs_outside(_paths(args, OUTPUT_OPTIONS), _paths(args, INPUT_OPTIONS))
        if args.command != "urdf" and not getattr(args, "quiet", False):
            from .kernels import cache_is_cold

            if cache_is_cold():
                print("rapm: compiling kernels (first run only, ~90 s)", file=sys.stderr)
        code = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers below
        return code
    except BrokenPipeError:
        # the reader stopped reading (``rapm check ... | head -1``): no traceback, no message;
        # every output file was finished before anything was printed
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # as a process killed by SIGPIPE (128 + 13)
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
