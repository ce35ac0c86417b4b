"""Sanity bounds on results, against bad input.

A torque or HKP force far beyond the mechanism's static scale is the sign of bad input
(near-duplicate time stamps, a jump in a path, wrong units), not physics.

The static scale of a sample is the load the mechanism carries standing still under its own
weight and the bite force of that sample:

- force scale ``F_s = m_total max(|g|, g_0) + |f|`` (N), ``m_total`` the mass of all 13 bodies
  and ``g_0 = MIN_SCALE_ACCELERATION`` (standard gravity): in low or zero gravity (a bench test,
  a check of the inertial terms alone) the scale is the weight the mechanism would have on
  Earth, never zero (issue 24);
- torque scale ``tau_s = F_s * max_i |G_i S_i|`` (N*m), the same load on the longest crank.

A NaN or infinite torque or force is always beyond the bound.

A result is absurd when ``max_i |tau_i| > SANITY_FACTOR * tau_s`` or ``max_k |N_k| >
SANITY_FACTOR * F_s``. On the reference chew the peak torque is 0.53 ``tau_s`` and the peak HKP
force 0.39 ``F_s``, so the default factor of 1000 leaves three orders of magnitude for fast motions.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .kernels.jit import kernel
from .mechanism import Mechanism

#: Multiple of the static scale beyond which a torque or HKP force is reported as absurd.
SANITY_FACTOR = 1e3
#: Smallest acceleration of the static scale (m/s^2, standard gravity): the scale of a mechanism
#: in zero gravity is its weight on Earth, so valid inertial loads are never refused.
MIN_SCALE_ACCELERATION = 9.80665


def total_mass(mech: Mechanism) -> float:
    """The moving mass of a mechanism.

    Args:
        mech: the mechanism.

    Returns:
        The mass (kg) of the end effector, the six cranks and the six couplers.
    """
    return float(mech.end_effector.mass + np.sum(mech.crank_mass) + np.sum(mech.coupler_mass))


def scale_weight(mech: Mechanism) -> float:
    """The weight term of the static scale, ``m_total max(|g|, MIN_SCALE_ACCELERATION)``.

    Args:
        mech: the mechanism.

    Returns:
        The force (N), > 0 for any mechanism (its masses are positive).
    """
    g = float(np.linalg.norm(mech.gravity))
    return total_mass(mech) * max(g, MIN_SCALE_ACCELERATION)


def static_scales(
    mech: Mechanism, bite_force: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Torque scale (N*m) and force scale (N) per sample.

    Args:
        mech: the mechanism.
        bite_force: ``(N, 3)`` bite force on the mandible (N), or None for none.

    Returns:
        ``tau_s (N,)`` and ``F_s (N,)`` (shape ``(1,)`` without a bite force).
    """
    weight = scale_weight(mech)
    f = np.zeros((1, 3)) if bite_force is None else np.atleast_2d(np.asarray(bite_force, float))
    f = np.ascontiguousarray(f, dtype=float)
    tau_s, F_s = np.empty(f.shape[0]), np.empty(f.shape[0])
    _scales_batch(weight, float(np.max(mech.crank_radius)), f, tau_s, F_s)
    return tau_s, F_s


@kernel(error_model="python")
def sample_scales(weight: float, crank_radius_max: float, bite) -> tuple[float, float]:
    """The static scales of one sample (the one formula; the online kernel calls it too).

    Args:
        weight: ``scale_weight(mech)`` (N).
        crank_radius_max: ``max_i |G_i S_i|`` (m).
        bite: ``(3,)`` bite force (N).

    Returns:
        ``tau_s`` (N*m) and ``F_s`` (N).
    """
    F_s = weight + math.sqrt(bite[0] * bite[0] + bite[1] * bite[1] + bite[2] * bite[2])
    return F_s * crank_radius_max, F_s


@kernel(error_model="python")
def _scales_batch(weight, crank_radius_max, bite, tau_s, F_s):
    for n in range(bite.shape[0]):
        tau_s[n], F_s[n] = sample_scales(weight, crank_radius_max, bite[n])


@kernel(error_model="python")
def first_beyond(weight, crank_radius_max, tau, hkp, bite, factor):
    """The first sample beyond ``factor`` static scales, or -1 (``solve.check_sanity``'s test).

    A sample is beyond when a torque or HKP force is not finite, or ``max_i |tau_i| / tau_s``
    or ``max_k |N_k| / F_s`` is not ``<= factor`` (the same divisions as the numpy path that
    writes the message).

    Args:
        weight: ``scale_weight(mech)`` (N).
        crank_radius_max: ``max_i |G_i S_i|`` (m).
        tau: ``(n, 6)`` torques (N*m).
        hkp: ``(n, 2)`` HKP forces (N), or ``(0, 2)`` for none.
        bite: ``(n, 3)`` or ``(1, 3)`` bite forces (N).
        factor: the bound in static scales.

    Returns:
        The sample's row, or -1.
    """
    for n in range(tau.shape[0]):
        tau_s, F_s = sample_scales(weight, crank_radius_max, bite[n if bite.shape[0] > 1 else 0])
        if not _row_within(tau[n], tau_s, factor):
            return n
        if hkp.shape[0] > 0 and not _row_within(hkp[n], F_s, factor):
            return n
    return -1


@kernel(error_model="python")
def _row_within(row, scale, factor):
    """Whether ``row`` is finite and ``max |row| / scale <= factor``."""
    top = 0.0
    for i in range(row.shape[0]):
        if not math.isfinite(row[i]):
            return False
        top = max(top, abs(row[i]))
    return top / scale <= factor
