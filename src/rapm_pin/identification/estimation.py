"""Estimation of the base parameters from measured motion and motor torques (linear).

Per sample the model is ``J_theta1^T tau = Y_b beta + known`` (``regressor.py``). Torque noise
``e`` with covariance ``diag(s^2) sigma^2`` on the six motors reaches the four projected
equations as ``J_theta1^T e``, covariance ``G sigma^2`` with ``G = J_theta1^T diag(s^2)
J_theta1``; weighted least squares whitens every sample with the Cholesky factor of ``G``. The
residual ``r`` of a sample corresponds to the smallest (weighted) torque change that explains
it, ``delta_tau = diag(s^2) J_theta1 G^-1 r``: its RMS per motor is the reported residual (the
null-space part of measured torques, internal preload, is invisible to any model). ``sigma^2``
is estimated from the weighted residual, and the standard deviations of ``beta`` follow from
``sigma^2 (A^T A)^-1`` (``A`` the whitened base regressor). Nothing here depends on how the
motion was excited.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import kinematics
from ..errors import IdentificationError
from ..mechanism import Mechanism
from ..trajectory import spline_derivatives
from .base_parameters import BaseParameters
from .regressor import ProjectedRegressor
from .regressor_denoc import denoc_regressor


@dataclass(frozen=True)
class Estimate:
    """Identified base parameters.

    Attributes:
        base: the base parameters (names, expressions, map from ``pi``).
        values: ``(n_b,)`` estimated ``beta``.
        std: ``(n_b,)`` their standard deviations.
        sigma: estimated torque-noise scale (N*m; per motor ``sigma * s_i``).
        condition_number: of the whitened base regressor with columns scaled by
            ``base.scale`` (how well the motion excites the base parameters).
        residual_rms: ``(6,)`` RMS per motor of the unexplained torques (N*m).
        n_samples: number of samples used.
    """

    base: BaseParameters
    values: np.ndarray
    std: np.ndarray
    sigma: float
    condition_number: float
    residual_rms: np.ndarray
    n_samples: int

    def predict(self, regressor: ProjectedRegressor) -> np.ndarray:
        """Predict the projected torques of another motion.

        Args:
            regressor: the ``ProjectedRegressor`` of that motion (``N`` samples).

        Returns:
            ``J_theta1^T tau = Y_b beta + known`` ``(N, 4)`` (N, N*m).
        """
        return self.base.regressor(regressor.Y) @ self.values + regressor.known

    def relative_errors(self, truth: np.ndarray) -> np.ndarray:
        """``|beta_hat - beta| / max(|beta|, scale)`` per base parameter for the true ``beta``.

        The scale keeps base parameters that are zero (e.g. a balanced crank's ``mc_y``).

        Args:
            truth: the true ``beta`` ``(n_b,)``.

        Returns:
            The relative errors ``(n_b,)``.
        """
        truth = np.asarray(truth, float)
        return np.abs(self.values - truth) / np.maximum(np.abs(truth), self.base.scale)

    def table(self) -> list[dict]:
        """The estimate as a table.

        Returns:
            One dict per base parameter: ``name``, ``expression``, ``value``, ``std``.
        """
        return [
            {"name": n, "expression": e, "value": float(v), "std": float(s)}
            for n, e, v, s in zip(self.base.names, self.base.expressions(), self.values, self.std)
        ]


def _check_torques(regressor: ProjectedRegressor, tau) -> np.ndarray:
    tau = np.asarray(tau, float)
    n = regressor.n_samples
    if tau.shape != (n, regressor.J_theta1.shape[1]):
        raise IdentificationError(
            f"torques must have shape ({n}, {regressor.J_theta1.shape[1]}) to match the "
            f"motion, got {tau.shape}"
        )
    finite = np.isfinite(tau).all(axis=1)
    if not finite.all():
        raise IdentificationError(f"torques: sample {int(np.argmin(finite))} is not finite")
    return tau


def _variances(torque_std, n_m: int) -> np.ndarray:
    s2 = (
        np.ones(n_m)
        if torque_std is None
        else np.broadcast_to(np.asarray(torque_std, float), (n_m,)) ** 2
    )
    if not np.all(np.isfinite(s2) & (s2 > 0)):
        raise IdentificationError(
            f"torque_std must be positive and finite, got {np.sqrt(s2).tolist()}"
        )
    return s2


def _whitened(base: BaseParameters, regressor: ProjectedRegressor, s2: np.ndarray):
    """``G (N, 4, 4)``, its Cholesky factor ``L`` and the whitened scaled base regressor ``A``.

    ``A (4 N, n_b)`` stacks ``L^-1 Y_b diag(base.scale)`` over the samples.
    """
    J = regressor.J_theta1
    G = np.swapaxes(J, 1, 2) @ (s2[:, None] * J)
    L = np.linalg.cholesky(G)
    Yb = base.regressor(regressor.Y) * base.scale  # scaled columns
    return G, L, np.linalg.solve(L, Yb).reshape(-1, base.size)


def condition_number(
    base: BaseParameters, regressor: ProjectedRegressor, *, torque_std: ArrayLike | None = None
) -> float:
    """Condition number of the whitened base regressor with scaled columns on a motion.

    The quantity ``estimate`` reports (``Estimate.condition_number``) without torques: what an
    excitation is designed for (``rapm_pin.identification.excitation``).

    Args:
        base: the base parameters.
        regressor: the projected regressor on the motion.
        torque_std: ``(6,)`` relative noise level per motor (default equal).

    Returns:
        ``sigma_max / sigma_min`` (``inf`` when some base parameter is not excited).
    """
    A = whitened_base_regressor(base, regressor, torque_std=torque_std)
    sv = np.linalg.svd(np.linalg.qr(A, mode="r"), compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def whitened_base_regressor(
    base: BaseParameters, regressor: ProjectedRegressor, *, torque_std: ArrayLike | None = None
) -> np.ndarray:
    """The base regressor as ``estimate`` solves it: columns scaled, rows whitened.

    Args:
        base: the base parameters.
        regressor: the projected regressor on the motion (``N`` samples).
        torque_std: ``(6,)`` relative noise level per motor (default equal).

    Returns:
        ``A (4 N, n_b)``.
    """
    return _whitened(base, regressor, _variances(torque_std, regressor.J_theta1.shape[1]))[2]


def estimate(
    base: BaseParameters,
    regressor: ProjectedRegressor,
    tau: ArrayLike,
    *,
    torque_std: ArrayLike | None = None,
) -> Estimate:
    """Weighted least squares of the base parameters from measured torques.

    Args:
        base: the base parameters of the (nominal) mechanism.
        regressor: the projected regressor on the measured motion (DeNOC or Pinocchio side).
        tau: ``(N, 6)`` measured motor torques (N*m).
        torque_std: ``(6,)`` relative noise level of each motor's torque (default equal); the
            absolute level is estimated from the residual.

    Returns:
        The ``Estimate``.

    Raises:
        IdentificationError: bad torque array, fewer equations than base parameters, or a
            motion that does not excite every base parameter.
    """
    tau = _check_torques(regressor, tau)
    N, n_m = tau.shape
    n_b = base.size
    if 4 * N <= n_b:
        raise IdentificationError(f"{N} samples give {4 * N} equations for {n_b} base parameters")
    s2 = _variances(torque_std, n_m)
    J = regressor.J_theta1
    G, L, A = _whitened(base, regressor, s2)
    y = regressor.project(tau) - regressor.known
    b = np.linalg.solve(L, y[..., None]).reshape(-1)
    Q, R = np.linalg.qr(A)  # then the SVD of the small R (A = Q U S V^T)
    U, sv, Vt = np.linalg.svd(R)
    U = Q @ U
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if not cond < 1e12:
        weakest = int(np.argmax(np.abs(Vt[-1])))
        raise IdentificationError(
            f"the motion does not excite the base parameters (condition number {cond:.3e}); "
            f"worst determined: {base.names[weakest]}"
        )
    x = Vt.T @ ((U.T @ b) / sv)
    r_w = b - A @ x
    dof = A.shape[0] - n_b
    sigma2 = float(r_w @ r_w) / dof
    cov_x = (Vt.T / sv**2) @ Vt
    values = x * base.scale
    std = np.sqrt(sigma2 * np.diag(cov_x)) * base.scale
    r = y - (base.regressor(regressor.Y) @ values)
    delta_tau = s2 * np.einsum("nki,ni->nk", J, np.linalg.solve(G, r[..., None])[..., 0])
    rms = np.sqrt(np.mean(delta_tau**2, axis=0))
    return Estimate(base, values, std, float(np.sqrt(sigma2)), cond, rms, N)


def task_states_from_joints(
    mech: Mechanism,
    theta: ArrayLike,
    theta_d: ArrayLike,
    theta_dd: ArrayLike,
    q0: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Task motion from measured crank angles, rates and accelerations.

    ``q`` by forward kinematics; ``q_EE_dot`` and ``q_EE_ddot`` by least squares on
    ``theta_d = J_theta1 q_EE_dot`` and ``theta_dd = J_theta1 q_EE_ddot + J_theta1_dot q_EE_dot``
    (six equations, four unknowns: the redundant encoders average).

    Args:
        mech: the mechanism.
        theta: ``(N, 6)`` crank angles (rad).
        theta_d: ``(N, 6)`` crank rates (rad/s).
        theta_dd: ``(N, 6)`` crank accelerations (rad/s^2).
        q0: warm start of the forward kinematics (default home).

    Returns:
        ``q, qd, qdd (N, 4)``.
    """
    theta, theta_d, theta_dd = (
        np.atleast_2d(np.asarray(a, float)) for a in (theta, theta_d, theta_dd)
    )
    q = kinematics.forward_kinematics(mech, theta, q0)
    J = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q)).J_theta1
    pinv = np.linalg.solve(np.swapaxes(J, 1, 2) @ J, np.swapaxes(J, 1, 2))  # (J^T J)^-1 J^T
    qd = np.einsum("nij,nj->ni", pinv, theta_d)
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q, qd), check=False)
    J_dot = kinematics.J_theta1_dot(mech, ck)
    qdd = np.einsum("nij,nj->ni", pinv, theta_dd - np.einsum("nkj,nj->nk", J_dot, qd))
    return q, qd, qdd


def task_states_from_encoders(
    mech: Mechanism,
    t: ArrayLike,
    theta: ArrayLike,
    *,
    smoothing: float | None,
    q0: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Task motion from encoder angles alone.

    Forward kinematics of every sample, then rates and accelerations by
    ``rapm_pin.trajectory.spline_derivatives`` on the poses. Choose ``smoothing`` for the data:
    on 17-bit angles at 1 kHz, ``1e-6`` gives accelerations within ~1 % inside the record;
    ``None`` (generalised cross-validation) over-smooths the quantised ``X`` there, and the
    first and last ~0.1 s are biased by the spline's natural end conditions (drop them).

    Args:
        mech: the mechanism.
        t: ``(N,)`` sample times (s).
        theta: ``(N, 6)`` crank angles (rad).
        smoothing: penalty of the smoothing spline (``spline_derivatives``; 0 interpolates).
        q0: warm start of the forward kinematics (default home).

    Returns:
        ``q, qd, qdd (N, 4)`` (``q`` the smoothed poses).
    """
    q = kinematics.forward_kinematics(mech, np.atleast_2d(np.asarray(theta, float)), q0)
    return spline_derivatives(np.asarray(t, float), q, smoothing)


def _measured(name: str, a, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(a, float)
    if a.shape != shape:
        raise IdentificationError(f"{name} must have shape {shape}, got {a.shape}")
    finite = np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    if not finite.all():
        raise IdentificationError(f"{name}: sample {int(np.argmin(finite))} is not finite")
    return a


def identify(
    mech: Mechanism,
    base: BaseParameters,
    t: ArrayLike,
    theta: ArrayLike,
    tau: ArrayLike,
    *,
    bite_force: ArrayLike | None = None,
    theta_d: ArrayLike | None = None,
    theta_dd: ArrayLike | None = None,
    smoothing: float | None = None,
    trim: int = 0,
    torque_std: ArrayLike | None = None,
    regressor: Callable[..., ProjectedRegressor] | None = None,
) -> tuple[Estimate, ProjectedRegressor]:
    """Base parameters from measured crank angles and motor torques (the whole chain).

    With ``theta_d`` and ``theta_dd`` the task motion follows by ``task_states_from_joints``;
    without, by ``task_states_from_encoders`` with ``smoothing``. ``trim`` samples are dropped
    at each end (where spline derivatives are biased) before the weighted least squares.

    Args:
        mech: the nominal mechanism (geometry).
        base: its base parameters (``base_parameters(mech)``).
        t: ``(N,)`` sample times (s).
        theta: ``(N, 6)`` crank angles (rad).
        tau: ``(N, 6)`` motor torques (N*m).
        bite_force: ``(N, 3)`` force of the food on the mandible (N, ``{S}``); default none.
        theta_d: ``(N, 6)`` measured crank rates (rad/s), with ``theta_dd``.
        theta_dd: ``(N, 6)`` measured crank accelerations (rad/s^2).
        smoothing: spline penalty when the rates are estimated (see
            ``task_states_from_encoders``).
        trim: samples dropped at each end.
        torque_std: relative noise level per motor (``estimate``).
        regressor: the construction, ``denoc_regressor`` (default) or ``pinocchio_regressor``.

    Returns:
        The ``Estimate`` and the ``ProjectedRegressor`` of the samples used.

    Raises:
        IdentificationError: arrays of the wrong shape or not finite, too few samples.
        WorkspaceError: angles that do not fit the mechanism (forward kinematics).
    """
    t = np.asarray(t, float)
    if t.ndim != 1:
        raise IdentificationError(f"t must have shape (N,), got {t.shape}")
    N = t.shape[0]
    theta = _measured("theta", theta, (N, 6))
    tau = _measured("tau", tau, (N, 6))
    f = np.zeros((N, 3)) if bite_force is None else _measured("bite_force", bite_force, (N, 3))
    if (theta_d is None) != (theta_dd is None):
        raise IdentificationError(
            "give both theta_d and theta_dd, or neither (then they are estimated)"
        )
    if not 0 <= 2 * trim < N:
        raise IdentificationError(f"trim = {trim} leaves no samples of {N}")
    if theta_d is None:
        q, qd, qdd = task_states_from_encoders(mech, t, theta, smoothing=smoothing)
    else:
        q, qd, qdd = task_states_from_joints(
            mech,
            theta,
            _measured("theta_d", theta_d, (N, 6)),
            _measured("theta_dd", theta_dd, (N, 6)),
        )
    keep = slice(trim, N - trim)
    build = denoc_regressor if regressor is None else regressor
    reg = build(mech, q[keep], qd[keep], qdd[keep], f[keep], w=base.w)
    return estimate(base, reg, tau[keep], torque_std=torque_std), reg
