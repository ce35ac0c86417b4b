"""Benchmark: every figure measured in one run, as seconds, microseconds per sample and ratios.

The unit of work is one ``pin.rnea`` call on the 24-joint tree, timed in the same run, so the
ratios carry over between machines. The unit is measured again between repetitions
(``UnitStampedRows``): a batch row is the median over several repetitions, after a warm-up, of
each repetition's time in the unit measured around it; the online call and the warm forward
kinematics are timed call by call (median and 99th percentile over 10,000 calls, in ten blocks,
each call in its block's unit). Also reported: the JIT compile time of the kernels (cold and
cached), the torque distributions, the closed-loop simulation per 1 ms control period (both
plants, with and without friction), the Pinocchio layer with friction and with a distribution,
the targets of issues 25 and 26 (``TARGETS``, met or not in this run; each row in the
``rnea`` unit measured around it, ``UnitStampedRows``) and the speed-up over the paper's
MATLAB times. ``--smoke`` runs a few samples only (for the test suite).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from . import __version__, kinematics
from . import paper as paper_figures
from .io import atomic_write_text
from .mechanism import COUNTERPART, KINDS, Mechanism, load_mechanism
from .online import OnlineInverseDynamics, Status
from .solve import METHODS, inverse_dynamics
from .trajectory import reference_trajectory

#: The targets of issues 25 (real time with friction) and 26 (curved jaw joints: the reference
#: chew on ``reports.surface_pair``'s quadric), in ``rnea`` units per sample (per 1 ms period for
#: the simulations; the median call for the online one), by benchmark row.
TARGETS = {
    "simulate_friction/RAPM": 150.0,
    "pinocchio_friction/RAPM": 25.0,
    "pinocchio_compressive-hkp/RAPM": 20.0,
    "pinocchio/RAPM": 12.0,
    "denoc/RAPM": 1.0,
    "online_friction/RAPM": 4.0,
    "denoc_quadric/RAPM": 2.0,
    "online_quadric/RAPM": 6.0,
}


class RneaClock:
    """The benchmark's unit, ready to be measured again and again.

    One ``pin.rnea`` on the reference 24-joint tree at a closed-loop state of the chew; the
    model, its data and the state are built once, so a measurement costs only the calls.
    """

    def __init__(self):
        """Build the reference tree and a closed-loop state of the reference chew."""
        import pinocchio as pin  # heavy (Pinocchio): loaded only when the benchmark runs

        from .pinocchio_model import PinocchioRAPM  # Pinocchio, likewise

        traj = reference_trajectory()
        model = PinocchioRAPM.from_mechanism(load_mechanism())
        st = model.rapm.complete_state(
            model.seed_configuration(traj.q[1200:1201])[0], traj.qd[1200], traj.qdd[1200]
        )
        self._rnea = pin.rnea
        self._args = (model.model, model.model.createData(), st.q, st.v, st.a)
        self._rnea(*self._args)

    def per_call(self, calls: int = 2000, blocks: int = 10) -> float:
        """Seconds per ``pin.rnea`` call now.

        The median over ``blocks`` blocks of the mean per call, so that one disturbed block
        (another process, a page fault) does not move the unit.

        Args:
            calls: calls in all.
            blocks: blocks of ``calls // blocks`` calls.

        Returns:
            Seconds per call.
        """
        rnea, args = self._rnea, self._args
        per_block = max(calls // blocks, 1)
        clock = time.perf_counter
        means = []
        for _ in range(blocks):
            t = clock()
            for _ in range(per_block):
                rnea(*args)
            means.append((clock() - t) / per_block)
        return statistics.median(means)


def rnea_unit(repeat: int = 2000, blocks: int = 10) -> float:
    """The benchmark's unit: one ``pin.rnea`` on the reference tree (``RneaClock.per_call``).

    Args:
        repeat: calls in all (at a closed-loop state of the chew).
        blocks: blocks of ``repeat // blocks`` calls.

    Returns:
        Seconds per call.
    """
    return RneaClock().per_call(repeat, blocks)


class UnitStampedRows(dict):
    """Benchmark rows, each divided by the ``rnea`` unit measured around it.

    The machine's speed drifts during a run (shared cores: one run measured 2.9 us per
    ``pin.rnea`` at its start and 5.2 us a minute later), so a row is never divided by the unit
    of another moment. A batch row (``batch``) is timed in repetitions, each between two
    measurements of the unit, and its ``rnea_units_per_sample`` is the median over the
    repetitions of the time divided by the mean of the two units around it. A per-call row
    (``per_call``) is timed in blocks of calls with the unit measured between the blocks, each
    call divided by its block's unit. Rows timed once (``__setitem__``, ``update``) take the
    mean of the units measured before and after them. Every row keeps its ``seconds`` (the
    median time) and ``rnea_unit_s`` (the median unit around it), and the repetitions or
    blocks it was computed from.

    Args:
        calls: ``pin.rnea`` calls per measurement of the unit between rows.
        calls_between: ``pin.rnea`` calls per measurement between repetitions or blocks.
    """

    def __init__(self, calls: int, calls_between: int = 1000):
        """Measure the unit a first time."""
        super().__init__()
        self.clock = RneaClock()
        self.calls, self.calls_between = calls, calls_between
        self.units = [self.clock.per_call(calls)]

    def stamp(self, calls: int | None = None) -> float:
        """Measure the unit now.

        Args:
            calls: ``pin.rnea`` calls (None: ``calls`` of the constructor).

        Returns:
            The mean of it and the previous measurement (s): the unit of the moment between.
        """
        self.units.append(self.clock.per_call(calls or self.calls, 10))
        return 0.5 * (self.units[-2] + self.units[-1])

    def __setitem__(self, key: str, row: dict) -> None:
        """Store ``row`` (copied), timed once, in the unit of its moment."""
        unit = self.stamp()
        units = row["seconds"] / row["samples"] / unit
        super().__setitem__(key, {**row, "rnea_unit_s": unit, "rnea_units_per_sample": units})

    def update(self, rows: dict) -> None:
        """Store rows timed together (``closed_loop.benchmark``), all with one unit.

        Args:
            rows: key -> row.
        """
        unit = self.stamp()
        for key, row in rows.items():
            units = row["seconds"] / row["samples"] / unit
            super().__setitem__(key, {**row, "rnea_unit_s": unit, "rnea_units_per_sample": units})

    def batch(
        self, key: str, fn: Callable[[], object], repeat: int, samples: int, warmup: int = 1
    ) -> None:
        """Time ``fn()`` (``samples`` samples a call) in repetitions between unit measurements.

        Args:
            key: the row.
            fn: the call to time.
            repeat: timed repetitions.
            samples: samples per call.
            warmup: untimed calls first (JIT, caches).
        """
        for _ in range(warmup):
            fn()
        self.stamp()
        clock = time.perf_counter
        reps = []
        for _ in range(repeat):
            t = clock()
            fn()
            seconds = clock() - t
            reps.append({"seconds": seconds, "rnea_unit_s": self.stamp(self.calls_between)})
        super().__setitem__(
            key,
            {
                "seconds": statistics.median(r["seconds"] for r in reps),
                "samples": samples,
                "rnea_unit_s": statistics.median(r["rnea_unit_s"] for r in reps),
                "rnea_units_per_sample": statistics.median(
                    r["seconds"] / r["rnea_unit_s"] for r in reps
                )
                / samples,
                "repetitions": reps,
            },
        )

    def per_call(self, key: str, fn: Callable[[int], object], calls: int, blocks: int = 10) -> None:
        """Time ``fn(k)``, ``k = 0 .. calls - 1``, call by call, in blocks between units.

        The row's ``rnea_units_per_sample`` and ``p99_rnea_units`` are the median and 99th
        percentile over the calls of each call's time divided by its block's unit.

        Args:
            key: the row.
            fn: ``fn(k)``, one sample a call.
            calls: how many calls.
            blocks: blocks of calls, with the unit measured between them.
        """
        bounds = np.linspace(0, calls, blocks + 1).astype(int)
        times, ratios, block_rows = np.empty(calls), np.empty(calls), []
        clock = time.perf_counter
        self.stamp()
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            for k in range(lo, hi):
                t = clock()
                fn(k)
                times[k] = clock() - t
            unit = self.stamp(self.calls_between)
            ratios[lo:hi] = times[lo:hi] / unit
            median = float(np.median(times[lo:hi]))
            block_rows.append({"calls": int(hi - lo), "median_s": median, "rnea_unit_s": unit})
        super().__setitem__(
            key,
            {
                "seconds": float(np.median(times)),
                "p99_seconds": float(np.percentile(times, 99)),
                "samples": 1,
                "calls": calls,
                "rnea_unit_s": statistics.median(b["rnea_unit_s"] for b in block_rows),
                "rnea_units_per_sample": float(np.median(ratios)),
                "p99_rnea_units": float(np.percentile(ratios, 99)),
                "blocks": block_rows,
            },
        )


def spread(row: dict) -> list[float]:
    """The least and largest ``rnea`` units per sample of a row's repetitions or blocks.

    Args:
        row: a row of ``UnitStampedRows`` (``repetitions`` of a batch row, ``blocks`` of a
            per-call row: their medians; a row timed once has its one value).

    Returns:
        ``[least, largest]``.
    """
    if "repetitions" in row:
        values = [r["seconds"] / r["rnea_unit_s"] / row["samples"] for r in row["repetitions"]]
    elif "blocks" in row:
        values = [b["median_s"] / b["rnea_unit_s"] for b in row["blocks"]]
    else:
        values = [row["rnea_units_per_sample"]]
    return [min(values), max(values)]


def jit_times(smoke: bool) -> dict:
    """Compile time of the kernels, cold and cached.

    Cold is an empty numba cache in a fresh interpreter (skipped in smoke mode), cached a fresh
    interpreter loading the cache; each is the seconds from the first batch solve to a
    constructed ``OnlineInverseDynamics``.

    Args:
        smoke: skip the cold compile.

    Returns:
        ``cold_s`` (None in smoke mode) and ``cached_s``.
    """
    script = (
        "import time, rapm_pin as rp\n"
        "from rapm_pin.online import OnlineInverseDynamics\n"
        "m = rp.load_mechanism(); tr = rp.reference_trajectory().slice(0, 10)\n"
        "t = time.perf_counter()\n"
        "rp.inverse_dynamics(m, tr); rp.inverse_dynamics(m, tr, counterpart=True); "
        "OnlineInverseDynamics(m)\n"
        "print(time.perf_counter() - t)\n"
    )
    src = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]))

    def once(extra: dict) -> float:
        r = subprocess.run(
            [sys.executable, "-c", script],
            capture_output=True,
            text=True,
            env={**env, **extra},
            check=True,
        )
        return float(r.stdout.strip().splitlines()[-1])

    out = {"cold_s": None, "cached_s": None}
    if smoke:
        out["cached_s"] = once({})
        return out
    with tempfile.TemporaryDirectory() as cache:
        out["cold_s"] = once({"NUMBA_CACHE_DIR": cache})
        out["cached_s"] = once({"NUMBA_CACHE_DIR": cache})
    return out


def run(
    smoke: bool = False,
    progress: Callable[[str], None] | None = None,
    long_samples: int | None = None,
) -> dict:
    """Measure every figure of the benchmark in one run and return the report (JSON-ready dict).

    Args:
        smoke: a few samples and repetitions only (checks that it runs, for the test suite).
        progress: called with a one-line message before each stage (``None``: silent).
        long_samples: also time ``rapm solve`` on a trajectory of this many samples and report
            its peak memory (``long_run``; minutes for 1e6), or None.

    Returns:
        The report: versions, ``rnea_unit_s`` (s, the median over the run) and
        ``rnea_unit_range_s``, ``results`` (per method and mechanism: seconds, microseconds and
        ``rnea`` units per sample, each in the unit measured around it, its ``rnea_unit_s``),
        ``targets`` (``TARGETS``: the target, the measured units and whether it is met),
        ``jit``, ``memory`` and the speed-up over the paper's MATLAB times.
    """
    say = progress or (lambda s: None)
    mech = load_mechanism()
    traj = reference_trajectory()
    if smoke:
        traj = traj.slice(1000, 1200)
    N = traj.n_samples
    online = OnlineInverseDynamics(mech, traj.q[0])
    rows = UnitStampedRows(200 if smoke else 5000, 200 if smoke else 1000)
    say(f"rnea unit: {rows.units[0] * 1e6:.2f} us")
    # every registered method, the fast one timed more often (the median of more runs)
    repeats = {m: (3 if smoke else 15) if m == "denoc" else (1 if smoke else 5) for m in METHODS}
    repeats["lagrange"] = min(repeats["lagrange"], 3)  # seconds a call
    for method, rep in repeats.items():
        for kind in KINDS:
            say(f"{method} {kind} ...")
            rows.batch(
                f"{method}/{kind}",
                lambda: inverse_dynamics(mech, traj, method, counterpart=(kind == COUNTERPART)),
                rep,
                N,
            )
    # a controller's call: encoder angles in, torques and HKP forces out, every check included
    sol = inverse_dynamics(mech, traj)
    th, thd, thdd, f = (
        np.ascontiguousarray(a) for a in (sol.theta, sol.theta_d, sol.theta_dd, traj.bite_force)
    )
    calls = 1000 if smoke else 10_000
    tau, hkp, q = np.empty(6), np.empty(2), np.empty(4)
    say(f"online: {calls} calls ...")
    online.q[0] = traj.q[0]

    def online_row(key: str, model, what: str) -> None:
        """Time ``model.compute`` over the chew, call by call; every call must succeed."""
        statuses = set()

        def call(k):
            n = k % N
            statuses.add(model.compute(th[n], thd[n], thdd[n], f[n], tau, hkp))

        rows.per_call(key, call, calls)
        if statuses != {Status.OK}:
            raise RuntimeError(f"online call statuses {statuses} {what}")

    online_row("online/RAPM", online, "on the reference chew")
    rows.per_call(
        "online_solve/RAPM",
        lambda k: online.solve(th[k % N], thd[k % N], thdd[k % N], f[k % N]),
        calls // 10,
    )

    # friction (issue 16): the example, mu 0.1 and motor friction, batch and online
    mech_f = mech.with_friction(
        friction=0.1,
        friction_velocity=1e-3,
        viscous_friction=1e-4,
        coulomb_friction=2e-3,
        coulomb_velocity=0.05,
    )
    say("friction: batch and online ...")
    rows.batch("denoc_friction/RAPM", lambda: inverse_dynamics(mech_f, traj), repeats["denoc"], N)
    online_row(
        "online_friction/RAPM",
        OnlineInverseDynamics(mech_f, traj.q[0]),
        "with friction on the reference chew",
    )
    say("pinocchio: friction and compressive-hkp ...")
    rows.batch(
        "pinocchio_friction/RAPM",
        lambda: inverse_dynamics(mech_f, traj, "pinocchio"),
        repeats["pinocchio"],
        N,
    )
    rows.batch(
        "pinocchio_compressive-hkp/RAPM",
        lambda: inverse_dynamics(mech, traj, "pinocchio", distribution="compressive-hkp"),
        repeats["pinocchio"],
        N,
    )

    # curved jaw joints (issue 26): the plane bent with 16 /m, same tangent plane at home
    from .reports import surface_pair

    mech_q = surface_pair(mech)["quadric"]
    say("quadric HKP surfaces: denoc, pinocchio and online ...")
    for method in ("denoc", "pinocchio"):
        rows.batch(
            f"{method}_quadric/RAPM",
            lambda: inverse_dynamics(mech_q, traj, method),
            repeats[method],
            N,
        )
    sol_q = inverse_dynamics(mech_q, traj)
    th_q, thd_q, thdd_q = (
        np.ascontiguousarray(a) for a in (sol_q.theta, sol_q.theta_d, sol_q.theta_dd)
    )
    online_q = OnlineInverseDynamics(mech_q, traj.q[0])

    def quadric_call(k):
        n = k % N
        status = online_q.compute(th_q[n], thd_q[n], thdd_q[n], f[n], tau, hkp)
        if status != Status.OK:
            raise RuntimeError(f"online call status {status!r} on the quadric chew, sample {n}")

    rows.per_call("online_quadric/RAPM", quadric_call, calls)

    def fk_call(k):  # warm start: the previous sample's pose
        n = k % N
        online.q[0] = traj.q[n - 1] if n else traj.q[0]
        online.forward_kinematics(th[n], q)

    rows.per_call("forward_kinematics_warm/RAPM", fk_call, calls)
    rows.batch(
        "forward_kinematics_batch/RAPM",
        lambda: kinematics.forward_kinematics(mech, sol.theta),
        3,
        N,
    )
    # torque distributions (batch)
    limit = 0.9 * float(np.max(np.abs(sol.tau)))
    for name, opts in (
        ("min-max", {}),
        ("bounded", {"torque_limit": limit}),
        ("compressive-hkp", {}),
    ):
        say(f"distribution {name} ...")
        rows.batch(
            f"distribution_{name}/RAPM",
            lambda: inverse_dynamics(mech, traj, distribution=name, distribution_options=opts),
            3,
            N,
        )
    # closed loop: plant + computed-torque controller, per 1 ms control period
    from . import simulation  # Pinocchio (the plant): loaded only when the benchmark runs

    say("simulate ...")
    duration = 0.02 if smoke else 0.3
    ref = reference_trajectory(duration=duration)
    controller = simulation.ComputedTorque(mech)
    controller_f = simulation.ComputedTorque(mech_f)
    for key, plant, control, repeat in (
        ("simulate/RAPM", simulation.LeanPlant(mech), controller, 3),
        ("simulate_pinocchio_plant/RAPM", simulation.Plant(mech), controller, 1),
        ("simulate_friction/RAPM", simulation.LeanPlant(mech_f), controller_f, 3),
        ("simulate_friction_pinocchio_plant/RAPM", simulation.Plant(mech_f), controller_f, 1),
    ):
        simulation.simulate(plant, control, reference_trajectory(duration=0.005))  # warm-up
        rows.batch(
            key,
            lambda: simulation.simulate(plant, control, ref),
            1 if smoke else repeat,
            ref.n_samples,
            warmup=0,
        )
        rows[key]["per"] = "1 ms period"
    from .closed_loop.benchmark import time_models  # Pinocchio: the generic layer, peer models

    rows.update(time_models(smoke))
    # last: compiling in fresh interpreters disturbs the machine for the rows timed after it
    say("JIT compile (cold and cached, fresh interpreters) ...")
    jit = jit_times(smoke)
    jit["warmup_in_process_s"] = online.warmup_seconds
    unit = statistics.median(rows.units)  # the run's unit, for the figures of no one row
    say(f"rnea unit: median {unit * 1e6:.2f} us over the run")
    for r in rows.values():
        r["us_per_sample"] = r["seconds"] / r["samples"] * 1e6
    for method in repeats:
        rows[f"{method}/RAPM"]["ratio_to_6RSS"] = (
            rows[f"{method}/RAPM"]["seconds"] / rows[f"{method}/6RSS"]["seconds"]
        )
    paper = {**paper_figures.TIME_S, "samples": paper_figures.SAMPLES}
    speedup = {
        kind: paper[kind] / paper["samples"] / (rows[f"denoc/{kind}"]["seconds"] / N)
        for kind in KINDS
    }
    targets = {
        key: {
            "target_rnea_units": target,
            "rnea_units": rows[key]["rnea_units_per_sample"],
            "met": rows[key]["rnea_units_per_sample"] <= target,
            "spread_rnea_units": spread(rows[key]),
        }
        for key, target in TARGETS.items()
    }
    memory = peak_memory(mech, 2.0 if smoke else 60.0)
    say(f"memory: {memory['peak_MB']:.1f} MB for {memory['samples']} samples")
    if long_samples:
        say(f"rapm solve on {long_samples} samples (peak memory, time) ...")
        memory["long_run"] = long_run(long_samples)
        memory["long_run"]["wall_rnea_units_per_sample"] = (
            memory["long_run"]["wall_s"] / long_samples / unit
        )
    return {
        "rapm_pin_version": __version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "smoke": smoke,
        "trajectory_samples": N,
        "rnea_unit_s": unit,
        "rnea_unit_range_s": [min(rows.units), max(rows.units)],
        "results": dict(rows),
        "targets": targets,
        "jit": jit,
        "memory": memory,
        "paper_matlab_s": paper,
        "speedup_over_paper": speedup,
    }


def peak_memory(mech: Mechanism, duration: float) -> dict:
    """Peak traced memory of the DeNOC over a long 1 kHz chew (processed in chunks).

    Args:
        mech: the mechanism.
        duration: the chew's length (s).

    Returns:
        ``duration_s``, ``samples``, ``peak_MB`` (traced), ``seconds`` and the size of the
        input and output arrays ``input_and_output_MB``.
    """
    traj = reference_trajectory(duration=duration)
    tracemalloc.start()
    t = time.perf_counter()
    inverse_dynamics(mech, traj)
    elapsed = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "duration_s": duration,
        "samples": traj.n_samples,
        "peak_MB": peak / 1e6,
        "seconds": elapsed,
        "input_and_output_MB": (traj.n_samples * (1 + 12 + 3 + 6 * 3 + 2) * 8) / 1e6,
    }


#: The help of ``--long-samples`` (``rapm bench`` and ``scripts/benchmark.py``).
LONG_SAMPLES_HELP = (
    "also run rapm solve on a trajectory of this many samples and report its peak memory and "
    "time (1000000: several minutes)"
)


def long_run(samples: int, method: str = "denoc") -> dict:
    """Peak memory and time of ``rapm solve`` on a long trajectory CSV, in a fresh process.

    The trajectory is the reference chew continued at 1 kHz (``reference_trajectory``), written
    with its derivative columns; the solve writes every output (CSV, NPZ, plots). The child's
    peak resident set size is ``getrusage(RUSAGE_CHILDREN).ru_maxrss`` (the largest child of
    this process so far: the JIT-timing interpreters are smaller). Timings on a shared machine
    are noisy: ``cpu_s`` (user + system of the child) is steadier than ``wall_s``.

    Args:
        samples: the number of samples (e.g. 1,000,000: 16.7 minutes at 1 kHz).
        method: the method solved.

    Returns:
        ``samples``, ``csv_MB`` (input), ``peak_rss_MB``, ``wall_s``, ``cpu_s``, and
        ``wall_us_per_sample``.
    """
    import resource

    from .io import write_csv
    from .trajectory import FORCE_COLUMNS, Q_COLUMNS, QD_COLUMNS, QDD_COLUMNS

    traj = reference_trajectory(duration=(samples - 1) / 1000.0)
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "long.csv"
        header = ["t", *Q_COLUMNS, *QD_COLUMNS, *QDD_COLUMNS, *FORCE_COLUMNS]
        write_csv(csv, header, [traj.t, traj.q, traj.qd, traj.qdd, traj.bite_force])
        del traj
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        cmd = [sys.executable, "-m", "rapm_pin.cli", "solve", "--trajectory", str(csv)]
        cmd += ["--method", method, "--out", str(Path(tmp) / "out"), "--quiet"]
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        size = csv.stat().st_size
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "samples": samples,
        "csv_MB": size / 1e6,
        "peak_rss_MB": after.ru_maxrss / 1024.0,  # KiB on Linux
        "wall_s": wall,
        "cpu_s": cpu,
        "wall_us_per_sample": wall / samples * 1e6,
    }


def table(report: dict) -> str:
    """Format a report of :func:`run` as a plain-text table.

    Args:
        report: the report of ``run``.

    Returns:
        The table, one line per timed figure, then the JIT, speed-up, unit and memory lines.
    """
    lines = [
        f"{'':<34}{'s/trajectory':>14}{'us/sample':>12}{'rnea units':>12}"
        f"{'p99 units':>11}{'RAPM/6RSS':>11}"
    ]
    for key, r in report["results"].items():
        ratio = f"{r['ratio_to_6RSS']:.2f}" if "ratio_to_6RSS" in r else ""
        p99 = f"{r['p99_rnea_units']:.2f}" if "p99_rnea_units" in r else ""
        lines.append(
            f"{key:<34}{r['seconds']:>14.4f}{r['us_per_sample']:>12.2f}"
            f"{r['rnea_units_per_sample']:>12.2f}"
            f"{p99:>11}{ratio:>11}"
        )
    lines.append(
        "targets of issues 25 and 26 (rnea units, this run; the least and largest repetition "
        "or block):"
    )
    for key, t in report["targets"].items():
        verdict = "met" if t["met"] else "NOT met"
        lo, hi = t["spread_rnea_units"]
        lines.append(
            f"  {key:<32}{t['rnea_units']:>10.2f} <= {t['target_rnea_units']:<8g}{verdict:<9}"
            f"({lo:.2f}-{hi:.2f})"
        )
    m = report["memory"]
    j = report["jit"]
    cold = "skipped (smoke)" if j["cold_s"] is None else f"{j['cold_s']:.1f} s"
    lines.append(
        f"JIT compile: cold {cold}, cached {j['cached_s']:.2f} s, "
        f"in process {j['warmup_in_process_s']:.3f} s"
    )
    sp = report["speedup_over_paper"]
    lo, hi = report["rnea_unit_range_s"]
    lines.append(
        f"speed-up over the paper's MATLAB (per sample): RAPM {sp['RAPM']:.0f}x, "
        f"6RSS {sp['6RSS']:.0f}x"
    )
    lines.append(
        f"rnea unit: median {report['rnea_unit_s'] * 1e6:.2f} us, "
        f"{lo * 1e6:.2f}-{hi * 1e6:.2f} us over the run (each row in the unit measured "
        "around it); "
        f"{report['trajectory_samples']} samples per trajectory"
    )
    lines.append(
        f"memory: peak {m['peak_MB']:.1f} MB (traced) for a {m['duration_s']:.0f} s chew, "
        f"{m['samples']} samples, in {m['seconds']:.2f} s"
    )
    if "long_run" in m:
        r = m["long_run"]
        lines.append(
            f"rapm solve, {r['samples']} samples ({r['csv_MB']:.0f} MB CSV): peak RSS "
            f"{r['peak_rss_MB']:.0f} MB, {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
            f"{r['wall_rnea_units_per_sample']:.1f} rnea units per sample (wall)"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rapm bench`` (``scripts/benchmark.py``): measure, write the JSON report, print.

    Args:
        argv: the command-line arguments (None: ``sys.argv[1:]``).

    Returns:
        The exit status 0.
    """
    ap = argparse.ArgumentParser(
        prog="rapm bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--smoke", action="store_true", help="a few samples only (checks that it runs)")
    ap.add_argument("--json", default=None, help="write the report here (default: benchmark.json)")
    ap.add_argument("--quiet", "-q", action="store_true")
    ap.add_argument("--long-samples", type=int, default=None, help=LONG_SAMPLES_HELP)
    args = ap.parse_args(argv)
    say = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    report = run(args.smoke, say, args.long_samples)
    out = Path(args.json or "benchmark.json")
    atomic_write_text(out, json.dumps(report, indent=2) + "\n")
    if not args.quiet:
        print(table(report))
        print(f"report: {out}")
    return 0
