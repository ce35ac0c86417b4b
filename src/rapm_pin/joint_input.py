"""Crank angles in, a task ``Trajectory`` out: the encoders' view of a motion (``solve --joints``).

The paper's model is fed by the actuators' encoders: the task poses follow by forward
kinematics (``kinematics.forward_kinematics``), the rates and accelerations by the estimator
``rapm identify`` uses (``identification.estimation``): least squares on the six measured rates
and accelerations where the file has them, else the spline of ``trajectory.spline_derivatives``
on the poses. The file layout is the ``joints.csv`` that ``rapm solve`` and ``rapm excite``
write (``identification.run.read_joints_csv``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .errors import TrajectoryError, WorkspaceError
from .mechanism import Mechanism
from .trajectory import (
    FORCE_COLUMNS,
    MIN_SAMPLES,
    PARASITIC_COLUMNS,
    Q_COLUMNS,
    QD_COLUMNS,
    QDD_COLUMNS,
    Trajectory,
    _check_times,
    _read_csv_columns,
    check_smoothing,
)

#: Crank angles beyond this (rad) look like degrees.
MAX_CRANK_ANGLE = 2 * np.pi


def trajectory_from_joints(
    mech: Mechanism,
    t: ArrayLike,
    theta: ArrayLike,
    theta_d: ArrayLike | None = None,
    theta_dd: ArrayLike | None = None,
    bite_force: ArrayLike | None = None,
    *,
    smoothing: float | None = 0.0,
    source: str = "<crank angles>",
) -> Trajectory:
    """The task ``Trajectory`` of measured crank angles (forward kinematics).

    With ``theta_d`` and ``theta_dd``: ``identification.task_states_from_joints`` (rates and
    accelerations by least squares on ``J_theta1``, Eq. 11); without:
    ``identification.task_states_from_encoders`` (the spline with ``smoothing`` on the poses).

    Args:
        mech: the mechanism.
        t: ``(N,)`` sample times (s).
        theta: ``(N, 6)`` crank angles (rad), chain order of the mechanism file.
        theta_d: ``(N, 6)`` crank rates (rad/s), or None.
        theta_dd: ``(N, 6)`` crank accelerations (rad/s^2), or None (given with ``theta_d``).
        bite_force: ``(N, 3)`` force of the food on the mandible (N, in ``{S}``), or None.
        smoothing: the spline's penalty when the rates are estimated: 0 interpolates (exact
            data), None chooses it by cross-validation, > 0 is that penalty (``1e-6`` suits
            17-bit encoders at 1 kHz).
        source: name used in the error messages.

    Returns:
        The ``Trajectory`` ``q_EE, qd, qdd`` (m, rad) with the bite force.

    Raises:
        TrajectoryError: bad shapes or values, too few samples to estimate rates, rates
            without accelerations, implausible units.
        WorkspaceError: the first sample whose angles do not fit the mechanism (source, sample,
            time; a hint when they look like degrees).
        OptionError: a bad ``smoothing``.
    """
    from .identification.estimation import task_states_from_encoders, task_states_from_joints

    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float)
    smoothing = check_smoothing(smoothing)
    n = mech.n_chains
    if t.ndim != 1 or theta.shape != (t.shape[0], n):
        raise TrajectoryError(
            f"{source}: expected t (N,) and theta (N, {n}), got {t.shape} and {theta.shape}"
        )
    if (theta_d is None) != (theta_dd is None):
        raise TrajectoryError(f"{source}: give both the crank rates and accelerations, or neither")
    finite = np.isfinite(theta).all(axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        raise TrajectoryError(f"{source}: sample {k}: theta is not finite")
    if theta_d is None and t.shape[0] < MIN_SAMPLES:
        raise TrajectoryError(
            f"{source}: {t.shape[0]} samples are too few to estimate rates "
            f"(need at least {MIN_SAMPLES})"
        )
    try:
        if theta_d is None:
            q, qd, qdd = task_states_from_encoders(mech, t, theta, smoothing=smoothing)
        else:
            q, qd, qdd = task_states_from_joints(mech, theta, theta_d, theta_dd)
    except WorkspaceError as exc:
        hint = ""
        if np.abs(theta).max() > MAX_CRANK_ANGLE:
            hint = (
                f" (crank angles up to {np.abs(theta).max():.4g} rad: they look like degrees; "
                "give radians)"
            )
        err = exc.with_time(t) if exc.sample is not None and exc.sample < t.shape[0] else exc
        raise WorkspaceError(f"{source}: {err}{hint}", exc.sample) from None
    return Trajectory(t, q, qd, qdd, bite_force, source=source)


def read_bite_force(path: str | Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Read the bite force ``t,Fx,Fy,Fz`` of a file; a ``task.csv`` of ``rapm solve`` also reads.

    Args:
        path: the file (``t,Fx,Fy,Fz``, or the task layout whose motion columns are skipped).

    Returns:
        ``t (N,)`` (s), ``f (N, 3)`` (N, on the mandible, in ``{S}``) and the line numbers.

    Raises:
        TrajectoryError: unreadable file, a missing or unknown column, a bad number or time.
    """
    task_columns = set(Q_COLUMNS + QD_COLUMNS + QDD_COLUMNS + PARASITIC_COLUMNS)
    cols, _, lines = _read_csv_columns(
        Path(path), ("t", *FORCE_COLUMNS), {}, skipped=task_columns.__contains__
    )
    _check_times(str(path), cols["t"], lines)
    return cols["t"], np.column_stack([cols[c] for c in FORCE_COLUMNS]), lines


def read_joints_trajectory(
    mech: Mechanism,
    path: str | Path,
    *,
    bite: str | Path | None = None,
    smoothing: float | None = 0.0,
) -> Trajectory:
    """Read a ``joints.csv`` (and a bite-force file) into the task ``Trajectory``.

    The layout: ``t``, ``theta_<chain>`` per chain (rad) and optionally ``theta_d_<chain>``,
    ``theta_dd_<chain>`` (rad/s, rad/s^2), as ``rapm solve`` writes it; the bite force
    ``t,Fx,Fy,Fz`` (N, on the mandible, in ``{S}``; ``read_bite_force``) with the same sample
    times.

    Args:
        mech: the mechanism (its chain names are the column names).
        path: the joints file.
        bite: the bite-force file (or a ``task.csv``), or None (no bite force).
        smoothing: see ``trajectory_from_joints``.

    Returns:
        The ``Trajectory`` (source: the joints file).

    Raises:
        TrajectoryError: unreadable or malformed files (naming the file and line).
        IdentificationError: the bite-force file's times differ from the joints file's.
        WorkspaceError: angles that do not fit the mechanism (see ``trajectory_from_joints``).
    """
    from .identification.run import check_same_times, read_joints_csv

    t, theta, theta_d, theta_dd, lines = read_joints_csv(path, mech.chain_names)
    f = None
    if bite is not None:
        t_f, f, bite_lines = read_bite_force(bite)
        check_same_times(str(path), t, str(bite), t_f, bite_lines)
    return trajectory_from_joints(
        mech, t, theta, theta_d, theta_dd, f, smoothing=smoothing, source=str(path)
    )
