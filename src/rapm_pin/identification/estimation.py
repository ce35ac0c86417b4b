"""Estimation of the base parameters from measured motion and motor torques (linear).

Per sample the model is ``J_theta1^T tau = Y_b beta + known`` (``regressor.py``), four
equations, one per task coordinate ``X, Y, alpha, beta``.

Noise model (estimated from the data). Torque noise ``e`` on the six motors, covariance
``diag(s^2) sigma^2``, reaches the projected equations as ``J_theta1^T e``, covariance
``sigma^2 G`` with ``G = J_theta1^T diag(s^2) J_theta1``; what the model misses per task
coordinate (rates estimated from quantised angles, unmodelled effects) adds ``diag(e_j^2)``.
The residual covariance of a sample is ``C = sigma^2 G + diag(e_X^2, e_Y^2, e_alpha^2,
e_beta^2)``: five variance components, estimated from the residuals by least squares on
their second moments (``r r^T`` against ``G`` and the four unit matrices), and the estimate
is iterated (iteratively reweighted least squares, ``IRLS_ITERATIONS``). Every sample is
whitened with the Cholesky factor of its ``C``, so that each task coordinate counts by its own
noise: the roll equation, whose generalised force is ~1000 times smaller than ``X``'s, is not
drowned by it.

Prior (``Prior``, from the nominal file: ``nominal_prior``). ``beta ~ N(beta_0,
diag(w^2))`` with ``w = width max(|beta_0|, scale)`` (``width`` is ``PRIOR_WIDTH`` by default,
i.e. 100 % of the nominal value). The estimate is the posterior mean (ridge regression toward
the nominal): ``(A^T A + W^-2)^-1 (A^T b + W^-2 beta_0)`` in scaled coordinates (``A`` the
whitened base regressor, ``b`` the whitened measurements), solved as one stacked least-squares
problem by QR and SVD. A base parameter whose posterior standard deviation is below
``DATA_SHARE`` times its prior one came from the data (they carry at least three quarters of
its information), otherwise from the prior. Without a prior the estimate is weighted least
squares and refuses a motion that leaves a base parameter unexcited.

Never worse than the prior (``never_worse``, with a prior). On the data, no task coordinate
may be fitted worse than by the prior mean (the nominal file): the estimate minimises the
posterior's objective subject to ``|r_j(beta)|^2 <= |r_j(beta_0)|^2`` per coordinate ``j``
(sums over the samples of the unweighted projected residual). A convex problem (quadratic
objective and constraints, ``beta_0`` feasible), solved through its four Lagrange
multipliers: a binding constraint adds ``mu_j |r_j|^2 / |r_j(beta_0)|^2`` to the objective,
i.e. raises that coordinate's weight until it fits as well as the nominal (where the data's
other coordinates would pull it worse, e.g. rates estimated by a spline on data the nominal
file explains). What remains violated in rounding is closed by the blend ``beta_0 + t
(beta - beta_0)`` with the largest ``t <= 1`` that meets every constraint (``largest_blend``;
``t = 0`` is the nominal itself). ``Estimate.multipliers`` and ``Estimate.blend`` report it.

The residual ``r`` of a sample corresponds to the smallest (weighted) torque change that
explains it, ``delta_tau = diag(s^2) J_theta1 G^-1 r``: its RMS per motor is the reported
residual (the null-space part of measured torques, internal preload, is invisible to any
model). Nothing here depends on how the motion was excited.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize

from .. import kinematics
from ..errors import IdentificationError
from ..mechanism import Mechanism
from ..trajectory import spline_derivatives
from .base_parameters import BaseParameters
from .regressor import ProjectedRegressor
from .regressor_denoc import denoc_regressor

#: Prior standard deviation of a base parameter, as a fraction of ``max(|nominal|, scale)``.
PRIOR_WIDTH = 1.0
#: Posterior over prior standard deviation below which a base parameter came from the data.
DATA_SHARE = 0.5
#: Reweighting passes of the noise model (the components settle in one or two).
IRLS_ITERATIONS = 3
#: Largest condition number of the whitened, scaled base regressor without a prior.
COND_LIMIT = 1e12
#: Relative residual (over the coordinate's RMS) that normalises a never-worse bound at least.
EXACT = 1e-10
#: Task coordinates, the four equations of a sample.
COORDINATES = ("X", "Y", "alpha", "beta")


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior on the base parameters: ``beta ~ N(values, diag(std^2))``.

    Attributes:
        values: ``(n_b,)`` prior means (the nominal file's base parameters).
        std: ``(n_b,)`` prior standard deviations.
    """

    values: np.ndarray
    std: np.ndarray


def nominal_prior(base: BaseParameters, pi_nominal: ArrayLike, width: float = PRIOR_WIDTH) -> Prior:
    """The prior of a nominal file: its base parameters, ``width`` of their size wide.

    Args:
        base: the base parameters.
        pi_nominal: ``(P,)`` the nominal parameter vector (``mechanism_parameters``).
        width: relative prior standard deviation (of ``max(|beta_0|, base.scale)``).

    Returns:
        The ``Prior``.

    Raises:
        IdentificationError: ``width`` not positive and finite.
    """
    if not (np.isfinite(width) and width > 0):
        raise IdentificationError(f"prior width must be positive and finite, got {width!r}")
    beta0 = base.values(np.asarray(pi_nominal, float))
    return Prior(beta0, width * np.maximum(np.abs(beta0), base.scale))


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
        information_root: ``(n_b, n_b)`` ``R`` with ``R^T R`` the inverse covariance of
            ``values / base.scale`` (correlations included).
        coordinate_std: ``(4,)`` estimated model-error standard deviation per task coordinate
            ``e_j`` (N, N*m).
        residual_by_coordinate: ``(4,)`` RMS residual of the projected equations per task
            coordinate (N, N*m).
        source: per base parameter ``"data"`` or ``"prior"`` (``"data"`` without a prior).
        prior: the prior used, or None.
        multipliers: ``(4,)`` Lagrange multipliers of the never-worse constraints per task
            coordinate (0: not binding; module docstring).
        blend: ``t`` of the final blend toward the prior mean (1: none).
        misfit_root: ``(n_b, n_b)`` root of the constrained objective's Hessian (the
            information root with the binding coordinates' weights raised), or None.
    """

    base: BaseParameters
    values: np.ndarray
    std: np.ndarray
    sigma: float
    condition_number: float
    residual_rms: np.ndarray
    n_samples: int
    information_root: np.ndarray | None = None
    coordinate_std: np.ndarray = field(default_factory=lambda: np.zeros(4))
    residual_by_coordinate: np.ndarray = field(default_factory=lambda: np.zeros(4))
    source: tuple[str, ...] = ()
    prior: Prior | None = None
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(4))
    blend: float = 1.0
    misfit_root: np.ndarray | None = None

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
            One dict per base parameter: ``name``, ``expression``, ``value``, ``std``,
            ``relative_std`` (of ``max(|value|, scale)``) and ``source`` (data or prior).
        """
        source = self.source or ("data",) * self.base.size
        rel = self.std / np.maximum(np.abs(self.values), self.base.scale)
        return [
            {
                "name": n,
                "expression": e,
                "value": float(v),
                "std": float(s),
                "relative_std": float(r),
                "source": src,
            }
            for n, e, v, s, r, src in zip(
                self.base.names, self.base.expressions(), self.values, self.std, rel, source
            )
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


def _variance_components(G: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``[sigma^2, e_X^2, e_Y^2, e_alpha^2, e_beta^2]`` of ``C = sigma^2 G + diag(e^2)``.

    Least squares of the residuals' second moments ``r r^T`` (the ten distinct entries per
    sample) on ``G`` and the unit matrices; negative components are set to zero, and
    ``sigma^2`` is kept at least ``1e-6`` of the value that puts all the variance on ``G``
    (``C`` stays positive definite).
    """
    iu = np.triu_indices(4)
    rr = (r[:, :, None] * r[:, None, :])[:, iu[0], iu[1]]  # (N, 10)
    E = (iu[0] == iu[1])[:, None] * (iu[0][:, None] == np.arange(4))  # (10, 4)
    M = np.concatenate([G[:, iu[0], iu[1]][..., None], np.broadcast_to(E, rr.shape + (4,))], -1)
    v = np.linalg.lstsq(M.reshape(-1, 5), rr.reshape(-1), rcond=None)[0]
    all_on_G = float(np.mean(np.einsum("ni,ni->n", r, np.linalg.solve(G, r[..., None])[..., 0])))
    v = np.maximum(v, 0.0)
    v[0] = max(v[0], 1e-6 * all_on_G / 4.0, 1e-300)
    return v


def _posterior(A: np.ndarray, b: np.ndarray, prior_rows, prior_rhs):
    """Stacked least squares ``[A; P] x = [b; p]`` by QR and SVD.

    Returns:
        ``x``, ``sv`` and ``Vt`` of the stacked matrix's ``R`` (the information root is
        ``diag(sv) Vt``), and the singular values of ``A`` alone.
    """
    # the triangular factor of [A b]: R of A and Q^T b in its last column, without forming Q
    n = A.shape[1]
    R_Ab = np.linalg.qr(np.column_stack([A, b]), mode="r")
    R_A, rhs = R_Ab[:n, :n], R_Ab[:n, n]
    sv_A = np.linalg.svd(R_A, compute_uv=False)
    R = R_A
    if prior_rows is not None:
        Q, R = np.linalg.qr(np.vstack([R_A, prior_rows]))
        rhs = Q.T @ np.concatenate([rhs, prior_rhs])
    U, sv, Vt = np.linalg.svd(R)
    with np.errstate(divide="ignore"):
        x = Vt.T @ ((U.T @ rhs) / sv)
    return x, sv, Vt, sv_A


def largest_blend(r0: np.ndarray, d: np.ndarray) -> float:
    """The largest ``t`` in ``[0, 1]`` with ``|r0_j + t d_j| <= |r0_j|`` in every column ``j``.

    Per column ``|r0 + t d|^2 - |r0|^2 = t (t |d|^2 + 2 r0 . d)``: the bound is
    ``t <= -2 r0 . d / |d|^2`` (0 when ``d`` points away, ``r0 . d >= 0``).

    Args:
        r0: ``(N, m)`` residuals of the reference model (the nominal).
        d: ``(N, m)`` their change from the reference to the candidate model.

    Returns:
        ``t`` (1 when the candidate itself meets every bound; 0 is the reference).
    """
    dd = np.einsum("nj,nj->j", d, d)
    rd = np.einsum("nj,nj->j", r0, d)
    t = 1.0
    for a, c in zip(dd, rd):
        if a > 0 and a + 2 * c > 0:  # the candidate is worse in this column
            t = min(t, max(-2 * c / a, 0.0))
    return float(t)


def _never_worse(Ys: np.ndarray, y: np.ndarray, H0: np.ndarray, x: np.ndarray, x0: np.ndarray):
    """The minimiser of ``|H0^(1/2) (z - x)|^2`` with no coordinate's residual above ``x0``'s.

    ``Ys (N, 4, n)``, ``y (N, 4)``: the scaled regression ``Ys z = y``; ``H0`` the posterior's
    Hessian (its minimiser ``x``). The dual (concave in the multipliers ``mu >= 0``) is
    maximised by L-BFGS-B; the constraints are normalised by the nominal's residuals.

    Returns:
        ``z``, ``mu (4,)``, the blend ``t`` and the constrained Hessian ``(n, n)``.
    """
    N = y.shape[0]
    MM = np.einsum("nji,njk->jik", Ys, Ys)  # (4, n, n)
    My = np.einsum("nji,nj->ji", Ys, y)  # (4, n)
    yy = np.einsum("nj,nj->j", y, y)

    def sq(z):  # |r_j(z)|^2 per coordinate
        return np.einsum("i,jik,k->j", z, MM, z) - 2 * My @ z + yy

    limit = sq(x0)
    if np.all(sq(x) <= limit * (1 + 1e-12)):
        return x, np.zeros(4), 1.0, H0
    # normalised by the bound, floored at EXACT of the coordinate (a nominal exact to rounding)
    w = 1.0 / np.maximum(limit, np.maximum(EXACT**2 * yy, 1e-300))
    g0 = H0 @ x

    def solve(mu):
        H = H0 + np.einsum("j,jik->ik", mu * w, MM)
        return np.linalg.solve(H, g0 + (mu * w) @ My), H

    def negative_dual(mu):
        z, _ = solve(mu)
        c = w * (sq(z) - limit)
        dz = z - x
        return -(float(dz @ H0 @ dz) + float(mu @ c)), -c

    res = minimize(
        negative_dual,
        np.zeros(4),
        jac=True,
        bounds=[(0.0, None)] * 4,
        method="L-BFGS-B",
        options={"maxiter": 200, "ftol": 1e-15, "gtol": 1e-12},
    )
    mu = np.maximum(res.x, 0.0)
    z, H = solve(mu)
    r0 = (Ys @ x0 - y).reshape(N, 4)
    t = largest_blend(r0, (Ys @ (z - x0)).reshape(N, 4))
    return x0 + t * (z - x0), mu, t, H


def estimate(
    base: BaseParameters,
    regressor: ProjectedRegressor,
    tau: ArrayLike,
    *,
    torque_std: ArrayLike | None = None,
    prior: Prior | None = None,
    iterations: int = IRLS_ITERATIONS,
    never_worse: bool = True,
) -> Estimate:
    """Iteratively reweighted least squares of the base parameters, with an optional prior.

    The noise model, the prior and the never-worse constraints are those of the module
    docstring.

    Args:
        base: the base parameters of the (nominal) mechanism.
        regressor: the projected regressor on the measured motion (DeNOC or Pinocchio side).
        tau: ``(N, 6)`` measured motor torques (N*m).
        torque_std: ``(6,)`` relative noise level of each motor's torque (default equal); the
            absolute level is estimated from the residual.
        prior: a prior on ``beta`` (``nominal_prior``); None for plain weighted least squares.
        iterations: reweighting passes of the noise model (0: ``C = sigma^2 G`` only, no
            per-coordinate components).
        never_worse: with a prior, no task coordinate fitted worse than by the prior mean.

    Returns:
        The ``Estimate``.

    Raises:
        IdentificationError: bad torque array, fewer equations than base parameters, or (no
            prior) a motion that does not excite every base parameter.
    """
    tau = _check_torques(regressor, tau)
    N, n_m = tau.shape
    n_b = base.size
    if 4 * N <= n_b:
        raise IdentificationError(f"{N} samples give {4 * N} equations for {n_b} base parameters")
    s2 = _variances(torque_std, n_m)
    J = regressor.J_theta1
    G = np.swapaxes(J, 1, 2) @ (s2[:, None] * J)
    Yb = base.regressor(regressor.Y)
    Ys = Yb * base.scale  # scaled columns
    y = regressor.project(tau) - regressor.known

    def whitened(C):
        L = np.linalg.cholesky(C)
        return np.linalg.solve(L, Ys).reshape(-1, n_b), np.linalg.solve(L, y[..., None]).reshape(-1)

    # first pass: C = G (equal motor noise, scale unknown), no prior
    A, b = whitened(G)
    x, sv, Vt, sv_A = _posterior(A, b, None, None)
    cond = float(sv_A[0] / sv_A[-1]) if sv_A[-1] > 0 else np.inf
    if not cond < COND_LIMIT:
        if prior is None:
            weakest = int(np.argmax(np.abs(Vt[-1])))
            raise IdentificationError(
                f"the motion does not excite the base parameters (condition number {cond:.3e}); "
                f"worst determined: {base.names[weakest]}"
            )
        x = prior.values / base.scale  # the unexcited directions start from the prior
    rows = None if prior is None else np.diag(base.scale / prior.std)
    rhs = None if prior is None else prior.values / prior.std
    for _ in range(max(int(iterations), 1)):
        r = y - Ys @ x
        if iterations > 0:
            v = _variance_components(G, r)
        else:  # C = sigma^2 G, sigma^2 from the whitened residual
            dof = A.shape[0] - n_b
            v = np.array([max(float(np.sum((b - A @ x) ** 2)) / dof, 1e-300), 0, 0, 0, 0])
        A, b = whitened(v[0] * G + np.diag(v[1:]))
        x, sv, Vt, sv_A = _posterior(A, b, rows, rhs)
    sigma2, coordinate_var = float(v[0]), v[1:]
    multipliers, blend, misfit_root = np.zeros(4), 1.0, None
    if prior is not None and never_worse:
        H0 = (Vt.T * sv**2) @ Vt
        x, multipliers, blend, H = _never_worse(Ys, y, H0, x, prior.values / base.scale)
        if np.any(multipliers > 0) or blend < 1.0:
            ev, V = np.linalg.eigh(0.5 * (H + H.T))
            misfit_root = np.sqrt(np.maximum(ev, 0.0))[:, None] * V.T
    values = x * base.scale
    with np.errstate(divide="ignore"):
        std = np.sqrt(np.sum((Vt.T / sv) ** 2, axis=1)) * base.scale
    if prior is None:
        source = ("data",) * n_b
    else:
        source = tuple("data" if s < DATA_SHARE * p else "prior" for s, p in zip(std, prior.std))
    r = y - Yb @ values
    delta_tau = s2 * np.einsum("nki,ni->nk", J, np.linalg.solve(G, r[..., None])[..., 0])
    rms = np.sqrt(np.mean(delta_tau**2, axis=0))
    return Estimate(
        base,
        values,
        std,
        float(np.sqrt(sigma2)),
        cond,
        rms,
        N,
        information_root=sv[:, None] * Vt,
        coordinate_std=np.sqrt(coordinate_var),
        residual_by_coordinate=np.sqrt(np.mean(r**2, axis=0)),
        source=source,
        prior=prior,
        multipliers=multipliers,
        blend=blend,
        misfit_root=misfit_root,
    )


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
    prior: Prior | None = None,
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
        prior: a prior on the base parameters (``estimate``).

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
    return estimate(base, reg, tau[keep], torque_std=torque_std, prior=prior), reg
