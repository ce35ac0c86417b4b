"""Credibility checks of an identification: the data before the fit, the result after it.

Before the fit (``check_measurements``): crank angles in radians, given rate and acceleration
columns that integrate to the angles (``validation.check_derivatives``, with the hint of
swapped columns), a bite force that pushes the mandible down (the force of the food on it).

After the fit (``fit_problems``), each a reason to refuse the model:

- explained: the identified model explains less than ``MIN_EXPLAINED`` of the measured
  projected torques' mean square in every task coordinate (noise, another motion's file);
- residual: the whitened residual's mean square per equation ``chi^2 / 4`` exceeds
  ``CHI2_LIMIT`` times the noise the torques themselves show (``torque_noise``: the second
  differences of each motor's torques, robust scale), and the residual is above
  ``RESIDUAL_FLOOR`` of the projected torques (exact data pass whatever their noise floor);
- range: an identified mass or inertia (trace) outside ``[1/f, f]`` times the nominal one
  (``f = MASS_FACTOR`` by default);
- prior: the identified model fits some task coordinate worse than the nominal file
  (``never worse than the prior``).

On a validation motion (``validation_cause``): when every model misses the measured projected
torques alike (each by more than ``VALIDATION_BAD`` in some coordinate, the best within
``ALIKE`` of the worst) the parameters are not to blame; if a bite force at the bite point,
pushing the mandible down, explains at least ``BITE_EXPLAINS`` of the nominal model's residual
and no bite file was given, the hint names the missing bite force.

The likely cause (``likely_cause``) is named from the symptoms: torques of the wrong sign fit
better negated; a residual without a bite force given suggests a bite force was present,
unless the nominal file already fits the data to 1 % in every coordinate (then the fit is
just no better than the nominal, e.g. rates estimated by the spline on the nominal robot).
"""

from __future__ import annotations

import numpy as np

from ..errors import IdentificationError, TrajectoryError
from ..mechanism import Mechanism
from ..trajectory import check_bite_force_direction
from ..validation import check_derivatives
from .estimation import COORDINATES

#: Identified masses and inertias within this factor of the nominal ones (``--mass-factor``).
MASS_FACTOR = 10.0
#: Largest whitened residual mean square over the torques' own noise (3x the noise RMS).
CHI2_LIMIT = 9.0
#: Residual RMS below this fraction of each coordinate's projected torques always passes.
RESIDUAL_FLOOR = 1e-3
#: Fewest fraction of a coordinate's mean square the model must explain (in some coordinate).
MIN_EXPLAINED = 0.5
#: Largest plausible crank angle (rad): beyond, the file holds degrees.
MAX_CRANK_ANGLE = 2 * np.pi
#: A validation motion every model misses by more than this (RMS error / RMS, some coordinate).
VALIDATION_BAD = 0.05
#: ... alike: the best model's worst coordinate error at least this fraction of the worst's.
ALIKE = 0.5
#: Fraction of the residual's mean square a downward bite force must explain to be named.
BITE_EXPLAINS = 0.9


def check_measurements(mech: Mechanism, data: dict, joints: str, bite: str | None) -> None:
    """The checks of the measurement files before anything is fitted.

    Args:
        mech: the nominal mechanism (chain names).
        data: ``t, theta, theta_d, theta_dd, tau, bite_force`` as read (``run._measurements``).
        joints: the joints file's name.
        bite: the bite file's name or None.

    Raises:
        IdentificationError: angles in degrees, rate/acceleration columns that do not
            integrate (the hint names swapped columns or deg/s), a bite force pointing up.
    """
    theta = data["theta"]
    big = np.abs(theta) > MAX_CRANK_ANGLE
    if np.any(big):
        n, k = np.argwhere(big)[0]
        raise IdentificationError(
            f"{joints}: sample {n}: theta_{mech.chain_names[k]} = {theta[n, k]:.6g} rad is beyond "
            f"2 pi: the angles look like degrees; give radians"
        )
    if data["theta_d"] is not None:
        names = tuple(f"theta_{n}" for n in mech.chain_names)
        t, d, dd = data["t"], data["theta_d"], data["theta_dd"]
        try:
            check_derivatives(joints, t, theta, d, dd, names)
        except TrajectoryError as exc:
            message = _joint_columns(str(exc), mech.chain_names)
            try:
                check_derivatives(joints, t, theta, dd, d, names)
            except TrajectoryError:
                raise IdentificationError(message) from None
            raise IdentificationError(
                f"{joints}: the theta_d_* and theta_dd_* columns look swapped (the accelerations "
                f"integrate to the angles, the rates do not): {message}"
            ) from None
    if data["bite_force"] is not None:
        try:
            check_bite_force_direction(str(bite), data["bite_force"])
        except TrajectoryError as exc:
            raise IdentificationError(str(exc)) from None


def _joint_columns(message: str, chains) -> str:
    """``check_derivatives`` names ``<base>_d``: ``joints.csv`` calls them ``theta_d_<chain>``."""
    for n in chains:
        message = message.replace(f"'theta_{n}_dd'", f"'theta_dd_{n}'")
        message = message.replace(f"'theta_{n}_d'", f"'theta_d_{n}'")
    return message


def torque_noise(tau: np.ndarray) -> np.ndarray:
    """Per motor noise standard deviation of sampled torques from their second differences.

    ``d2 = tau[n+1] - 2 tau[n] + tau[n-1]`` has variance ``6 s^2`` for white noise and
    ``~ tau_dd^2 dt^4`` for a smooth signal; the robust scale ``1.4826 MAD`` keeps the rare
    steps out. An upper bound of the white noise (a smooth signal's curvature adds to it).

    Args:
        tau: ``(N, 6)`` measured torques (N*m).

    Returns:
        ``(6,)`` standard deviations (N*m).
    """
    d2 = tau[2:] - 2 * tau[1:-1] + tau[:-2]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return 1.4826 * mad / np.sqrt(6.0)


def explained_fraction(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """``1 - mean(r^2) / mean(P^2)`` per task coordinate.

    Args:
        measured: ``(N, 4)`` measured projected torques.
        predicted: ``(N, 4)`` the model's.

    Returns:
        ``(4,)``.
    """
    return 1.0 - np.mean((predicted - measured) ** 2, 0) / np.maximum(
        np.mean(measured**2, 0), 1e-300
    )


def residual_chi2(J_theta1: np.ndarray, noise: np.ndarray, r: np.ndarray) -> float:
    """Mean square of the residual per equation in units of the torque noise.

    ``mean_n r_n^T (J^T diag(s^2) J)^-1 r_n / 4``: 1 when the residual is the measured noise.

    Args:
        J_theta1: ``(N, 6, 4)``.
        noise: ``(6,)`` per motor standard deviations.
        r: ``(N, 4)`` residual of the projected equations.

    Returns:
        ``chi^2 / (4 N)``.
    """
    s2 = np.maximum(noise, 1e-12 * max(float(noise.max()), 1e-300)) ** 2
    C = np.swapaxes(J_theta1, 1, 2) @ (s2[:, None] * J_theta1)
    return float(np.mean(np.einsum("ni,ni->n", r, np.linalg.solve(C, r[..., None])[..., 0]))) / 4


def _body_values(mech: Mechanism) -> list[tuple[str, float, str]]:
    out = []
    for c in mech.chains:
        out.append((f"{c.name}.crank_mass", c.crank_mass, "kg"))
        out.append(
            (f"{c.name}.crank_inertia (trace)", float(np.trace(c.crank_com_inertia)), "kg m^2")
        )
        out.append((f"{c.name}.coupler_mass", c.coupler_mass, "kg"))
        out.append((f"{c.name}.coupler_inertia", float(c.coupler_inertia[1]), "kg m^2"))
    ee = mech.end_effector
    out.append(("end_effector.mass", ee.mass, "kg"))
    out.append(("end_effector.com_inertia (trace)", float(np.trace(ee.com_inertia)), "kg m^2"))
    return out


def range_problems(nominal: Mechanism, identified: Mechanism, factor: float) -> list[str]:
    """Identified masses and inertias more than ``factor`` from the nominal ones.

    Args:
        nominal: the nominal mechanism.
        identified: the fitted one.
        factor: ``> 1``.

    Returns:
        One message per body value out of range (worst first).
    """
    rows = []
    for (name, v0, unit), (_, v, _) in zip(_body_values(nominal), _body_values(identified)):
        if v0 > 0 and not (v0 / factor <= v <= v0 * factor):
            ratio = v / v0
            how = f"{ratio:.3g} times" if ratio > 1 else f"1/{1 / max(ratio, 1e-300):.3g} of"
            rows.append(
                (
                    abs(np.log(max(ratio, 1e-300))),
                    f"{name} = {v:.3g} {unit} is {how} the "
                    f"nominal {v0:.3g} {unit} (allowed factor {factor:g})",
                )
            )
    return [m for _, m in sorted(rows, reverse=True)]


def fit_problems(
    measured: np.ndarray,
    predicted: dict,
    J_theta1: np.ndarray,
    tau: np.ndarray,
    nominal: Mechanism,
    identified: Mechanism,
    mass_factor: float = MASS_FACTOR,
) -> tuple[list[str], dict]:
    """The credibility checks after the fit (module docstring).

    Args:
        measured: ``(N, 4)`` measured projected torques of the samples used.
        predicted: ``{"consistent": (N, 4), "nominal": (N, 4)}`` the models' predictions.
        J_theta1: ``(N, 6, 4)`` of those samples.
        tau: ``(N, 6)`` their torques.
        nominal: the nominal mechanism.
        identified: the identified one.
        mass_factor: allowed factor of masses and inertias to the nominal ones.

    Returns:
        The problems (messages, empty when credible) and the numbers behind them.
    """
    problems = []
    model = predicted["consistent"]
    explained = explained_fraction(measured, model)
    noise = torque_noise(tau)
    r = model - measured
    chi2 = residual_chi2(J_theta1, noise, r)
    rel = np.sqrt(np.mean(r**2, 0) / np.maximum(np.mean(measured**2, 0), 1e-300))
    rel_nominal = np.sqrt(
        np.mean((predicted["nominal"] - measured) ** 2, 0)
        / np.maximum(np.mean(measured**2, 0), 1e-300)
    )
    if explained.max() < MIN_EXPLAINED:
        problems.append(
            f"the model explains at most {100 * max(explained.max(), 0.0):.3g} % of the measured "
            f"projected torques in any coordinate (needs {100 * MIN_EXPLAINED:g} %)"
        )
    if chi2 > CHI2_LIMIT and rel.max() > RESIDUAL_FLOOR:
        problems.append(
            f"the residual is {np.sqrt(chi2):.3g} times the torques' own noise (limit "
            f"{np.sqrt(CHI2_LIMIT):g}): the model does not explain the data"
        )
    problems += range_problems(nominal, identified, mass_factor)
    worse = [c for c, a, b in zip(COORDINATES, rel, rel_nominal) if a > b and a > RESIDUAL_FLOOR]
    if worse:
        problems.append(
            f"the identified model fits {', '.join(worse)} worse than the nominal file "
            "(a fit no better than its prior)"
        )
    numbers = {
        "explained_fraction": dict(zip(COORDINATES, map(float, explained))),
        "relative_residual": dict(zip(COORDINATES, map(float, rel))),
        "relative_residual_nominal": dict(zip(COORDINATES, map(float, rel_nominal))),
        "residual_over_noise": float(np.sqrt(chi2)),
        "torque_noise": noise.tolist(),
        "thresholds": {
            "chi2_limit": CHI2_LIMIT,
            "residual_floor": RESIDUAL_FLOOR,
            "min_explained": MIN_EXPLAINED,
            "mass_factor": mass_factor,
        },
    }
    return problems, numbers


def validation_cause(
    measured: np.ndarray, predicted: dict, bite_map: np.ndarray, bite_given: bool
) -> str | None:
    """The likely cause when every model misses a validation motion alike (module docstring).

    Args:
        measured: ``(N, 4)`` measured projected torques.
        predicted: ``{model: (N, 4)}`` predictions, ``"nominal"`` among them.
        bite_map: ``(N, 4, 3)`` projected torques of a unit bite force along ``x, y, z`` of
            ``{S}`` at each sample's pose (``regressor_denoc.bite_term``).
        bite_given: whether the validation had a bite file.

    Returns:
        The hint, or None when some model explains the motion.
    """
    rms = np.sqrt(np.maximum(np.mean(measured**2, 0), 1e-300))
    worst = {
        k: float(np.max(np.sqrt(np.mean((p - measured) ** 2, 0)) / rms))
        for k, p in predicted.items()
    }
    best, top = min(worst.values()), max(worst.values())
    if not (best > VALIDATION_BAD and best >= ALIKE * top):
        return None
    alike = (
        f"every model misses the validation motion alike ({100 * best:.3g} to {100 * top:.3g} % "
        "in its worst coordinate): the parameters are not the cause"
    )
    r = measured - predicted["nominal"]
    # per sample the bite force that best explains the residual (3 unknowns, 4 equations)
    Bt = np.swapaxes(bite_map, 1, 2)
    force = np.linalg.solve(Bt @ bite_map, np.einsum("nki,ni->nk", Bt, r)[..., None])[..., 0]
    left = r - np.einsum("nij,nj->ni", bite_map, force)
    explained = 1.0 - float(np.sum((left / rms) ** 2) / np.sum((r / rms) ** 2))
    loaded = np.linalg.norm(force, axis=1) > 1e-9 * max(float(np.abs(force).max()), 1e-300)
    down = np.count_nonzero(force[loaded, 2] < 0) > 0.5 * max(np.count_nonzero(loaded), 1)
    if not bite_given and explained >= BITE_EXPLAINS and down:
        return (
            f"{alike}; a bite force pushing the mandible down explains {100 * explained:.3g} % of "
            "the difference: a bite force was present but not given? (the third --validate "
            "path, bite.csv)"
        )
    return f"{alike}: the wrong files, units or mechanism?"
