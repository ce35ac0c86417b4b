"""Input validation shared by the API and the command line.

Two layers live here, each with its documented bounds:

- trajectories: sampling (``check_sampling``: strictly increasing ``t``, no step shorter than
  ``MIN_STEP_FRACTION`` of the median step, a median step of at most ``MAX_MEDIAN_STEP`` so that
  milliseconds are not read as seconds, irregular steps flagged) and the consistency of given
  derivative columns with the positions (``check_derivatives``);
- arguments: methods, distributions and their options, chunk sizes, frame rates, sanity
  factors (``check_*``), all raising ``OptionError`` with the accepted values.

Mechanism files are validated where they are read (``mechanism``); results are bounded by
``sanity``.
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Callable, Iterable

import numpy as np
from numpy.typing import ArrayLike

from .distribution import STRATEGIES
from .errors import IrregularSamplingWarning, OptionError, TrajectoryError

#: A step shorter than this fraction of the median step is an error: near-duplicate time
#: stamps turn the spline derivatives (and the torques) into nonsense (1e-13 s: 1e15 N*m).
MIN_STEP_FRACTION = 0.25
#: Largest median time step (s): a chewing cycle (~1 Hz) needs at least 20 samples per second;
#: a larger step is taken for times in milliseconds.
MAX_MEDIAN_STEP = 0.05
#: Rates and accelerations no jaw reaches (the reference chew peaks at 0.012 m/s, 0.55 rad/s,
#: 0.15 m/s^2, 5.5 rad/s^2): beyond them the input has a jump, near-duplicate times or wrong
#: units. ``(translation, rotation)`` in m/s, rad/s and m/s^2, rad/s^2.
MAX_RATE = (2.0, 100.0)
MAX_ACCELERATION = (500.0, 1.0e4)
#: Steps that differ from the median step by more than this fraction are flagged as irregular.
IRREGULAR_TOLERANCE = 0.01
#: Largest relative disagreement of given derivative columns with the positions: the RMS of
#: ``q - (q_0 + integral of qd)`` (and of ``qd`` against the integral of ``qdd``) over the
#: column's range. Integrating (a cubic spline of the given rates) keeps noise at its own
#: level; rates in deg/s fail by a factor 57, all-zero columns by about 100 %.
DERIVATIVE_TOL = 0.05
#: Smallest range (m, rad, m/s, rad/s) the misfit is measured against: a constant column with
#: rounding-level rates is not a mismatch.
DERIVATIVE_FLOOR = 1e-6


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """A hint for a mistyped name.

    Args:
        name: what was given.
        choices: the accepted names.

    Returns:
        `` (did you mean 'x'?)`` for the closest of ``choices``, or ``""``.
    """
    close = difflib.get_close_matches(str(name), list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


# ---------------------------------------------------------------------------------------
# trajectories
# ---------------------------------------------------------------------------------------
def check_sampling(
    source: str,
    t: np.ndarray,
    *,
    check_units: bool = True,
    max_median_step: float | None = None,
    where: Callable[[int], str] | None = None,
) -> dict:
    """Validate the time stamps ``t (N,)`` and describe the sampling.

    Args:
        source: file or object name for the messages.
        t: sample times (s).
        check_units: also refuse near-duplicate stamps (off for analytic evaluations at
            arbitrary times).
        max_median_step: refuse a longer median step (s; ``MAX_MEDIAN_STEP`` for files, where
            times in milliseconds are a likely mistake; None for arrays such as static poses).
        where: ``where(n)`` -> location prefix of sample ``n`` (default ``"sample n"``).

    Returns:
        ``{"median_step_s", "min_step_s", "max_step_s", "irregular"}`` (steps None for N < 2).

    Raises:
        TrajectoryError: non-increasing times, a near-duplicate time stamp or times that look
            like milliseconds.

    """
    where = where or (lambda n: f"sample {n}")
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return {"median_step_s": None, "min_step_s": None, "max_step_s": None, "irregular": False}
    dt = np.diff(t)
    if not (dt > 0).all():
        n = int(np.argmin(dt > 0)) + 1
        raise TrajectoryError(
            f"{source}: {where(n)}: times must be strictly increasing "
            f"(t = {t[n]:.9g} s after {t[n - 1]:.9g} s)"
        )
    median = float(np.median(dt))
    short = dt < MIN_STEP_FRACTION * median
    if check_units and short.any():
        n = int(np.argmax(short)) + 1
        raise TrajectoryError(
            f"{source}: {where(n)}: time step {dt[n - 1]:.3g} s after t = {t[n - 1]:.9g} s "
            f"is shorter than "
            f"{MIN_STEP_FRACTION:g} of the median step {median:.3g} s (near-duplicate time stamp)"
        )
    if max_median_step is not None and median > max_median_step:
        raise TrajectoryError(
            f"{source}: median time step {median:.6g} s is longer than {max_median_step:g} s: "
            f"times look like milliseconds; give seconds"
        )
    irregular = bool(np.any(np.abs(dt - median) > IRREGULAR_TOLERANCE * median))
    return {
        "median_step_s": median,
        "min_step_s": float(dt.min()),
        "max_step_s": float(dt.max()),
        "irregular": irregular,
    }


def warn_irregular(source: str, sampling: dict) -> None:
    """Emit an ``IrregularSamplingWarning`` when ``check_sampling`` flagged the steps.

    Args:
        source: the input's name, which the warning starts with.
        sampling: the result of ``check_sampling``.
    """
    if sampling.get("irregular"):
        warnings.warn(
            f"{source}: irregular sampling: steps from {sampling['min_step_s']:.6g} s to "
            f"{sampling['max_step_s']:.6g} s (median {sampling['median_step_s']:.6g} s)",
            IrregularSamplingWarning,
            stacklevel=4,
        )


def _integral_mismatch(t: np.ndarray, y: np.ndarray, y_d: np.ndarray):
    """Per column: the misfit of ``y`` and the integral of ``y_d``, and the ratio of the ranges.

    The misfit is the RMS of ``y - (c + integral of y_d)`` (best constant ``c``) over the larger
    range (at least ``DERIVATIVE_FLOOR``); the ratio is ``ptp(integral) / ptp(y)``.
    """
    # scipy.interpolate costs ~0.3 s to import: only when derivatives are checked
    from scipy.interpolate import make_interp_spline

    integral = make_interp_spline(t, y_d, k=3, axis=0).antiderivative()(t)
    r = y - integral
    r = r - r.mean(axis=0)
    scale = np.maximum(np.maximum(np.ptp(y, axis=0), np.ptp(integral, axis=0)), DERIVATIVE_FLOOR)
    rms = np.sqrt(np.mean(r**2, axis=0))
    return rms / scale, np.ptp(integral, axis=0) / np.maximum(np.ptp(y, axis=0), 1e-300)


def check_derivatives(
    source: str,
    t: ArrayLike,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    names: tuple[str, ...],
) -> None:
    """Check given rate and acceleration columns against the positions (``DERIVATIVE_TOL``).

    Args:
        source: file name for the messages.
        t: ``(N,)`` times (s).
        q: ``(N, m)`` positions.
        qd: ``(N, m)`` their given first derivatives.
        qdd: ``(N, m)`` their given second derivatives.
        names: the ``m`` position column names (``X``...).

    Raises:
        TrajectoryError: naming the column whose rates or accelerations do not integrate to the
            positions (wrong units, zeros, another trajectory's derivatives).

    """
    t = np.asarray(t, dtype=float)
    if t.size < 6:  # too few samples for a meaningful spline comparison
        return
    for label, y, y_d, suffix in (("rates", q, qd, "_d"), ("accelerations", qd, qdd, "_dd")):
        err, ratio = _integral_mismatch(t, np.asarray(y, float), np.asarray(y_d, float))
        j = int(np.argmax(err))
        if err[j] > DERIVATIVE_TOL:
            base = names[j]
            hint = " (all zero)" if not np.any(y_d[:, j]) else ""
            if ratio[j] > 20 and not hint:
                hint = (
                    " (degrees per second? give radians and seconds)"
                    if j >= 2
                    else " (wrong units?)"
                )
            of = base if suffix == "_d" else base + "_d"
            raise TrajectoryError(
                f"{source}: column '{base}{suffix}': {label} do not match the positions '{of}' "
                f"(integral off by {100 * err[j]:.3g} % of the range, "
                f"tolerance {100 * DERIVATIVE_TOL:g} %){hint}"
            )


# ---------------------------------------------------------------------------------------
# arguments
# ---------------------------------------------------------------------------------------
def check_choice(what: str, value: str, choices: Iterable[str]) -> str:
    """Check a choice.

    Args:
        what: the option's name (for the message).
        value: what was given.
        choices: the accepted values.

    Returns:
        ``value``.

    Raises:
        OptionError: ``value`` is not one of ``choices`` (lists them, with a did-you-mean).
    """
    choices = tuple(choices)
    if value not in choices:
        raise OptionError(
            f"unknown {what} {value!r}{did_you_mean(value, choices)}; "
            f"choose one of {', '.join(choices)}"
        )
    return value


def check_positive_int(what: str, value: object) -> int:
    """Check a positive integer.

    Args:
        what: the option's name (for the message).
        value: what was given.

    Returns:
        ``value`` as an int >= 1.

    Raises:
        OptionError: not an integer (a bool is not one), or below 1.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise OptionError(f"{what} must be a positive integer, got {value!r}")
    return int(value)


def check_sanity_factor(value: object) -> float | None:
    """Check the sanity factor (``rapm_pin.sanity``).

    Args:
        value: None (no bound) or a factor > 0 (``inf`` also means no bound).

    Returns:
        The factor, or None for no bound.

    Raises:
        OptionError: not a number, or not > 0.
    """
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"sanity_factor must be a number > 0 or None, got {value!r}") from None
    if not v > 0:
        raise OptionError(f"sanity_factor must be > 0 (inf or None: no bound), got {value!r}")
    return None if math.isinf(v) else v


#: Options of ``distribution_options`` (``rapm_pin.distribution.distribute``).
DISTRIBUTION_OPTIONS = ("weights", "torque_limit", "margin", "fallback", "solver")
#: ``solver``: the compiled exact solvers, or the library ones (ProxQP, HiGHS) as the cross-check.
DISTRIBUTION_SOLVERS = ("exact", "library")


def check_distribution(
    distribution: str,
    options: dict | None,
    *,
    counterpart: bool = False,
    n_chains: int = 6,
    mechanism_limits: ArrayLike | None = None,
) -> dict:
    """Validate a distribution strategy and its options before any sample is solved.

    Args:
        distribution: one of ``rapm_pin.distribution.STRATEGIES``.
        options: ``weights`` (n positive numbers or an SPD n x n matrix), ``torque_limit`` (one
            or n positive numbers, N*m), ``margin`` (finite, N), ``fallback`` (bool).
        counterpart: the 6RSS has no redundancy, so only ``min-norm`` is allowed.
        n_chains: number of actuators.
        mechanism_limits: the mechanism file's torque limits (used when none is given).

    Returns:
        The options as arrays/floats, with ``torque_limit`` filled in for the strategies that
        need it.

    Raises:
        OptionError: unknown strategy or option, wrong shape, non-positive or non-finite value,
            limits missing for ``bounded``/``min-hkp-load``, a strategy for the 6RSS.

    """
    check_choice("distribution", distribution, STRATEGIES)
    if counterpart and distribution != "min-norm":
        raise OptionError(
            f"distribution {distribution!r}: the 6RSS counterpart has no redundancy, "
            f"its torques are unique "
            f"(only min-norm)"
        )
    out = {}
    for key, value in dict(options or {}).items():
        if key not in DISTRIBUTION_OPTIONS:
            raise OptionError(
                f"unknown distribution option {key!r}{did_you_mean(key, DISTRIBUTION_OPTIONS)}; "
                f"accepted: {', '.join(DISTRIBUTION_OPTIONS)}"
            )
        if value is None:
            continue
        if key == "weights":
            out[key] = _weights(value, n_chains)
        elif key == "torque_limit":
            out[key] = _torque_limit(value, n_chains)
        elif key == "margin":
            try:
                margin = float(value)
            except (TypeError, ValueError):
                raise OptionError(f"margin must be a number (N), got {value!r}") from None
            if not math.isfinite(margin):
                raise OptionError(f"margin must be finite (N), got {value!r}")
            out[key] = margin
        elif key == "solver":
            check_choice("solver", value, DISTRIBUTION_SOLVERS)
            out[key] = value
        else:
            if not isinstance(value, (bool, np.bool_)):
                raise OptionError(f"fallback must be True or False, got {value!r}")
            out[key] = bool(value)
    if distribution in ("bounded", "min-hkp-load") and out.get("torque_limit") is None:
        if mechanism_limits is None:
            raise OptionError(
                f"{distribution} needs torque limits: --torque-limit (torque_limit=...) or "
                f"torque_limit in every [[chain]] of the mechanism file"
            )
        out["torque_limit"] = np.asarray(mechanism_limits, dtype=float)
    return out


def _numbers(what: str, value) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"{what} must be numbers, got {value!r}") from None
    if not np.all(np.isfinite(a)):
        raise OptionError(f"{what} must be finite, got {a.tolist()}")
    return a


def _weights(value, n: int) -> np.ndarray:
    W = _numbers("weights", value)
    if W.ndim == 1:
        if W.shape != (n,) or not np.all(W > 0):
            raise OptionError(
                f"weights must be {n} positive numbers (one per chain), got {W.tolist()}"
            )
        return W
    # scale-free: weights of 1e-300 are the identity, not an underflow
    Wn = W / np.max(np.abs(W)) if W.size and np.max(np.abs(W)) > 0 else W
    if W.shape != (n, n) or not np.allclose(Wn, Wn.T) or not np.linalg.eigvalsh(Wn)[0] > 0:
        raise OptionError(
            f"weights must be {n} positive numbers or a symmetric positive-definite {n}x{n} matrix"
        )
    return W


def _torque_limit(value, n: int) -> np.ndarray:
    lim = np.atleast_1d(_numbers("torque_limit", value))
    if lim.ndim != 1 or lim.shape[0] not in (1, n):
        raise OptionError(
            f"torque_limit must be one value or {n} (one per chain, N*m), got {lim.tolist()}"
        )
    if not np.all(lim > 0):
        raise OptionError(f"torque_limit must be positive (N*m), got {lim.tolist()}")
    return np.broadcast_to(lim, (n,)).copy()
