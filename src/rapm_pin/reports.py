"""Reports: Table 1, method differences, workspace, distribution and simulation summaries.

Each function returns JSON-ready data or lines of text; ``rapm_pin.outputs`` writes the files
and the CLI prints the lines. The paper's published figures come from ``rapm_pin.paper``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import friction_work, kinematics, paper, physical, solve
from .distribution import STRATEGIES
from .errors import NearSingularWarning
from .mechanism import COUNTERPART, KINDS, Mechanism, kind_label
from .solve import Solution
from .trajectory import Trajectory

#: The paper's method: every difference between methods is taken from it.
REFERENCE_METHOD = "denoc"
#: Table 1 (``rapm compare``): the DeNOC beside the independent Lagrangian model.
TABLE1_METHODS = ("denoc", "lagrange")
#: ``rapm demo``: every registered method, in the order its report and ``comparison.npz`` list
#: them (the reference, the Pinocchio layer, Lagrange); ``tests/test_registry.py`` keeps it equal
#: to ``solve.METHODS`` as a set.
DEMO_METHODS = ("denoc", "pinocchio", "lagrange")

#: ``progress_for(label)``: a ``progress(done, total)`` callback for one solve, or None.
ProgressFor = Callable[[str], Callable[[int, int], None] | None]

Solutions = Mapping[tuple[str, str], Solution]


def _no_progress(label: str) -> None:
    return None


# ---------------------------------------------------------------------------------------
# solving every method for both mechanisms
# ---------------------------------------------------------------------------------------
def solve_both(
    mech: Mechanism,
    traj: Trajectory,
    methods: tuple[str, ...],
    progress_for: ProgressFor | None = None,
) -> dict[tuple[str, str], Solution]:
    """Every method of ``methods`` for the RAPM and its 6RSS counterpart.

    Args:
        mech: the mechanism.
        traj: the task trajectory (the 6RSS follows its 6-D motion, Eq. 5).
        methods: names of ``solve.METHODS``.
        progress_for: ``progress_for("denoc RAPM")`` gives the progress callback of one solve.

    Returns:
        ``(method, kind) -> Solution`` for ``kind`` in ``KINDS``, RAPM first.
    """
    progress_for = progress_for or _no_progress
    return {
        (m, kind): solve.inverse_dynamics(
            mech, traj, m, counterpart=(kind == COUNTERPART), progress=progress_for(f"{m} {kind}")
        )
        for kind in KINDS
        for m in methods
    }


@dataclass(frozen=True, kw_only=True)
class CheckedSolve:
    """One method's solution with the independent methods' on request (``rapm solve``)."""

    solution: Solution
    #: method -> its ``Solution`` on the same input (``--check-methods``; empty otherwise).
    checks: dict[str, Solution]
    #: method -> ``differences(solution, checks[method])``.
    differences: dict[str, dict[str, float]]
    #: the distinct ``NearSingularWarning`` messages of all the solves, sorted.
    near_singular: list[str]


def solve_checked(
    mech: Mechanism,
    traj: Trajectory,
    method: str,
    *,
    check_methods: bool = False,
    progress_for: ProgressFor | None = None,
    **solve_options: Any,
) -> CheckedSolve:
    """``method`` on ``traj``; with ``check_methods`` every other method too, and the differences.

    Args:
        mech: the mechanism.
        traj: the task trajectory.
        method: a name of ``solve.METHODS``.
        check_methods: also solve with the other methods (the same torques are expected).
        progress_for: ``progress_for(label)`` gives the progress callback of one solve.
        **solve_options: keywords of ``solve.inverse_dynamics`` (``counterpart``,
            ``distribution``, ``allow_near_singular``, ...).

    Returns:
        The :class:`CheckedSolve`; near-singular warnings are collected, not re-emitted.

    Raises:
        RapmError: as ``solve.inverse_dynamics``.
    """
    progress_for = progress_for or _no_progress
    kind = kind_label(bool(solve_options.get("counterpart")))

    def run(name: str, label: str) -> Solution:
        return solve.inverse_dynamics(
            mech, traj, name, progress=progress_for(label), **solve_options
        )

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NearSingularWarning)
        sol = run(method, f"{method} {kind}")
        checks = {}
        if check_methods:
            checks = {m: run(m, f"{m} (check)") for m in solve.METHODS if m != method}
    near_singular = sorted(
        {str(w.message) for w in caught if issubclass(w.category, NearSingularWarning)}
    )
    return CheckedSolve(
        solution=sol,
        checks=checks,
        differences={m: differences(sol, c) for m, c in checks.items()},
        near_singular=near_singular,
    )


# ---------------------------------------------------------------------------------------
# method differences
# ---------------------------------------------------------------------------------------
def differences(sol: Solution, other: Solution) -> dict[str, float]:
    """Largest differences of ``other`` from ``sol``: absolute and relative to ``sol``'s peak.

    Args:
        sol: the reference solution.
        other: the same motion solved otherwise (same samples).

    Returns:
        ``tau_abs`` (N*m), ``tau_rel``; with HKP forces on both, ``hkp_abs`` (N) and ``hkp_rel``.
    """
    d = float(np.max(np.abs(other.tau - sol.tau)))
    out = {"tau_abs": d, "tau_rel": d / max(float(np.max(np.abs(sol.tau))), 1e-300)}
    if sol.hkp_force is not None and other.hkp_force is not None:
        dh = float(np.max(np.abs(other.hkp_force - sol.hkp_force)))
        out |= {"hkp_abs": dh, "hkp_rel": dh / max(float(np.max(np.abs(sol.hkp_force))), 1e-300)}
    return out


def solve_lines(label: str, sol: Solution, n_samples: int, checks: Mapping[str, dict]) -> list:
    """What ``rapm solve`` prints: F, and the relative torque difference of each checked method.

    Args:
        label: the solve's name (method and mechanism kind).
        sol: the solution.
        n_samples: the samples solved.
        checks: method -> ``differences`` from ``sol`` (``--check-methods``).

    Returns:
        The lines, without newlines.
    """
    lines = [
        f"{label}: {n_samples} samples in {sol.elapsed:.3f} s (the solve alone: kernels loaded "
        f"before, reading and writing not counted), F = {sol.F:.6g} N*m"
    ]
    lines += [
        f"max |tau_{m} - tau_{sol.method}| / max |tau| = {d['tau_rel']:.3e}"
        for m, d in checks.items()
    ]
    return lines


def differences_from_reference(sols: Solutions, methods: tuple[str, ...]) -> dict[str, dict]:
    """Differences of every method from ``REFERENCE_METHOD`` (the DeNOC), both kinds.

    Args:
        sols: ``(method, kind) -> Solution`` (``solve_both``).
        methods: the methods solved.

    Returns:
        ``"<kind>/<method>" ->`` ``tau_abs``, ``tau_rel`` (and ``hkp_abs``).
    """
    out = {}
    for kind in KINDS:
        ref = sols[(REFERENCE_METHOD, kind)]
        for m in methods:
            if m == REFERENCE_METHOD:
                continue
            d = differences(ref, sols[(m, kind)])
            out[f"{kind}/{m}"] = {k: d[k] for k in ("tau_abs", "tau_rel", "hkp_abs") if k in d}
    return out


def differences_lines(diffs: Mapping[str, dict]) -> list[str]:
    """The demo's lines for ``differences_from_reference``.

    Args:
        diffs: the result of ``differences_from_reference``.

    Returns:
        The lines, without newlines.
    """
    lines = ["Largest differences from DeNOC (max |difference| / max |DeNOC|):"]
    for key, d in diffs.items():
        kind, m = key.split("/")
        text = f"  {kind} {m:<10} tau {d['tau_abs']:.3e} N*m ({d['tau_rel']:.2e})"
        if "hkp_abs" in d:
            text += f", HKP {d['hkp_abs']:.3e} N"
        lines.append(text)
    return lines


# ---------------------------------------------------------------------------------------
# Table 1
# ---------------------------------------------------------------------------------------
def paper_line() -> str:
    """The paper's Table 1 in one line.

    Returns:
        The line (times, ``F`` and their ratio, from ``paper``).
    """
    return (
        f"(paper: {paper.TIME_S['RAPM']:g} s / {paper.TIME_S['6RSS']:g} s, "
        f"F {paper.F['RAPM']:g} / {paper.F['6RSS']:g} N*m, ratio {paper.F_RATIO:g})"
    )


def provenance_lines() -> list[str]:
    """Why the paper's ``F`` is not this run's: what the paper gives and what it does not.

    Returns:
        The lines (from ``paper.PROVENANCE``), without newlines.
    """
    import textwrap

    text = (
        f"Provenance: the paper gives {'; '.join(paper.PROVENANCE['paper_gives'])}. "
        f"It gives no {'; no '.join(paper.PROVENANCE['paper_does_not_give'])}. "
        f"Hence {paper.PROVENANCE['this_package']} (docs/reference.md)."
    )
    return textwrap.wrap(text, 96, subsequent_indent="  ")


def table1_lines(sols: Solutions, methods: tuple[str, ...]) -> list[str]:
    """Table 1 as text: NOC matrices, time per method, ``F`` (Eq. 39), the ratio, the paper's.

    Args:
        sols: ``(method, kind) -> Solution`` (``solve_both``).
        methods: the methods timed.

    Returns:
        The lines, without newlines.
    """
    F_r, F_6 = sols[("denoc", "RAPM")].F, sols[("denoc", "6RSS")].F
    w = 14
    noc = paper.NOC_MATRICES
    lines = [
        f"{'':<34}{'RAPM':>{w}}{'6RSS':>{w}}",
        f"{'matrices in the NOC':<34}{noc['RAPM']:>{w}}{noc['6RSS']:>{w}}",
    ]
    for m in methods:
        a, b = sols[(m, "RAPM")].elapsed, sols[(m, "6RSS")].elapsed
        lines.append(f"{'time, ' + m + ' (s)':<34}{a:>{w}.4f}{b:>{w}.4f}")
    lines.append("  (times: the solve alone, kernels loaded before; reading, writing not counted)")
    lines.append(f"{'F (N*m), Eq. (39)':<34}{F_r:>{w}.6f}{F_6:>{w}.6f}")
    lines.append(f"{'F_6RSS / F_RAPM':<34}{F_6 / F_r:>{w}.4f}")
    lines.append(paper_line())
    lines += provenance_lines()
    return lines


def table1(sols: Solutions, methods: tuple[str, ...]) -> dict:
    """Table 1 as data.

    Args:
        sols: ``(method, kind) -> Solution`` (``solve_both``).
        methods: the methods timed.

    Returns:
        ``noc_factors``, ``time_s`` per ``method/kind`` (s), ``F`` (N*m, Eq. 39), ``F_ratio``.
    """
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    return {
        "noc_factors": dict(paper.NOC_MATRICES),
        "time_s": {f"{m}/{k}": sols[(m, k)].elapsed for m in methods for k in KINDS},
        "F": {"RAPM": rapm.F, "6RSS": six.F},
        "F_ratio": six.F / rapm.F,
    }


def compare_summary(sols: Solutions, friction: Mapping | None = None) -> dict:
    """``table1.json`` of ``rapm compare``: Table 1 and the largest DeNOC - Lagrange torques.

    Args:
        sols: ``(method, kind) -> Solution`` (``solve_both``).
        friction: ``friction_table`` (with friction), stored under the key ``friction``.

    Returns:
        The JSON-ready dict.
    """
    out = table1(sols, TABLE1_METHODS) | {
        "paper": paper.table_1() | {"provenance": paper.PROVENANCE},
        "max_abs_denoc_minus_lagrange": {
            k: float(np.max(np.abs(sols[("denoc", k)].tau - sols[("lagrange", k)].tau)))
            for k in KINDS
        },
    }
    if friction is not None:
        out["friction"] = dict(friction)
    return out


def demo_summary(sols: Solutions, methods: tuple[str, ...]) -> dict:
    """``comparison.json`` of ``rapm demo``: Table 1, the paper's figures, method differences.

    Args:
        sols: ``(method, kind) -> Solution`` (``solve_both``).
        methods: the methods solved.

    Returns:
        The JSON-ready dict.
    """
    return table1(sols, methods) | {
        "paper": {"time_s": dict(paper.TIME_S), "F": dict(paper.F), "F_ratio": paper.F_RATIO},
        "paper_provenance": paper.PROVENANCE,
        "differences_from_denoc": differences_from_reference(sols, methods),
    }


def demo_lines(
    mech: Mechanism, traj: Trajectory, sols: Solutions, methods: tuple[str, ...]
) -> list[str]:
    """What ``rapm demo`` prints: Table 1, differences, peak torques, HKP force ranges.

    Args:
        mech: the mechanism.
        traj: the trajectory.
        sols: ``(method, kind) -> Solution`` (``solve_both``).
        methods: the methods solved.

    Returns:
        The lines, without newlines.
    """
    rapm, six = sols[("denoc", "RAPM")], sols[("denoc", "6RSS")]
    lines = [
        "",
        f"Reference chew: {traj.n_samples} samples over {traj.t[-1]:.1f} s, "
        f"mechanism {Path(mech.source).name}",
        "",
        *table1_lines(sols, methods),
        "",
        *differences_lines(differences_from_reference(sols, methods)),
        "",
        f"{'peak |torque| (N*m)':<20}{'RAPM':>10}{'6RSS':>10}",
    ]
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
    return lines


# ---------------------------------------------------------------------------------------
# torque distributions
# ---------------------------------------------------------------------------------------
def compare_distributions(
    mech: Mechanism,
    traj: Trajectory,
    options: Mapping,
    progress_for: ProgressFor | None = None,
) -> tuple[dict[str, dict], dict[str, Solution]]:
    """Every distribution strategy on ``traj`` (``rapm compare --distributions``).

    Args:
        mech: the mechanism (its ``torque_limits`` unless ``options`` has ``torque_limit``).
        traj: the task trajectory.
        options: distribution options (``rapm_pin.distribution``); ``weights`` go to
            ``weighted`` only.
        progress_for: ``progress_for(strategy)`` gives the progress callback of one solve.

    Returns:
        ``(rows, sols)``: per strategy ``F``, peak torque, HKP min/max/RMS and the number of
        infeasible samples (or ``skipped`` with the reason: the strategies that need torque
        limits when there are none), and the solutions of the strategies that ran.
    """
    progress_for = progress_for or _no_progress
    limit = options.get("torque_limit", mech.torque_limits)
    rows, sols = {}, {}
    for strategy in STRATEGIES:
        if strategy in ("bounded", "min-hkp-load") and limit is None:
            rows[strategy] = {
                "skipped": "needs torque limits (--torque-limit or torque_limit in the file)"
            }
            continue
        o = {k: v for k, v in options.items() if k != "torque_limit"} | (
            {"torque_limit": limit} if limit is not None else {}
        )
        o = {k: v for k, v in o.items() if (k != "weights" or strategy == "weighted")}
        sol = solve.inverse_dynamics(
            mech,
            traj,
            distribution=strategy,
            distribution_options=o,
            progress=progress_for(strategy),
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
    return rows, sols


def distributions_summary(options: Mapping, rows: Mapping[str, dict]) -> dict:
    """``distributions.json``: the options given and one row per strategy.

    Args:
        options: the distribution options of the command.
        rows: strategy -> its row (``F``, peaks, ...).

    Returns:
        The JSON-ready dict.
    """
    return {
        "options": {
            k: (list(v) if isinstance(v, (list, np.ndarray)) else v) for k, v in options.items()
        },
        "strategies": dict(rows),
    }


def distributions_lines(rows: Mapping[str, dict]) -> list[str]:
    """The distribution comparison as a table.

    Args:
        rows: strategy -> its row, as in ``distributions_summary``.

    Returns:
        The lines, without newlines.
    """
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
    return lines


# ---------------------------------------------------------------------------------------
# closed-loop simulation
# ---------------------------------------------------------------------------------------
def simulation_summary(
    mech: Mechanism,
    results: Mapping,
    *,
    samples: int,
    dt: float,
    model_error: float,
    encoder_bits: int,
    noise: float,
    seed: int,
    plant: str = "lean",
    velocity_filter: float | None = 40.0,
    ideal_sensing: bool = False,
    gains: Mapping | None = None,
) -> dict:
    """``simulation.json``: settings, tracking of each controller, the PD / CT incisor ratio.

    Args:
        mech: the plant.
        results: controller name -> ``simulation.SimulationResult``.
        samples: samples of the reference trajectory.
        dt: control period (s).
        model_error: relative mandible mass error of the controller's model.
        encoder_bits: encoder resolution (counts = 2^bits per turn).
        noise: encoder noise, standard deviation (rad).
        seed: noise seed.
        plant: the plant's forward dynamics (``lean`` or ``pinocchio``).
        velocity_filter: cut-off of the encoder-rate filter (Hz), None: no filter.
        ideal_sensing: the controllers read exact crank angles and rates (no encoders).
        gains: the controllers' gains (``simulation.Gains.as_dict``), or None.

    Returns:
        The JSON-ready dict (``physical``: per controller, the HKP tension and exceeded torque
        limits of the simulated run, ``rapm_pin.physical``).
    """
    summary = {
        "mechanism": {"file": mech.source, "sha256": mech.sha256},
        "samples": int(samples),
        "control_period_s": dt,
        "model_error_mass": model_error,
        "encoders": (
            "ideal" if ideal_sensing else {"bits": encoder_bits, "noise_rad": noise, "seed": seed}
        ),
        "velocity_filter_hz": None if ideal_sensing else velocity_filter,
        "gains": dict(gains) if gains is not None else None,
        "plant": plant,
        "max_constraint_residual_m": max(r.max_constraint_residual for r in results.values()),
        "tracking": {k: r.tracking() for k, r in results.items()},
        # the simulated contacts and torques: physical? (rapm_pin.physical)
        "physical": {
            k: {
                "hkp_tension": physical.hkp_tension(r.t, r.hkp_force),
                "torque_limit_exceeded": physical.torque_limit_exceeded(
                    r.t, r.tau, mech.torque_limits
                ),
            }
            for k, r in results.items()
        },
    }
    if len(results) == 2:
        ct, pd = (results[k].tracking()["incisor_rms_m"] for k in ("computed-torque", "pd"))
        summary["pd_over_computed_torque_incisor_rms"] = pd / ct
    if mech.has_friction:  # absent without friction: frictionless files stay as they were
        summary["friction_work"] = {
            k: friction_work.work_summary(friction_work.integrate_record(r.t, r.friction))
            for k, r in results.items()
        }
    return summary


def simulation_lines(summary: Mapping) -> list[str]:
    """The tracking table of ``simulation_summary``: incisor RMS and peak, largest joint error.

    Args:
        summary: the result of ``simulation_summary``.

    Returns:
        The lines, without newlines.
    """
    lines = [_simulation_settings_line(summary)]
    lines.append(
        f"{'controller':<18}{'incisor rms (mm)':>18}{'incisor max (mm)':>18}{'max |q err|':>14}"
    )
    for k, tr in summary["tracking"].items():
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
    for k, w in summary.get("friction_work", {}).items():
        lines.append(_work_line(f"{k}: ", w))
    return lines


def _simulation_settings_line(summary: Mapping) -> str:
    """The errors a simulation ran with: the model's, the sensing's."""
    m = summary["model_error_mass"]
    model = (
        "perfect model"
        if m == 0
        else f"model error: mandible mass and inertia {m:+.4g} ({100 * m:+.4g}%, x{1 + m:.6g})"
    )
    enc = summary["encoders"]
    if enc == "ideal":
        sensing = "ideal sensing (exact crank angles and rates)"
    else:
        vf = summary.get("velocity_filter_hz")
        filt = "unfiltered differences" if vf is None else f"differences filtered at {vf:g} Hz"
        sensing = (
            f"encoders {enc['bits']} bits, noise {enc['noise_rad']:g} rad (seed {enc['seed']}), "
            f"rates by {filt}"
        )
    period = summary["control_period_s"]
    return f"{model}; {sensing}; {summary['samples']} samples, period {period:g} s"


def _work_line(label: str, w: Mapping) -> str:
    """``friction_work.work_line`` of a ``work_summary``."""
    h, T = w["hkp_work_J"], w["peak_tangential_force_N"]
    return friction_work.work_line(
        label,
        friction_work.FrictionWork(
            np.array([h["left"], h["right"]]), w["motor_work_J"], np.array([T["left"], T["right"]])
        ),
    )


def friction_lines(mech: Mechanism, traj: Trajectory, sol: Solution) -> list[str]:
    """What ``rapm solve`` adds with friction: the work dissipated at each HKP and in the motors.

    Args:
        mech: the mechanism (with friction).
        traj: the trajectory.
        sol: its solution.

    Returns:
        The lines, without newlines.
    """
    if not mech.has_friction:
        return []
    return [friction_work.work_line("", friction_work.friction_work(mech, traj, sol))]


def friction_table(mech: Mechanism, traj: Trajectory, sols: Solutions) -> dict | None:
    """``rapm compare``'s friction column: F with and without friction, RAPM vs 6RSS, the work.

    Args:
        mech: the mechanism.
        traj: the trajectory.
        sols: ``(method, kind) -> Solution`` (``solve_both``).

    Returns:
        The column (JSON-ready), or None without friction (``table1.json`` then stays as it
        was). The frictionless solutions are the DeNOC's.
    """
    if not mech.has_friction:
        return None
    bare = friction_work.frictionless(mech)
    F0 = {k: solve.inverse_dynamics(bare, traj, counterpart=(k == COUNTERPART)).F for k in KINDS}
    F = {k: sols[("denoc", k)].F for k in KINDS}
    work = {
        k: friction_work.work_summary(friction_work.friction_work(mech, traj, sols[("denoc", k)]))
        for k in KINDS
    }
    return {
        "F_with_friction": F,
        "F_without_friction": F0,
        "F_ratio_with_friction": F["6RSS"] / F["RAPM"],
        "F_ratio_without_friction": F0["6RSS"] / F0["RAPM"],
        "friction_work": work,
    }


def friction_table_lines(table: Mapping | None) -> list[str]:
    """The rows of ``friction_table`` under Table 1.

    Args:
        table: the result of ``friction_table``.

    Returns:
        The lines (none without friction).
    """
    if table is None:
        return []
    w = 14
    F, F0 = table["F_with_friction"], table["F_without_friction"]
    lines = [
        f"{'F (N*m), with friction':<34}{F['RAPM']:>{w}.6f}{F['6RSS']:>{w}.6f}",
        f"{'F (N*m), without friction':<34}{F0['RAPM']:>{w}.6f}{F0['6RSS']:>{w}.6f}",
        f"{'F_6RSS / F_RAPM with friction':<34}{table['F_ratio_with_friction']:>{w}.4f}",
        f"{'F_6RSS / F_RAPM without friction':<34}{table['F_ratio_without_friction']:>{w}.4f}",
    ]
    work = table["friction_work"]
    lines.append(
        f"{'friction work (mJ)':<34}"
        f"{work['RAPM']['total_J'] * 1e3:>{w}.4g}{work['6RSS']['total_J'] * 1e3:>{w}.4g}"
    )
    lines += [_work_line(f"{k}: ", work[k]) for k in KINDS]
    return lines


# ---------------------------------------------------------------------------------------
# workspace (``rapm check``)
# ---------------------------------------------------------------------------------------
def surface_lines(mech: Mechanism, x6: np.ndarray) -> list[str]:
    """The second-order HKP surfaces (issue 26) over the HKP range and along a motion.

    Args:
        mech: the mechanism (quadric HKPs).
        x6: ``(N, 6)`` 6-D poses of the motion (m, rad).

    Returns:
        Per condyle: the coefficients, the surface's height range over the HKP range, the
        contact points' X range and the normal's tilt from ``+Z`` along the motion.
    """
    from . import lagrange, surfaces

    P = lagrange.condyle_positions(mech, x6)
    n = mech.hkp.normals_at(P)
    xs = np.linspace(*mech.hkp.x_range, 21)
    lines = ["  HKP surfaces: quadric Z = c0 + c1 X + c2 Y + c3 X^2 + c4 X Y + c5 Y^2"]
    for s, side in enumerate(("left", "right")):
        c = mech.hkp.coefficients[s]
        y = (1.0 if s == 0 else -1.0) * float(np.mean(mech.hkp.y_abs_range))
        z = surfaces.height(c, xs, np.full_like(xs, y))
        tilt = np.degrees(np.arccos(np.clip(n[:, s, 2], -1.0, 1.0)))
        lines += [
            f"    {side:<5} c = [{', '.join(f'{v:.6g}' for v in c)}], Z over hkp.x_range "
            f"[{z.min() * 1e3:.3f}, {z.max() * 1e3:.3f}] mm",
            f"          contact X [{P[:, s, 0].min() * 1e3:.3f}, {P[:, s, 0].max() * 1e3:.3f}] "
            f"mm, normal tilt [{tilt.min():.2f}, {tilt.max():.2f}] deg along the chew",
        ]
    return lines


def workspace_figure(mech: Mechanism, traj: Trajectory, path: str | Path) -> Path:
    """The HKP surfaces with the condyle paths over ``traj`` (``rapm check --plot``).

    Args:
        mech: the mechanism.
        traj: the trajectory.
        path: the PNG file.

    Returns:
        ``path`` as a ``Path`` (``plots.plot_workspace``, written atomically).

    Raises:
        WorkspaceError: a pose of ``traj`` outside the workspace of ``mech``.
    """
    from . import lagrange, plots

    condyles = lagrange.condyle_positions(mech, kinematics.full_pose(mech, traj.q))
    return plots.plot_workspace(Path(path), mech, condyles)


def workspace_lines(mech: Mechanism, traj: Trajectory) -> list[str]:
    """A mechanism's workspace over ``traj``: parasitic motion, incisor range, conditioning, cranks.

    Args:
        mech: the mechanism.
        traj: the trajectory.

    Returns:
        The lines, without newlines.

    Raises:
        WorkspaceError: a pose of ``traj`` outside the workspace of ``mech``.
    """
    m = kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd)
    ck = kinematics.chain_kinematics(mech, m)
    inc = kinematics.point_position(m, mech.end_effector.incisor)
    lines = [
        f"{mech.source}: valid ({mech.n_chains} chains, sha256 {mech.sha256[:16]})",
        f"workspace over the reference chew ({traj.n_samples} samples):",
        f"  parasitic Z [{m.x6[:, 2].min() * 1e3:.3f}, {m.x6[:, 2].max() * 1e3:.3f}] mm, "
        f"gamma [{np.degrees(m.x6[:, 5].min()):.3f}, {np.degrees(m.x6[:, 5].max()):.3f}] deg",
        "  incisor range "
        + ", ".join(f"{a} {np.ptp(inc[:, k]) * 1e3:.2f} mm" for k, a in enumerate("xyz")),
        f"  cond(J_EE) max {np.linalg.cond(ck.J_EE).max():.2f}, "
        f"cond(J_theta1) max {np.linalg.cond(ck.J_theta1).max():.2f}"
        f" (limit {kinematics.COND_LIMIT:.0e})",
        f"  {'chain':<14}{'crank min':>11}{'crank max':>11}{'|rate| max':>12}  (deg, deg/s)",
    ]
    if mech.hkp.curved:
        lines[3:3] = surface_lines(mech, m.x6)
    for k, name in enumerate(mech.chain_names):
        th = np.degrees(ck.theta[:, k])
        lines.append(
            f"  {name:<14}{th.min():>11.3f}{th.max():>11.3f}"
            f"{np.degrees(np.abs(ck.theta_d[:, k]).max()):>12.2f}"
        )
    return lines


def excitation_lines(report: Mapping) -> list[str]:
    """What ``rapm excite`` prints of its report.

    Args:
        report: the report (``excitation.json``).

    Returns:
        The lines, without newlines.
    """
    return [
        f"excitation: {report['harmonics']} harmonics of {report['base_frequency_hz']:.4g} Hz, "
        f"{report['periods']} period(s), {report['samples']} samples over "
        f"{report['duration_s']:g} s",
        f"condition number of the base regressor ({report['n_base_parameters']} base "
        f"parameters): {report['condition_number']:.4g} "
        f"(start {report['initial_condition_number']:.4g}; "
        f"reference chew {report['reference_chew_condition_number']:.4g})",
    ]


def identification_lines(report: Mapping) -> list[str]:
    """What ``rapm identify`` prints of its report.

    Args:
        report: the report (``identification.json``).

    Returns:
        The lines, without newlines.
    """
    fit = report["fit_errors"]
    used, read = report["measurements"]["samples_used"], report["measurements"].get("samples")
    of = (
        f" of the {read} read ({read - used} dropped at the ends, where spline rates are biased)"
        if read is not None and read != used
        else ""
    )
    lines = [
        f"{report['n_base_parameters']} base parameters of {report['n_parameters']} from "
        f"{used} samples{of} (rates: "
        f"{report['measurements']['rates']}); condition number {report['condition_number']:.4g}",
        "projected torques, largest error / their scale: " + _model_errors(fit),
    ]
    lines.append("per coordinate, RMS error / RMS: " + _coordinate_errors(fit))
    if report.get("prior"):
        prior = report["prior"]
        lines.append(
            f"prior: the nominal file, width {prior['width']:g}; "
            f"{prior['from_prior']} base parameters come from the prior"
        )
        held = prior.get("never_worse", {})
        if held.get("binding") or held.get("consistent_blend", 1.0) < 1.0:
            lines.append(
                "never worse than the nominal on the data: "
                + (
                    f"{', '.join(held['binding'])} held at the nominal's fit; "
                    if held["binding"]
                    else ""
                )
                + f"the file's bodies {held['consistent_blend']:.3g} fit, the rest nominal"
            )
    if "validation" in report:
        val = report["validation"]["errors"]
        lines.append("validation motion, largest error / scale: " + _model_errors(val))
        lines.append("validation per coordinate, RMS error / RMS: " + _coordinate_errors(val))
    return lines


def _coordinate_errors(errors: Mapping) -> str:
    """``identified X 0.1% Y 0.6% ...; nominal ...``: each model's per-coordinate errors."""
    return "; ".join(
        f"{k} " + " ".join(f"{c} {e:.2%}" for c, e in v["by_coordinate"].items())
        for k, v in errors.items()
        if isinstance(v, Mapping) and "by_coordinate" in v
    )


def _model_errors(errors: Mapping) -> str:
    """``identified 0.06%, consistent ...``: each model's largest error over the scale."""
    return ", ".join(
        f"{k} {v['max_relative']:.2%}"
        for k, v in errors.items()
        if isinstance(v, Mapping) and "max_relative" in v
    )


# ---------------------------------------------------------------------------------------
# plane vs second-order HKP surfaces (issue 26)
# ---------------------------------------------------------------------------------------
#: The curvature ``Z''`` (1/m) of the quadric made from a plane mechanism by ``surface_pair``
#: (the issue's example: Eq. 1's plane bent with 16 /m).
DEFAULT_CURVATURE = 16.0


def surface_pair(mech: Mechanism, curvature: float = DEFAULT_CURVATURE) -> dict[str, Mechanism]:
    """The mechanism on a plane and on a quadric with the same tangent plane at the home contact.

    A plane mechanism is bent along X: ``Z = p2 + p1 X + curvature/2 (X - X0)^2`` on both
    condyles (``X0`` the home contact); a quadric mechanism is paired with the plane
    ``Z = p1 X + p2`` of its left surface's tangent at home (``hkp.p1, hkp.p2``).

    Args:
        mech: the mechanism (plane or quadric HKPs).
        curvature: ``Z''`` (1/m) of the quadric made from a plane.

    Returns:
        ``{"plane": ..., "quadric": ...}``.
    """
    hkp = mech.hkp
    if hkp.curved:
        plane = replace(hkp, surface="plane", quadric=None)
        return {"plane": replace(mech, hkp=plane, sha256=""), "quadric": mech}
    x0, k = float(hkp.condyle_left[0]), float(curvature)
    c = np.array([hkp.p2 + 0.5 * k * x0 * x0, hkp.p1 - k * x0, 0.0, 0.5 * k, 0.0, 0.0])
    quadric = replace(hkp, surface="quadric", quadric=np.stack([c, c]))
    return {"plane": mech, "quadric": replace(mech, hkp=quadric, sha256="")}


def compare_surfaces(
    mech: Mechanism,
    traj: Trajectory,
    curvature: float = DEFAULT_CURVATURE,
    progress_for: ProgressFor | None = None,
) -> tuple[dict[str, dict], dict[str, Solution], dict[str, np.ndarray]]:
    """DeNOC on the plane and on the quadric of ``surface_pair`` (``rapm compare --surfaces``).

    Args:
        mech: the mechanism (plane or quadric HKPs).
        traj: the task trajectory.
        curvature: ``Z''`` (1/m) of the quadric made from a plane mechanism.
        progress_for: ``progress_for(surface)`` gives the progress callback of one solve.

    Returns:
        ``(rows, sols, poses)``: per surface ``F``, peak torque per chain, HKP force ranges, the
        parasitic motion's range, the time per sample (us and ``rnea`` units of this run) and
        the surface coefficients; the solutions; the 6-D poses ``x6 (N, 6)``.
    """
    from .benchmark import rnea_unit

    progress_for = progress_for or _no_progress
    unit = rnea_unit(2000)
    rows, sols, poses = {}, {}, {}
    for surface, m in surface_pair(mech, curvature).items():
        solve.inverse_dynamics(m, traj.slice(0, 2))  # loads the compiled kernels
        sol = solve.inverse_dynamics(m, traj, progress=progress_for(surface))
        sols[surface] = sol
        poses[surface] = x6 = kinematics.full_pose(m, traj.q)
        Z, gamma = x6[:, 2], x6[:, 5]
        per_sample = sol.elapsed / traj.n_samples
        rows[surface] = {
            "coefficients": m.hkp.coefficients.tolist(),
            "F": sol.F,
            "peak_abs_torque": np.abs(sol.tau).max(axis=0).tolist(),
            "hkp_left_range": [float(sol.hkp_force[:, 0].min()), float(sol.hkp_force[:, 0].max())],
            "hkp_right_range": [
                float(sol.hkp_force[:, 1].min()),
                float(sol.hkp_force[:, 1].max()),
            ],
            "Z_range_m": [float(Z.min()), float(Z.max())],
            "gamma_range_rad": [float(gamma.min()), float(gamma.max())],
            "us_per_sample": per_sample * 1e6,
            "rnea_units_per_sample": per_sample / unit,
        }
    return rows, sols, poses


def surfaces_lines(rows: Mapping[str, dict], names: tuple[str, ...]) -> list[str]:
    """The plane-vs-quadric comparison as a table.

    Args:
        rows: surface -> its row, as in ``compare_surfaces``.
        names: the chain names (peak torque columns).

    Returns:
        The lines, without newlines.
    """
    w = 12
    lines = [f"{'':<32}" + "".join(f"{s:>{w}}" for s in rows)]

    def add(label, values, fmt):
        lines.append(f"{label:<32}" + "".join(f"{v:>{w}{fmt}}" for v in values))

    add("F (N*m)", [r["F"] for r in rows.values()], ".5f")
    for k, name in enumerate(names):
        add(f"peak |tau| {name} (N*m)", [r["peak_abs_torque"][k] for r in rows.values()], ".4f")
    for side in ("left", "right"):
        for j, end in enumerate(("min", "max")):
            add(f"HKP {side} {end} (N)", [r[f"hkp_{side}_range"][j] for r in rows.values()], ".3f")
    for j, end in enumerate(("min", "max")):
        add(f"Z {end} (mm)", [1e3 * r["Z_range_m"][j] for r in rows.values()], ".4f")
    for j, end in enumerate(("min", "max")):
        add(
            f"gamma {end} (deg)",
            [np.degrees(r["gamma_range_rad"][j]) for r in rows.values()],
            ".4f",
        )
    add("time per sample (us)", [r["us_per_sample"] for r in rows.values()], ".2f")
    add("  in rnea units", [r["rnea_units_per_sample"] for r in rows.values()], ".2f")
    return lines
