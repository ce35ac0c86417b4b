"""Benchmark: every figure measured in one run, as seconds, microseconds per sample and ratios.

The unit of work is one ``pin.rnea`` call on the 24-joint tree, timed in the same run, so the
ratios carry over between machines. Each timing is the median of several repetitions after a
warm-up. ``--smoke`` runs a few samples only (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from pathlib import Path


from . import __version__


def median_time(fn: Callable[[], object], repeat: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def rnea_unit(repeat: int = 2000) -> float:
    """Seconds of one ``pin.rnea`` on the reference tree at a closed-loop state of the chew."""
    import pinocchio as pin

    from .mechanism import load_mechanism
    from .pinocchio_model import PinocchioRAPM
    from .trajectory import reference_trajectory

    mech = load_mechanism()
    traj = reference_trajectory()
    model = PinocchioRAPM.from_mechanism(mech)
    st = model.rapm.complete_state(model.seed_configuration(traj.q[1200:1201])[0], traj.qd[1200], traj.qdd[1200])
    data = model.model.createData()
    pin.rnea(model.model, data, st.q, st.v, st.a)
    t = time.perf_counter()
    for _ in range(repeat):
        pin.rnea(model.model, data, st.q, st.v, st.a)
    return (time.perf_counter() - t) / repeat


def run(smoke: bool = False, progress: Callable[[str], None] | None = None) -> dict:
    from .mechanism import load_mechanism
    from .online import OnlineInverseDynamics
    from .solve import inverse_dynamics
    from .trajectory import reference_trajectory

    say = progress or (lambda s: None)
    mech = load_mechanism()
    traj = reference_trajectory()
    if smoke:
        traj = traj.slice(1000, 1200)
    N = traj.n_samples
    unit = rnea_unit(200 if smoke else 5000)
    say(f"rnea unit: {unit * 1e6:.2f} us")
    repeats = {"denoc": 3 if smoke else 15, "pinocchio": 1 if smoke else 3, "lagrange": 1 if smoke else 3}
    rows = {}
    for method, rep in repeats.items():
        for kind in ("RAPM", "6RSS"):
            say(f"{method} {kind} ...")
            sec = median_time(lambda: inverse_dynamics(mech, traj, method, counterpart=(kind == "6RSS")), rep)
            rows[f"{method}/{kind}"] = {"seconds": sec, "samples": N}
    # a controller's call: encoder angles in, torques out; and forward kinematics from encoders
    sol = inverse_dynamics(mech, traj)
    calls = range(0, N, max(1, N // (20 if smoke else 400)))
    online = OnlineInverseDynamics(mech, traj.q[0])
    online_t, fk_t = [], []
    for n in calls:
        t = time.perf_counter()
        online(sol.theta[n], sol.theta_d[n], sol.theta_dd[n], traj.bite_force[n])
        online_t.append(time.perf_counter() - t)
    q_prev = traj.q[0]
    for n in calls:
        t = time.perf_counter()
        q_prev = mech.forward_kinematics(sol.theta[n], q0=q_prev)
        fk_t.append(time.perf_counter() - t)
    rows["online/RAPM"] = {"seconds": statistics.median(online_t), "samples": 1}
    rows["forward_kinematics_warm/RAPM"] = {"seconds": statistics.median(fk_t), "samples": 1}
    rows["forward_kinematics_batch/RAPM"] = {
        "seconds": median_time(lambda: mech.forward_kinematics(sol.theta), 3), "samples": N}
    from .closed_loop.benchmark import time_models  # the generic layer on the peer models

    rows.update(time_models(smoke))
    for key, r in rows.items():
        r["us_per_sample"] = r["seconds"] / r["samples"] * 1e6
        r["rnea_units_per_sample"] = r["seconds"] / r["samples"] / unit
    for method in repeats:
        rows[f"{method}/RAPM"]["ratio_to_6RSS"] = rows[f"{method}/RAPM"]["seconds"] / rows[f"{method}/6RSS"]["seconds"]
    memory = peak_memory(mech, 2.0 if smoke else 60.0)
    say(f"memory: {memory['peak_MB']:.1f} MB for {memory['samples']} samples")
    return {
        "rapm_pin_version": __version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "smoke": smoke,
        "trajectory_samples": N,
        "rnea_unit_s": unit,
        "results": rows,
        "memory": memory,
        "paper_matlab_s": {"RAPM": 22.709, "6RSS": 2.526, "samples": 5001},
    }


def peak_memory(mech, duration: float) -> dict:
    """Peak traced memory of the DeNOC over a long 1 kHz chew (processed in chunks)."""
    from .solve import inverse_dynamics
    from .trajectory import reference_trajectory

    traj = reference_trajectory(duration=duration)
    tracemalloc.start()
    t = time.perf_counter()
    inverse_dynamics(mech, traj)
    elapsed = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"duration_s": duration, "samples": traj.n_samples, "peak_MB": peak / 1e6, "seconds": elapsed,
            "input_and_output_MB": (traj.n_samples * (1 + 12 + 3 + 6 * 3 + 2) * 8) / 1e6}


def table(report: dict) -> str:
    lines = [f"{'':<34}{'s/trajectory':>14}{'us/sample':>12}{'rnea units':>12}{'RAPM/6RSS':>11}"]
    for key, r in report["results"].items():
        ratio = f"{r['ratio_to_6RSS']:.2f}" if "ratio_to_6RSS" in r else ""
        lines.append(f"{key:<34}{r['seconds']:>14.4f}{r['us_per_sample']:>12.2f}{r['rnea_units_per_sample']:>12.2f}{ratio:>11}")
    m = report["memory"]
    lines.append(f"rnea unit: {report['rnea_unit_s'] * 1e6:.2f} us; {report['trajectory_samples']} samples per trajectory")
    lines.append(f"memory: peak {m['peak_MB']:.1f} MB (traced) for a {m['duration_s']:.0f} s chew, "
                 f"{m['samples']} samples, in {m['seconds']:.2f} s")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="rapm bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--smoke", action="store_true", help="a few samples only (checks that it runs)")
    ap.add_argument("--json", default=None, help="write the report here (default: benchmark.json)")
    ap.add_argument("--quiet", "-q", action="store_true")
    args = ap.parse_args(argv)
    say = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    report = run(args.smoke, say)
    from .io import atomic_write_text

    out = Path(args.json or "benchmark.json")
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")
    if not args.quiet:
        print(table(report))
        print(f"report: {out}")
    return 0
