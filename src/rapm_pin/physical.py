"""Is a computed answer physical? HKP tension, exceeded torque limits, fallback samples.

A solution can be computed correctly and still not be physical: a negative HKP normal force
means the base pulls the condyle (the jaw joint would separate; Eq. 38's minimum-norm
torques do not keep the contacts compressive), a torque beyond a motor's limit cannot be
applied, and a fallback sample kept the minimum-norm torques where the chosen distribution had
no solution. Each finding is a small JSON-ready dict (``summary.json``) and a one-line warning
(the console); ``Solution.physical_issues`` gives the same to library users.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # the type only: solve imports this module
    from .solve import Solution

#: A normal force below ``-HKP_TOLERANCE`` N is tension (below: rounding of a zero bound).
HKP_TOLERANCE = 1e-9
#: A torque above ``limit * (1 + TORQUE_TOLERANCE)`` exceeds the limit.
TORQUE_TOLERANCE = 1e-9


def hkp_tension(t: ArrayLike, hkp_force: ArrayLike | None) -> dict | None:
    """Samples where an HKP normal force pulls (negative: the condyle would lift off).

    Args:
        t: sample times ``(N,)`` (s).
        hkp_force: HKP normal forces ``(N, 2)`` (N, positive when the base pushes along
            ``+n``), or None (the 6RSS has no HKPs).

    Returns:
        None without HKPs; else ``{"samples", "first_t", "min_force"}``: the number of samples
        with tension, the time of the first (None when there is none) and the smallest normal
        force (N).
    """
    if hkp_force is None:
        return None
    t, f = np.asarray(t, float), np.asarray(hkp_force, float)
    bad = (f < -HKP_TOLERANCE).any(axis=1)
    n = int(np.count_nonzero(bad))
    return {
        "samples": n,
        "first_t": float(t[np.argmax(bad)]) if n else None,
        "min_force": float(f.min()),
    }


def torque_limit_exceeded(t: ArrayLike, tau: ArrayLike, limit: ArrayLike | None) -> dict | None:
    """Samples where a torque exceeds its limit.

    Args:
        t: sample times ``(N,)`` (s).
        tau: torques ``(N, n)`` (N*m).
        limit: one limit or ``n`` (N*m), or None (no limit given).

    Returns:
        None without a limit; else ``{"samples", "first_t", "max_abs_torque", "limit"}``: the
        samples with a torque beyond its limit, the time of the first (None when there is
        none), the largest ``|tau|`` (N*m) and the limits (a list of ``n``).
    """
    if limit is None:
        return None
    t, tau = np.asarray(t, float), np.asarray(tau, float)
    lim = np.broadcast_to(np.asarray(limit, float), tau.shape[1:])
    bad = (np.abs(tau) > lim * (1 + TORQUE_TOLERANCE)).any(axis=1)
    n = int(np.count_nonzero(bad))
    return {
        "samples": n,
        "first_t": float(t[np.argmax(bad)]) if n else None,
        "max_abs_torque": float(np.abs(tau).max()),
        "limit": lim.tolist(),
    }


def issues(sol: Solution, torque_limit: ArrayLike | None = None) -> dict:
    """The physical-validity findings of a solution (the entries of ``summary.json``).

    Args:
        sol: the solution.
        torque_limit: the torque limit(s) to check (N*m), or None.

    Returns:
        ``hkp_tension`` (``hkp_tension``), ``torque_limit_exceeded``
        (``torque_limit_exceeded``) and ``fallback_samples`` (samples that kept the
        minimum-norm torques, ``--fallback``).
    """
    infeasible = sol.extras.get("infeasible")
    return {
        "hkp_tension": hkp_tension(sol.t, sol.hkp_force),
        "torque_limit_exceeded": torque_limit_exceeded(sol.t, sol.tau, torque_limit),
        "fallback_samples": 0 if infeasible is None else int(np.count_nonzero(infeasible)),
    }


def warning_lines(
    found: dict, n_samples: int, distribution: str = "min-norm", *, suggest: bool = True
) -> list[str]:
    """One line per finding of ``issues`` that makes the answer not physical.

    Args:
        found: the result of ``issues``.
        n_samples: the samples solved (the counts are given out of them).
        distribution: the distribution used (the suggestion is left out when it already is
            the one suggested).
        suggest: add the suggested distribution (False: torques that no distribution chose,
            e.g. a PD controller's).

    Returns:
        The warning lines (empty when the answer is physical).
    """
    lines = []
    hkp = found.get("hkp_tension")
    if hkp and hkp["samples"]:
        hint = (
            "; use --distribution compressive-hkp to keep the HKPs pressed"
            if suggest and distribution != "compressive-hkp"
            else ""
        )
        lines.append(
            f"HKP tension at {hkp['samples']} of {n_samples} samples, first at "
            f"t = {hkp['first_t']:.6g} s, min normal force {hkp['min_force']:.4g} N: the condyle "
            f"would lift off its surface{hint}"
        )
    lim = found.get("torque_limit_exceeded")
    if lim and lim["samples"]:
        hint = (
            "; use --distribution bounded to respect it"
            if suggest and distribution not in ("bounded", "min-hkp-load")
            else ""
        )
        lines.append(
            f"torque limit {_limit_text(lim['limit'])} N*m exceeded at {lim['samples']} of "
            f"{n_samples} samples, first at t = {lim['first_t']:.6g} s, "
            f"max |tau| {lim['max_abs_torque']:.4g} N*m{hint}"
        )
    if found.get("fallback_samples"):
        lines.append(
            f"{found['fallback_samples']} of {n_samples} samples had no {distribution} solution "
            "and kept the minimum-norm torques (--fallback; listed in summary.json)"
        )
    return lines


def _limit_text(limit: list[float]) -> str:
    if len(set(limit)) == 1:
        return f"{limit[0]:g}"
    return "(" + ", ".join(f"{v:g}" for v in limit) + ")"
