"""Task-space trajectories: the reference peanut chew, CSV input/output, incisor-path input.

A ``Trajectory`` holds ``t (N,)``, ``q, qd, qdd (N, 4)`` with ``q = [X, Y, alpha, beta]`` (m, rad)
and the bite force ``bite_force (N, 3)`` (N, in ``{S}``, acting on the mandible at the bite point).
"""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .arrays import frozen_array
from .errors import IncisorRollWarning, OptionError, TrajectoryError, WorkspaceError
from .io import atomic_write_text, csv_text
from .kinematics import chain_kinematics, ee_motion, point_jacobian, point_position
from .validation import (
    MAX_ACCELERATION,
    MAX_MEDIAN_STEP,
    MAX_RATE,
    check_derivatives,
    check_sampling,
    warn_irregular,
)

if TYPE_CHECKING:  # the type only: mechanism imports nothing from here, and no cycle forms
    from .mechanism import Mechanism

Q_COLUMNS = ("X", "Y", "alpha", "beta")
QD_COLUMNS = tuple(c + "_d" for c in Q_COLUMNS)
QDD_COLUMNS = tuple(c + "_dd" for c in Q_COLUMNS)
FORCE_COLUMNS = ("Fx", "Fy", "Fz")
INCISOR_COLUMNS = ("x", "y", "z")
#: Columns of the package's own motion files that a trajectory input skips: the parasitic
#: ``Z, gamma`` of ``task.csv`` (they follow from the HKP planes, Eq. 5) and, in
#: ``simulation_<controller>.csv``, the reference, torque and HKP columns beside the motion.
PARASITIC_COLUMNS = ("Z", "gamma")


def _written_beside_the_motion(name: str) -> bool:
    """A column ``rapm`` writes beside a motion that ``read_trajectory_csv`` skips."""
    return (
        name in PARASITIC_COLUMNS
        or name in tuple(c + "_ref" for c in Q_COLUMNS)
        or name.startswith("tau_")
        or name in ("hkp_left", "hkp_right")
    )


#: Fewest samples for which the spline derivative estimate is meaningful.
MIN_SAMPLES = 6


@dataclass(frozen=True)
class Trajectory:
    """Sampled task motion with its derivatives and the bite force.

    Attributes:
        t: ``(N,)`` sample times (s), strictly increasing.
        q: ``(N, 4)`` task poses ``[X, Y, alpha, beta]`` (m, rad).
        qd: ``(N, 4)`` their rates (m/s, rad/s).
        qdd: ``(N, 4)`` their accelerations (m/s^2, rad/s^2).
        bite_force: ``(N, 3)`` force of the food on the mandible (N, in ``{S}``); ``None`` at
            construction means zero.
        source: where the samples come from (file name), used in the error messages.
        check_units: run the plausibility checks of units and sign conventions.

    Raises:
        TrajectoryError: on construction, for a wrong shape, a non-finite value, a bad sampling
            (non-increasing or near-duplicate times) or, with ``check_units``, implausible
            units or an upward bite force; the message names ``source`` and the sample.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    bite_force: np.ndarray | None = None
    source: str = field(default="<memory>", compare=False)
    check_units: bool = field(default=True, compare=False, repr=False)

    def __post_init__(self) -> None:
        """Validate shapes, finiteness, sampling and units; freeze the arrays (read-only)."""
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1:
            raise TrajectoryError(f"{self.source}: t must have shape (N,), got {t.shape}")
        N = t.shape[0]
        if N < 1:
            raise TrajectoryError(f"{self.source}: the trajectory has no samples")
        f = np.zeros((N, 3)) if self.bite_force is None else self.bite_force
        arrays = {"t": t}
        for name, a, width in (
            ("q", self.q, 4),
            ("qd", self.qd, 4),
            ("qdd", self.qdd, 4),
            ("bite_force", f, 3),
        ):
            a = np.asarray(a, dtype=float)
            if a.shape != (N, width):
                raise TrajectoryError(
                    f"{self.source}: {name} must have shape ({N}, {width}), got {a.shape}"
                )
            arrays[name] = a
        for name, a in arrays.items():
            finite = np.isfinite(a.reshape(N, -1)).all(axis=1)
            if not finite.all():
                n = int(np.argmin(finite))
                raise TrajectoryError(
                    f"{self.source}: sample {n} (t = {t[n]:.6g} s): {name} is not finite"
                )
        # strictly increasing, no near-duplicate stamp, seconds (validation.check_sampling)
        check_sampling(self.source, t, check_units=self.check_units)
        if self.check_units:
            _check_units(self.source, arrays)
        for name, a in arrays.items():
            object.__setattr__(self, name, frozen_array(a))

    @property
    def n_samples(self) -> int:
        """Number of samples ``N``."""
        return self.t.shape[0]

    @property
    def sampling(self) -> dict:
        """Median, smallest and largest time step (s) and whether the steps are irregular."""
        return check_sampling(self.source, self.t, check_units=False)

    def __len__(self) -> int:
        """Number of samples ``N``."""
        return self.n_samples

    def slice(self, start: int, stop: int) -> "Trajectory":
        """The samples ``start:stop`` as a new ``Trajectory`` (same source and unit checks).

        Args:
            start: first sample (Python slice semantics).
            stop: one past the last sample.

        Returns:
            The new ``Trajectory`` (``stop - start`` samples).

        Raises:
            TrajectoryError: the slice is empty.
        """
        return Trajectory(
            self.t[start:stop],
            self.q[start:stop],
            self.qd[start:stop],
            self.qdd[start:stop],
            self.bite_force[start:stop],
            source=self.source,
            check_units=self.check_units,
        )


#: Task angles beyond this (rad) look like degrees; positions beyond this (m) like millimetres.
MAX_ANGLE = 1.0
MAX_POSITION = 0.1


def _check_units(source: str, a: dict) -> None:
    """Plausibility of units and sign conventions (a jaw never turns 1 rad or slides 10 cm)."""
    for j, name in enumerate(Q_COLUMNS):
        col = a["q"][:, j]
        limit = MAX_ANGLE if j >= 2 else MAX_POSITION
        bad = np.abs(col) > limit
        if np.any(bad):
            n = int(np.argmax(bad))
            unit, hint = (
                ("rad", "angles look like degrees; give radians")
                if j >= 2
                else ("m", "positions look like millimetres; give metres")
            )
            raise TrajectoryError(
                f"{source}: sample {n} (t = {a['t'][n]:.6g} s): "
                f"{name} = {col[n]:.6g} {unit} is beyond "
                f"+-{limit:g} {unit}: {hint}"
            )
    for key, bounds, unit in (("qd", MAX_RATE, "/s"), ("qdd", MAX_ACCELERATION, "/s^2")):
        for j, name in enumerate(Q_COLUMNS):
            limit, base = (bounds[1], "rad") if j >= 2 else (bounds[0], "m")
            col = a[key][:, j]
            bad = np.abs(col) > limit
            if np.any(bad):
                n = int(np.argmax(bad))
                label = name + ("_d" if key == "qd" else "_dd")
                raise TrajectoryError(
                    f"{source}: sample {n} (t = {a['t'][n]:.6g} s): {label} = {col[n]:.6g} "
                    f"{base}{unit} is beyond +-{limit:g} {base}{unit}: a jump in the path, "
                    f"near-duplicate times or wrong units"
                )
    check_bite_force_direction(source, a["bite_force"])


def check_bite_force_direction(source: str, f: np.ndarray) -> None:
    """Refuse a bite force that points up at most loaded samples (the force on the food).

    Args:
        source: the file's name for the message.
        f: ``(N, 3)`` the force of the food on the mandible (N, in ``{S}``).

    Raises:
        TrajectoryError: ``Fz > 0`` at more than half of the loaded samples.
    """
    loaded = np.linalg.norm(f, axis=1) > 1e-9
    if np.count_nonzero(loaded) and np.count_nonzero(f[loaded, 2] > 0) > 0.5 * np.count_nonzero(
        loaded
    ):
        raise TrajectoryError(
            f"{source}: bite force points up (Fz > 0) at {np.count_nonzero(f[loaded, 2] > 0)} of "
            f"{np.count_nonzero(loaded)} loaded samples: "
            "Fx,Fy,Fz must be the force of the food ON THE MANDIBLE "
            "(it resists closing, so Fz < 0); "
            "negate the columns if they are the force on the food"
        )


# ---------------------------------------------------------------------------------------
# The reference peanut chew: this package's own analytic chew (the paper publishes its chew
# only as plots, Figs. 2-3; docs/reference.md gives the formulas and why)
# ---------------------------------------------------------------------------------------
RAMP_TIME = 0.4
CHEW_FREQUENCY = 1.25  # Hz
BITE_DIRECTION = np.array([-0.15, 0.05, -1.0]) / np.linalg.norm([-0.15, 0.05, -1.0])


def _ramp(t: np.ndarray):
    """C2 ramp ``s = 6u^5 - 15u^4 + 10u^3``, ``u = clip(t/0.4, 0, 1)``, with its derivatives."""
    u = np.clip(t / RAMP_TIME, 0.0, 1.0)
    inside = (t > 0.0) & (t < RAMP_TIME)
    s = 6 * u**5 - 15 * u**4 + 10 * u**3
    s_d = np.where(inside, (30 * u**4 - 60 * u**3 + 30 * u**2) / RAMP_TIME, 0.0)
    s_dd = np.where(inside, (120 * u**3 - 180 * u**2 + 60 * u) / RAMP_TIME**2, 0.0)
    return s, s_d, s_dd


def reference_bite_force(t: np.ndarray) -> np.ndarray:
    """The reference chew's bite force: a decaying sin^2 pulse when each cycle closes.

    Args:
        t: sample times ``(N,)`` (s).

    Returns:
        The force of the food on the mandible ``(N, 3)`` (N, in ``{S}``).
    """
    t = np.asarray(t, dtype=float)
    ph = 2 * np.pi * CHEW_FREQUENCY * t
    k = np.floor(CHEW_FREQUENCY * t)
    phi = np.mod(ph, 2 * np.pi)
    on = phi >= 1.4 * np.pi
    mag = np.where(
        on, 20.0 * 0.75**k * np.sin(np.pi * (phi - 1.4 * np.pi) / (0.6 * np.pi)) ** 2, 0.0
    )
    return mag[:, None] * BITE_DIRECTION


def reference_trajectory(duration: float = 5.0, rate: float = 1000.0) -> Trajectory:
    """The 5 s peanut chew at 1 kHz (5001 samples) with analytic first and second derivatives.

    Args:
        duration: length of the chew (s); the motion starts from rest at home.
        rate: sampling rate (Hz); the samples are ``round(duration * rate) + 1``.

    Returns:
        The reference ``Trajectory`` with the reference bite force (source ``"reference chew"``).
    """
    n = int(round(duration * rate)) + 1
    t = np.linspace(0.0, duration, n)
    return reference_trajectory_at(t)


def reference_trajectory_at(t: np.ndarray) -> Trajectory:
    """The reference chew evaluated at arbitrary times (analytic derivatives).

    Args:
        t: times ``(N,)`` (s), in any order or spacing (finite-difference stencils are fine).

    Returns:
        The ``Trajectory`` at ``t`` with the reference bite force (no unit checks).
    """
    t = np.asarray(t, dtype=float)
    w = 2 * np.pi * CHEW_FREQUENCY
    ph = w * t
    s, s_d, s_dd = _ramp(t)
    c, sn = np.cos(ph), np.sin(ph)
    op = s * (1 - c) / 2
    op_d = s_d * (1 - c) / 2 + s * sn * w / 2
    op_dd = s_dd * (1 - c) / 2 + s_d * sn * w + s * c * w**2 / 2

    def wave(amp, shift):
        sh, ch = np.sin(ph - shift), np.cos(ph - shift)
        return (
            amp * s * sh,
            amp * (s_d * sh + s * w * ch),
            amp * (s_dd * sh + 2 * s_d * w * ch - s * w**2 * sh),
        )

    Y = wave(0.0015, 0.6)
    alpha = wave(0.015, 0.3)
    q = np.column_stack([0.002 * op, Y[0], alpha[0], 0.10 * op])
    qd = np.column_stack([0.002 * op_d, Y[1], alpha[1], 0.10 * op_d])
    qdd = np.column_stack([0.002 * op_dd, Y[2], alpha[2], 0.10 * op_dd])
    # analytic, so any set of times is valid (finite-difference stencils are not a sampling)
    return Trajectory(
        t, q, qd, qdd, reference_bite_force(t), source="reference chew", check_units=False
    )


# ---------------------------------------------------------------------------------------
# Derivative estimation
# ---------------------------------------------------------------------------------------
def spline_derivatives(
    t: np.ndarray, y: np.ndarray, smoothing: float | None = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First and second derivatives of sampled data ``y (N, m)``.

    ``smoothing = 0`` (default): an interpolating quintic spline (exact data, e.g. generated
    trajectories; C4, so accelerations are smooth). ``smoothing = None``: a cubic smoothing
    spline whose penalty is chosen by generalised cross-validation (noisy measured data,
    ``scipy.interpolate.make_smoothing_spline``; about 1 ms per sample and column, so a 5 s chew
    at 1 kHz takes ~20 s; fitting GCV to decimated samples over-smoothed quantised data, so
    it is not done). ``smoothing > 0``: that penalty ``lam``.

    Args:
        t: sample times ``(N,)`` (s), strictly increasing.
        y: samples ``(N, m)``.
        smoothing: ``0``, ``None`` (GCV) or a penalty ``lam > 0``.

    Returns:
        ``y, y_d, y_dd``, each ``(N, m)``: the spline's values and first two derivatives.

    Raises:
        OptionError: a bad ``smoothing``.
        TrajectoryError: scipy cannot fit the smoothing spline (too few points).
    """
    # scipy.interpolate costs ~0.3 s to import: only when derivatives are estimated
    from scipy.interpolate import make_interp_spline, make_smoothing_spline

    smoothing = check_smoothing(smoothing)
    if smoothing == 0.0:
        spl = make_interp_spline(t, y, k=5, axis=0)
        return spl(t), spl.derivative(1)(t), spl.derivative(2)(t)
    try:
        cols = [make_smoothing_spline(t, y[:, j], lam=smoothing) for j in range(y.shape[1])]
    except ValueError as exc:  # scipy: too few points, ill-conditioned penalty
        raise TrajectoryError(f"smoothing spline (lam = {smoothing}): {exc}") from None
    return (
        np.column_stack([c(t) for c in cols]),
        np.column_stack([c.derivative(1)(t) for c in cols]),
        np.column_stack([c.derivative(2)(t) for c in cols]),
    )


def check_smoothing(smoothing: object) -> float | None:
    """Validate a smoothing option.

    Args:
        smoothing: ``None`` (GCV) or a number.

    Returns:
        ``None`` or the penalty as a float (finite, >= 0).

    Raises:
        OptionError: anything else.
    """
    if smoothing is None:
        return None
    try:
        value = float(smoothing)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise OptionError(
            f"smoothing must be None ('gcv') or a finite number >= 0, got {smoothing!r}"
        )
    return value


def trajectory_from_samples(
    t: ArrayLike,
    q: ArrayLike,
    bite_force: ArrayLike | None = None,
    *,
    smoothing: float | None = 0.0,
    source: str = "<memory>",
) -> Trajectory:
    """Trajectory from sampled poses only; velocities and accelerations by ``spline_derivatives``.

    Args:
        t: ``(N,)`` sample times (s), at least ``MIN_SAMPLES``.
        q: ``(N, 4)`` task poses ``[X, Y, alpha, beta]`` (m, rad).
        bite_force: ``(N, 3)`` force of the food on the mandible (N, in ``{S}``), or ``None``.
        smoothing: ``0`` interpolates (the poses are kept exactly), ``None`` chooses the
            smoothing penalty by generalised cross-validation, ``> 0`` is that penalty.
        source: name used in the error messages.

    Returns:
        The ``Trajectory`` with the estimated ``qd, qdd``.

    Raises:
        TrajectoryError: too few samples, bad shapes, non-finite values, bad sampling or a
            spline that cannot be fitted; the message names ``source``.
        OptionError: ``smoothing`` is neither ``None`` nor a finite number >= 0.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    smoothing = check_smoothing(smoothing)
    if t.ndim != 1:
        raise TrajectoryError(f"{source}: t must have shape (N,), got {t.shape}")
    if t.shape[0] < MIN_SAMPLES:
        raise TrajectoryError(
            f"{source}: {t.shape[0]} samples are too few to estimate derivatives "
            f"(need at least {MIN_SAMPLES})"
        )
    Trajectory(
        t, q, np.zeros_like(q), np.zeros_like(q), bite_force, source=source
    )  # validate before fitting
    try:
        q_fit, qd, qdd = spline_derivatives(t, q, smoothing)
    except TrajectoryError as exc:
        raise TrajectoryError(f"{source}: {exc}") from None
    if smoothing == 0.0:
        q_fit = q
    return Trajectory(t, q_fit, qd, qdd, bite_force, source=source)


# ---------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------
def _read_csv_columns(
    path: Path,
    required: tuple[str, ...],
    optional_groups: dict[str, tuple[str, ...]],
    skipped=None,
):
    """Stream a CSV into ``(N, columns)`` floats.

    A few bytes per cell beyond the data: a 10-minute file at 1 kHz is not held as text or lists
    of strings. ``skipped(name)`` is true for known columns that are read but not needed.
    """
    source = str(path)
    try:
        # a BOM (Excel "CSV UTF-8") is not data
        with open(path, encoding="utf-8-sig", newline="") as fh:
            return _parse_csv(source, csv.reader(fh), required, optional_groups, skipped)
    except OSError as exc:
        raise TrajectoryError(f"{source}: cannot read file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise TrajectoryError(f"{source}: not a UTF-8 text file") from None
    except csv.Error as exc:
        raise TrajectoryError(f"{source}: not a CSV file ({exc})") from None


def _parse_csv(
    source: str,
    reader,
    required: tuple[str, ...],
    optional_groups: dict[str, tuple[str, ...]],
    skipped=None,
):
    header = None
    for row in reader:
        if row and not row[0].lstrip().startswith("#"):  # skip comment lines starting with '#'
            header_line, header = reader.line_num, [h.strip() for h in row]
            break
    if header is None:
        raise TrajectoryError(f"{source}: empty file (expected a header {','.join(required)})")
    known = set(required).union(*optional_groups.values())
    if len(header) == 1 and header[0].count(";") >= 1:
        raise TrajectoryError(
            f"{source}: line {header_line}: the header '{header[0]}' is one column: the file "
            "looks separated by ';' (a spreadsheet with a decimal comma?); rapm reads "
            "comma-separated values with a decimal point"
        )
    for name in header:
        if name not in known and not (skipped is not None and skipped(name)):
            optional = "; ".join(",".join(g) for g in optional_groups.values() if g)
            raise TrajectoryError(
                f"{source}: line {header_line}: unknown column '{name}' "
                f"(expected {', '.join(required)}"
                + (f" and optionally {optional})" if optional else ")")
            )
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise TrajectoryError(f"{source}: line {header_line}: column '{dup}' appears twice")
    for name in required:
        if name not in header:
            raise TrajectoryError(f"{source}: line {header_line}: missing column '{name}'")
    present = {}
    for gname, group in optional_groups.items():
        have = [c for c in group if c in header]
        if have and len(have) != len(group):
            missing = [c for c in group if c not in header]
            raise TrajectoryError(
                f"{source}: line {header_line}: column '{missing[0]}' missing "
                f"(the {gname} columns {','.join(group)} come together)"
            )
        present[gname] = bool(have)
    width = len(header)
    blocks, block, line_numbers = [], [], []
    for row in reader:
        if not row or row[0].lstrip().startswith("#"):
            continue
        line_no = reader.line_num
        if len(row) != width:
            raise TrajectoryError(
                f"{source}: line {line_no}: {len(row)} values for {width} columns"
            )
        try:
            block.append([float(cell) for cell in row])
        except ValueError:
            for j, cell in enumerate(row):
                try:
                    float(cell)
                except ValueError:
                    raise TrajectoryError(
                        f"{source}: line {line_no}: column '{header[j]}': "
                        f"'{cell.strip()}' is not a number"
                    ) from None
        line_numbers.append(line_no)
        if len(block) == 8192:
            blocks.append(np.array(block))
            block = []
    if block:
        blocks.append(np.array(block))
    if not blocks:
        raise TrajectoryError(f"{source}: no data rows after the header")
    data = np.concatenate(blocks)
    finite = np.isfinite(data)
    if not finite.all():
        r, j = np.argwhere(~finite)[0]
        raise TrajectoryError(
            f"{source}: line {line_numbers[r]}: column '{header[j]}': "
            f"value {data[r, j]:g} is not finite"
        )
    return {name: data[:, j] for j, name in enumerate(header)}, present, line_numbers


def _check_times(source: str, t: np.ndarray, line_numbers: list[int]) -> None:
    """Apply the sampling rules of ``validation.check_sampling`` with file line numbers.

    Irregular steps give an ``IrregularSamplingWarning``.
    """
    sampling = check_sampling(
        source,
        t,
        max_median_step=MAX_MEDIAN_STEP,
        where=lambda n: f"line {line_numbers[n]}: column 't'",
    )
    warn_irregular(source, sampling)


def read_trajectory_csv(path: str | Path, *, smoothing: float | None = 0.0) -> Trajectory:
    """Read ``t,X,Y,alpha,beta`` [``X_d..beta_d,X_dd..beta_dd``] [``Fx,Fy,Fz``] (SI, radians).

    Without derivative columns, velocities and accelerations come from ``spline_derivatives``
    with the given ``smoothing``. Lines starting with ``#`` are comments. The motion files the
    package writes read back: ``task.csv`` (its parasitic ``Z, gamma`` are skipped: they follow
    from the mechanism's HKP planes) and ``simulation_<controller>.csv`` (the simulated motion;
    its ``*_ref``, ``tau_*`` and ``hkp_*`` columns are skipped).

    Args:
        path: the CSV file (UTF-8, header line first).
        smoothing: for the derivative estimate (see ``trajectory_from_samples``).

    Returns:
        The ``Trajectory``, with ``source`` the file name.

    Raises:
        TrajectoryError: the file cannot be read or is malformed (unknown, missing or duplicate
            column, a non-number, a bad sampling, implausible units, derivative columns that
            do not match the poses); the message names the file and the line or sample.
        OptionError: ``smoothing`` is neither ``None`` nor a finite number >= 0.
    """
    path = Path(path)
    source = str(path)
    cols, present, line_numbers = _read_csv_columns(
        path,
        ("t",) + Q_COLUMNS,
        {"velocity": QD_COLUMNS, "acceleration": QDD_COLUMNS, "bite force": FORCE_COLUMNS},
        skipped=_written_beside_the_motion,
    )
    if present["velocity"] != present["acceleration"]:
        raise TrajectoryError(
            f"{source}: give both the velocity columns {','.join(QD_COLUMNS)} "
            "and the acceleration columns "
            f"{','.join(QDD_COLUMNS)}, or neither"
        )
    t = cols["t"]
    _check_times(source, t, line_numbers)
    q = np.column_stack([cols[c] for c in Q_COLUMNS])
    f = np.column_stack([cols[c] for c in FORCE_COLUMNS]) if present["bite force"] else None
    if present["velocity"]:
        qd = np.column_stack([cols[c] for c in QD_COLUMNS])
        qdd = np.column_stack([cols[c] for c in QDD_COLUMNS])
        traj = Trajectory(t, q, qd, qdd, f, source=source)
        check_derivatives(source, t, q, qd, qdd, Q_COLUMNS)
        return traj
    return trajectory_from_samples(t, q, f, smoothing=smoothing, source=source)


def trajectory_csv_text(traj: Trajectory, *, derivatives: bool = True, force: bool = True) -> str:
    """The CSV text ``read_trajectory_csv`` reads: poses, [derivatives], [bite force] (SI).

    Args:
        traj: the trajectory.
        derivatives: include the velocity and acceleration columns.
        force: include the bite-force columns ``Fx,Fy,Fz``.

    Returns:
        The text, header line first (full float precision).
    """
    cols = ["t", *Q_COLUMNS]
    blocks = [traj.t[:, None], traj.q]
    if derivatives:
        cols += [*QD_COLUMNS, *QDD_COLUMNS]
        blocks += [traj.qd, traj.qdd]
    if force:
        cols += list(FORCE_COLUMNS)
        blocks.append(traj.bite_force)
    return csv_text(cols, blocks)


def write_trajectory_csv(
    traj: Trajectory, path: str | Path, *, derivatives: bool = True, force: bool = True
) -> None:
    """Write ``traj`` as a CSV file that ``read_trajectory_csv`` reads back (SI, radians).

    Args:
        traj: the trajectory to write.
        path: the target file, written atomically (a failed write leaves nothing behind).
        derivatives: include the velocity and acceleration columns.
        force: include the bite-force columns ``Fx,Fy,Fz``.

    Raises:
        OSError: the file cannot be written.
    """
    atomic_write_text(Path(path), trajectory_csv_text(traj, derivatives=derivatives, force=force))


# ---------------------------------------------------------------------------------------
# Incisor-path input (minimum-norm differential inverse kinematics)
# ---------------------------------------------------------------------------------------
def read_incisor_csv(path: str | Path, *, with_roll: bool = False) -> tuple:
    """Read an incisor path ``t,x,y,z`` [``alpha``] [``Fx,Fy,Fz``] (m, rad, in ``{S}``).

    The path fixes three of the four task coordinates; the optional ``alpha`` column (the roll
    of the mandible, rad) fixes the fourth (see ``incisor_to_task``).

    Args:
        path: the CSV file (UTF-8, header line first).
        with_roll: also return the ``alpha`` column.

    Returns:
        ``t, p, f``: times ``(N,)`` (s), incisor positions ``(N, 3)`` (m) and the bite force
        ``(N, 3)`` (N), or ``None`` without force columns; with ``with_roll``,
        ``t, p, alpha, f`` (``alpha (N,)`` rad, or None without the column).

    Raises:
        TrajectoryError: the file cannot be read or is malformed, or its sampling is bad; the
            message names the file and the line.
    """
    path = Path(path)
    cols, present, line_numbers = _read_csv_columns(
        path, ("t",) + INCISOR_COLUMNS, {"roll": ("alpha",), "bite force": FORCE_COLUMNS}
    )
    _check_times(str(path), cols["t"], line_numbers)
    p = np.column_stack([cols[c] for c in INCISOR_COLUMNS])
    f = np.column_stack([cols[c] for c in FORCE_COLUMNS]) if present["bite force"] else None
    if with_roll:
        return cols["t"], p, (cols["alpha"] if present["roll"] else None), f
    if present["roll"]:
        raise TrajectoryError(
            f"{path}: has an alpha column: read it with read_incisor_csv(path, with_roll=True)"
        )
    return cols["t"], p, f


def incisor_to_task(
    mech: Mechanism,
    t: ArrayLike,
    incisor: ArrayLike,
    bite_force: ArrayLike | None = None,
    *,
    q0: ArrayLike | None = None,
    tol: float = 1e-13,
    max_iter: int = 20,
    source: str = "<incisor path>",
    roll: ArrayLike | None = None,
) -> Trajectory:
    """Turn a 3-D incisor path into ``q_EE`` by differential inverse kinematics.

    The path fixes three of the four task coordinates. With ``roll`` (``alpha`` per sample)
    the other three ``X, Y, beta`` solve ``p_I(q) = p_target`` exactly (Newton steps on the
    3x3 Jacobian). Without it the rule is minimum norm: each sample takes the minimum-norm step
    ``dq = J_I^+ (p_target - p_I(q))`` from the previous pose (the 3x4 incisor Jacobian's
    pseudo-inverse), so a roll of the jaw comes out partly as a sideways shift, and an
    ``IncisorRollWarning`` says so. The steps repeat until the incisor is on the path: the
    repetition is the drift correction, so no error accumulates. Velocities and accelerations
    then come from the interpolating spline of ``q``.

    Args:
        mech: the ``Mechanism`` (its incisor point and workspace).
        t: ``(N,)`` sample times (s).
        incisor: ``(N, 3)`` incisor path (m, in ``{S}``).
        bite_force: ``(N, 3)`` force of the food on the mandible (N), or ``None``.
        q0: ``(4,)`` starting pose of the iteration (default home).
        tol: largest incisor error accepted per sample (m).
        max_iter: most minimum-norm steps per sample.
        source: name used in the error messages.
        roll: ``(N,)`` the roll ``alpha`` (rad), or None (minimum norm, with a warning).

    Returns:
        The task ``Trajectory`` whose incisor follows the path.

    Raises:
        TrajectoryError: bad shapes, non-finite values, bad sampling, a path far from the
            incisor's home (a hint when it looks like millimetres), a roll beyond 1 rad
            (degrees?), or a point the iteration cannot reach.
        WorkspaceError: the first pose the cranks cannot reach (names the sample and time).

    Warns:
        IncisorRollWarning: without ``roll``.
    """
    t = np.asarray(t, dtype=float)
    incisor = np.asarray(incisor, dtype=float)
    if t.ndim != 1:
        raise TrajectoryError(f"{source}: t must have shape (N,), got {t.shape}")
    if incisor.ndim != 2 or incisor.shape[1] != 3 or incisor.shape[0] != t.shape[0]:
        raise TrajectoryError(
            f"{source}: incisor path must have shape ({t.shape[0]}, 3), got {incisor.shape}"
        )
    for name, a in (("t", t[:, None]), ("incisor path", incisor)):
        finite = np.isfinite(a).all(axis=1)
        if not finite.all():
            n = int(np.argmin(finite))
            raise TrajectoryError(f"{source}: sample {n}: {name} is not finite")
    check_sampling(source, t)
    r = mech.end_effector.incisor
    _check_incisor_units(mech, t, incisor, roll, source)
    if roll is None:
        warnings.warn(
            f"{source}: the incisor path fixes 3 of the 4 task coordinates; the roll alpha is "
            "chosen by minimum-norm steps (a roll of the jaw comes out partly as a sideways "
            "shift): add an alpha column (rad) to fix it",
            IncisorRollWarning,
            stacklevel=2,
        )
    else:
        roll = np.asarray(roll, dtype=float)
    free = [0, 1, 2, 3] if roll is None else [0, 1, 3]  # with the roll given: X, Y, beta
    q = np.zeros((t.shape[0], 4))
    qk = np.zeros(4) if q0 is None else np.asarray(q0, dtype=float).copy()
    for k in range(t.shape[0]):
        if roll is not None:
            qk[2] = roll[k]
        for _ in range(max_iter):
            m = ee_motion(mech, qk[None])
            err = incisor[k] - point_position(m, r)[0]
            if np.max(np.abs(err)) < tol:
                break
            qk[free] = qk[free] + np.linalg.pinv(point_jacobian(m, r)[0][:, free]) @ err
        else:
            _check_incisor_workspace(mech, t, q[:k], source)
            raise TrajectoryError(
                f"{source}: sample {k} (t = {t[k]:.6g} s): incisor point unreachable "
                f"(residual {np.max(np.abs(err)):.3e} m)"
            )
        q[k] = qk
    # the first pose the cranks cannot reach is the error, before any units hint on q
    _check_incisor_workspace(mech, t, q, source)
    return trajectory_from_samples(t, q, bite_force, smoothing=0.0, source=source)


def first_workspace_error(mech: Mechanism, q: ArrayLike) -> WorkspaceError | None:
    """The ``WorkspaceError`` of the earliest pose of ``q (N, 4)`` outside the workspace, or None.

    ``kinematics.chain_kinematics`` runs its checks one kind after the other over all samples;
    repeating them on the samples before the reported one finds the earliest of any kind.

    Args:
        mech: the ``Mechanism``.
        q: task poses ``(N, 4)`` (m, rad).

    Returns:
        The ``WorkspaceError`` of the earliest bad sample (its ``sample`` index set), or None
        when every pose is inside.
    """
    q = np.asarray(q, dtype=float)
    found = None
    while len(q):
        try:
            chain_kinematics(mech, ee_motion(mech, q), check=True)
            return found
        except WorkspaceError as exc:
            if exc.sample is None:
                return exc
            found, q = exc, q[: exc.sample]
    return found


def check_workspace(mech: Mechanism, q: ArrayLike, t: np.ndarray, source: str) -> None:
    """Raise the ``WorkspaceError`` of the first pose outside the workspace.

    Args:
        mech: the ``Mechanism``.
        q: task poses ``(N, 4)`` (m, rad).
        t: their times ``(N,)`` (s), named in the message.
        source: the input's name, which the message starts with.

    Raises:
        WorkspaceError: the earliest pose outside (source, sample, time and reason).
    """
    err = first_workspace_error(mech, q)
    if err is not None:
        err = err.with_time(t)
        raise WorkspaceError(f"{source}: {err}", err.sample)


def _check_incisor_workspace(mech, t, q, source: str) -> None:
    check_workspace(mech, q, t, source)


def _check_incisor_units(mech, t, incisor, roll, source: str) -> None:
    """The unit hints of ``--trajectory`` for an incisor path: millimetres, degrees."""
    home = point_position(ee_motion(mech, np.zeros((1, 4))), mech.end_effector.incisor)[0]
    far = np.max(np.abs(incisor - home), axis=1) > MAX_POSITION
    if np.any(far):
        n = int(np.argmax(far))
        raise TrajectoryError(
            f"{source}: sample {n} (t = {t[n]:.6g} s): incisor at "
            f"({', '.join(f'{v:.6g}' for v in incisor[n])}) m is more than {MAX_POSITION:g} m "
            f"from its home ({', '.join(f'{v:.6g}' for v in home)}) m: positions look like "
            "millimetres; give metres, in {S}"
        )
    if roll is not None:
        roll = np.asarray(roll, dtype=float)
        if roll.shape != t.shape or not np.isfinite(roll).all():
            raise TrajectoryError(f"{source}: roll alpha must be {t.shape[0]} finite values")
        bad = np.abs(roll) > MAX_ANGLE
        if np.any(bad):
            n = int(np.argmax(bad))
            raise TrajectoryError(
                f"{source}: sample {n} (t = {t[n]:.6g} s): alpha = {roll[n]:.6g} rad is beyond "
                f"+-{MAX_ANGLE:g} rad: angles look like degrees; give radians"
            )
