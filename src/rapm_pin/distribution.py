"""Torque distribution over the redundancy: ``tau = tau_min + N2 z`` (Eq. 38 plus null space).

``N2 (N, 6, 2)`` is an orthonormal basis of the null space of ``J_theta1^T``: every ``z`` keeps
``J_theta1^T tau = R``. The HKP normal forces are affine in ``z`` as well,
``lambda = lambda_min + Lambda z``, from the 6-D balance of the free end effector; each method
gives its own ``Lambda`` (``denoc.hkp_sensitivity``, ``lagrange.HKPEquations.hkp_sensitivity``,
the Pinocchio layer's unit condyle forces; ``rapm_pin.methods``). Each strategy is a convex
problem in the two coordinates ``z``:

==================  ==========================================  ===============================
strategy            objective                                   constraints
==================  ==========================================  ===============================
``min-norm``        ``|tau|^2`` (the paper, Eq. 38)             none (``z = 0``)
``weighted``        ``tau^T W tau``, ``W`` positive definite    none (closed form)
``min-max``         ``max_i |tau_i|``                           none (LP, HiGHS)
``bounded``         ``|tau|^2``                                 ``|tau_i| <= limit_i`` (QP)
``compressive-hkp`` ``|tau|^2``                                 ``lambda >= margin`` (QP)
``min-hkp-load``    ``|lambda|^2``                              ``|tau_i| <= limit_i`` (QP)
==================  ==========================================  ===============================

With ``solver="exact"`` (the default) every QP and the LP is solved exactly by the compiled
enumeration of ``kernels.distribution`` (in two dimensions the optimum is at the unconstrained
minimum, on one constraint or at a vertex; about 0.2-4 us per sample). ``solver="library"``
keeps the general solvers as the cross-check: ProxQP (proxsuite, warm-started along the
trajectory, then polished on the active set) and scipy's HiGHS (about 1 ms per sample).
Infeasible samples raise ``DistributionError`` listing them, or with ``fallback=True`` keep the
minimum-norm torques and are flagged (the methods flag them; ``rp.inverse_dynamics`` raises).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import friction
from .errors import DistributionError, OptionError
from .kernels import batch

STRATEGIES = ("min-norm", "weighted", "min-max", "bounded", "compressive-hkp", "min-hkp-load")
#: Constraint violation accepted after polishing (N*m or N).
FEASIBILITY_TOL = 1e-9


@dataclass(frozen=True)
class Distributed:
    """Torques and HKP forces of one distribution strategy over a trajectory of ``N`` samples."""

    tau: np.ndarray  # (N, 6)
    hkp_force: np.ndarray  # (N, 2)
    z: np.ndarray  # (N, 2) null-space coordinates
    infeasible: np.ndarray  # (N,) bool: samples that kept the minimum-norm torques
    strategy: str


def null_space_basis(J_theta1: np.ndarray) -> np.ndarray:
    """Return the ``(N, 6, 2)`` orthonormal basis of the null space of ``J_theta1^T``.

    Computed by a Householder QR of ``J`` (kernel ``kernels.distribution.null_space``).

    Args:
        J_theta1: ``(N, 6, 4)`` crank-rate Jacobians (Eq. 25), full column rank.

    Returns:
        ``(N, 6, 2)`` ``N2`` with ``J_theta1^T N2 = 0`` and ``N2^T N2 = E_2``.
    """
    J = np.ascontiguousarray(J_theta1, dtype=float)
    N2 = np.empty((J.shape[0], J.shape[1], J.shape[1] - J.shape[2]))
    batch.null_space_basis(J, N2)
    return N2


def distribute(
    strategy: str,
    tau_min: np.ndarray,
    hkp_min: np.ndarray,
    N2: np.ndarray,
    Lam: np.ndarray,
    *,
    weights: ArrayLike | None = None,
    torque_limit: ArrayLike | None = None,
    margin: float = 0.0,
    fallback: bool = False,
    solver: str = "exact",
) -> Distributed:
    """Choose ``z`` per sample for ``strategy`` (see the module table).

    Args:
        strategy: one of ``STRATEGIES``.
        tau_min: ``(N, 6)`` minimum-norm torques (N*m, Eq. 38).
        hkp_min: ``(N, 2)`` their HKP normal forces (N).
        N2: ``(N, 6, 2)`` orthonormal null-space basis of ``J_theta1^T`` (``null_space_basis``).
        Lam: ``(N, 2, 2)`` change of the HKP forces per unit ``z`` (the method's own model).
        weights: ``weighted``: 6 positive numbers or an SPD ``(6, 6)`` matrix.
        torque_limit: ``bounded``, ``min-hkp-load``: one or 6 positive limits (N*m).
        margin: ``compressive-hkp``: the least normal force (N).
        fallback: keep the minimum-norm torques at infeasible samples and flag them, instead of
            raising.
        solver: ``"exact"`` (compiled enumeration) or ``"library"`` (ProxQP / HiGHS).

    Returns:
        The distributed torques and HKP forces, ``z`` and the infeasible flags.

    Raises:
        DistributionError: infeasible samples without ``fallback`` (indices from 0).
        OptionError: an unknown strategy or solver, bad weights, missing or non-positive torque
            limits (``rp.inverse_dynamics`` checks its options before).
    """
    if strategy not in STRATEGIES:
        raise OptionError(
            f"unknown distribution {strategy!r}; choose one of {', '.join(STRATEGIES)}"
        )
    if solver not in ("exact", "library"):
        raise OptionError(f"unknown solver {solver!r}; choose exact or library")
    N = tau_min.shape[0]
    if solver == "exact":
        lim = strategy_limits(torque_limit, strategy)
        W = weight_matrix(weights) if strategy == "weighted" else np.eye(6)
        tau, hkp = np.array(tau_min, dtype=float), np.array(hkp_min, dtype=float)
        z, infeasible = np.zeros((N, 2)), np.zeros(N, dtype=bool)
        batch.distribute(
            STRATEGIES.index(strategy),
            np.ascontiguousarray(lim, dtype=float),
            float(margin),
            W,
            tau,
            hkp,
            np.ascontiguousarray(N2, dtype=float),
            np.ascontiguousarray(Lam, dtype=float),
            z,
            infeasible,
        )
        check_feasible(strategy, infeasible, fallback)
        return Distributed(tau, hkp, z, infeasible, strategy)
    z = np.zeros((N, 2))
    infeasible = np.zeros(N, dtype=bool)
    if strategy == "weighted":
        W = weight_matrix(weights)
        A = np.swapaxes(N2, 1, 2) @ W @ N2
        b = np.swapaxes(N2, 1, 2) @ (W @ tau_min[..., None])
        z = -np.linalg.solve(A, b)[..., 0]
    elif strategy == "min-max":
        z, infeasible = _min_max(tau_min, N2)
    elif strategy != "min-norm":
        lim = strategy_limits(torque_limit, strategy)
        if strategy == "compressive-hkp":
            # lambda_min + Lam z >= margin   ->   -Lam z <= lambda_min - margin
            C, upper = -Lam, hkp_min - margin
            H, g = np.swapaxes(N2, 1, 2) @ N2, (np.swapaxes(N2, 1, 2) @ tau_min[..., None])[..., 0]
        else:
            # |tau_min + N2 z| <= lim   ->   [N2; -N2] z <= [lim - tau_min; lim + tau_min]
            C = np.concatenate([N2, -N2], axis=1)
            upper = np.concatenate([lim - tau_min, lim + tau_min], axis=1)
            if strategy == "bounded":
                H, g = (
                    np.swapaxes(N2, 1, 2) @ N2,
                    (np.swapaxes(N2, 1, 2) @ tau_min[..., None])[..., 0],
                )
            else:  # min |lambda|^2
                H = np.swapaxes(Lam, 1, 2) @ Lam
                g = (np.swapaxes(Lam, 1, 2) @ hkp_min[..., None])[..., 0]
        z, infeasible = solve_qps(H, g, C, upper)
    check_feasible(strategy, infeasible, fallback)
    z[infeasible] = 0.0
    tau = tau_min + (N2 @ z[..., None])[..., 0]
    hkp = hkp_min + (Lam @ z[..., None])[..., 0]
    return Distributed(tau, hkp, z, infeasible, strategy)


def check_feasible(strategy: str, infeasible: np.ndarray, fallback: bool = False) -> None:
    """Raise ``DistributionError`` listing the flagged samples, unless ``fallback``.

    The indices are those of ``infeasible`` (the chunk loop shifts and times them).

    Args:
        strategy: the distribution strategy (named in the message).
        infeasible: ``(N,)`` bool flags of the samples without a solution.
        fallback: accept them (they keep the minimum-norm torques): no error.

    Raises:
        DistributionError: some samples are flagged and ``fallback`` is False.
    """
    if np.any(infeasible) and not fallback:
        raise DistributionError(strategy, np.flatnonzero(infeasible))


def weight_matrix(weights: ArrayLike | None) -> np.ndarray:
    """``(6, 6)`` SPD weight ``W`` from 6 positive numbers, a matrix, or None (the identity).

    Args:
        weights: ``(6,)`` positive diagonal, a symmetric positive-definite ``(6, 6)`` matrix, or
            None.

    Returns:
        ``(6, 6)`` weight matrix ``W`` of ``tau^T W tau``, scaled to a largest diagonal entry of 1
        (the minimiser does not depend on the scale; weights of 1e-300 would underflow).

    Raises:
        OptionError: neither 6 positive numbers nor an SPD 6 x 6 matrix.
    """
    if weights is None:
        return np.eye(6)
    W = np.asarray(weights, dtype=float)
    W = np.diag(W) if W.ndim == 1 else W
    if (
        W.shape != (6, 6)
        or not np.all(np.isfinite(W))
        or not np.allclose(W, W.T, rtol=1e-5, atol=0.0)
        or not np.linalg.eigvalsh(W / np.max(np.abs(W)))[0] > 0
    ):
        raise OptionError(
            "weights must be 6 positive numbers or a symmetric positive-definite 6x6 matrix"
        )
    return W / np.max(np.diag(W))


def strategy_limits(torque_limit: ArrayLike | None, strategy: str) -> np.ndarray:
    """The ``(6,)`` torque limits a strategy works with (N*m).

    Args:
        torque_limit: one number or ``(6,)`` (N*m), or None.
        strategy: one of ``STRATEGIES``.

    Returns:
        ``(6,)`` positive limits for ``bounded`` and ``min-hkp-load``; zeros (unused) otherwise.

    Raises:
        OptionError: ``bounded`` / ``min-hkp-load`` without limits, or a limit that is not
            positive.
    """
    if strategy not in ("bounded", "min-hkp-load"):
        return np.zeros(6)
    if torque_limit is None:
        raise OptionError(
            f"{strategy} needs torque limits: add torque_limit to every [[chain]] "
            "of the mechanism file or pass torque_limit"
        )
    lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (6,)).copy()
    if not np.all(lim > 0):
        raise OptionError(f"torque limits must be positive, got {lim.tolist()}")
    return lim


def solve_qps(
    H: np.ndarray, g: np.ndarray, C: np.ndarray, upper: np.ndarray, *, eps: float = 1e-11
) -> tuple[np.ndarray, np.ndarray]:
    """``min 1/2 z^T H z + g^T z  s.t.  C z <= upper`` for every sample (``z`` in R^2).

    ProxQP, warm-started from the previous sample, then polished on the active set (exact KKT
    solve).

    Args:
        H: ``(N, 2, 2)`` positive-definite Hessians.
        g: ``(N, 2)`` linear terms.
        C: ``(N, m, 2)`` constraint rows.
        upper: ``(N, m)`` their upper bounds.
        eps: ProxQP's absolute tolerance.

    Returns:
        ``z (N, 2)`` and the ``(N,)`` bool infeasible flags.
    """
    import proxsuite  # optional and heavy: only the library cross-check needs it

    N, m, n = C.shape
    qp = proxsuite.proxqp.dense.QP(n, 0, m)
    qp.settings.eps_abs = eps
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 2000
    qp.settings.verbose = False
    low = np.full(m, -1e20)
    z = np.zeros((N, n))
    infeasible = np.zeros(N, dtype=bool)
    solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    started = False
    for k in range(N):
        if not started:
            qp.init(H[k], g[k], None, None, C[k], low, upper[k])
            qp.solve()
            started = True
        else:
            qp.update(H=H[k], g=g[k], C=C[k], u=upper[k])
            qp.solve(qp.results.x, qp.results.y, qp.results.z)
        x = np.array(qp.results.x)
        x = _polish(H[k], g[k], C[k], upper[k], x)
        viol = np.max(C[k] @ x - upper[k])
        if qp.results.info.status != solved and viol > FEASIBILITY_TOL:
            infeasible[k] = True
            started = False  # a failed solve is no warm start
        elif viol > FEASIBILITY_TOL * max(1.0, np.max(np.abs(upper[k]))):
            infeasible[k] = True
        z[k] = x
    return z, infeasible


def _polish(H, g, C, u, x, tol: float = 1e-7) -> np.ndarray:
    """Exact KKT solve on the constraints active at the solver's ``x`` (at most two in R^2)."""
    slack = u - C @ x
    scale = max(1.0, float(np.max(np.abs(u))))
    n = x.size
    active = np.nonzero(slack < tol * scale)[0]
    if active.size > n:
        active = active[np.argsort(slack[active])[:n]]
    if active.size == 0:
        cand = np.linalg.solve(H, -g) if np.linalg.cond(H) < 1e12 else x
    else:
        A = C[active]
        if np.linalg.matrix_rank(A) < active.size:
            return x
        if active.size == n:
            cand = np.linalg.solve(A, u[active])
        else:
            K = np.block([[H, A.T], [A, np.zeros((active.size, active.size))]])
            if np.linalg.cond(K) > 1e12:
                return x
            cand = np.linalg.solve(K, np.concatenate([-g, u[active]]))[:n]
    if np.max(C @ cand - u) <= FEASIBILITY_TOL * scale:
        obj = lambda y: 0.5 * y @ H @ y + g @ y  # noqa: E731
        if obj(cand) <= obj(x) + 1e-12 * max(1.0, abs(obj(x))):
            return cand
    return x


def _min_max(tau_min: np.ndarray, N2: np.ndarray):
    """Solve ``min t  s.t.  -t <= tau_min + N2 z <= t``, an LP in ``(z1, z2, t)`` per sample.

    HiGHS (scipy), about 2 ms each. (ProxQP reports these LPs primal infeasible, so it is not
    used.)
    """
    from scipy.optimize import linprog  # scipy's optimiser loads only for this cross-check

    N = tau_min.shape[0]
    z = np.zeros((N, 2))
    infeasible = np.zeros(N, dtype=bool)
    c = np.array([0.0, 0.0, 1.0])
    ones = -np.ones((6, 1))
    for k in range(N):
        A = np.block([[N2[k], ones], [-N2[k], ones]])
        b = np.concatenate([-tau_min[k], tau_min[k]])
        r = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * 3, method="highs")
        if r.status != 0:
            infeasible[k] = True
        else:
            z[k] = r.x[:2]
    return z, infeasible


def distribute_with_friction(
    a: np.ndarray,
    G: np.ndarray,
    H: np.ndarray,
    tau_friction: np.ndarray,
    mu: float,
    distribution: str = "min-norm",
    *,
    weights: ArrayLike | None = None,
    torque_limit: ArrayLike | None = None,
    margin: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A strategy on a method's friction family, exactly over the sign quadrants of ``N``.

    The shared step of every method with friction: each builds its own family ``tau_dyn = a +
    sum_k (G_k N_k + mu |N_k| H_k)`` (the independent part), then this minimum norm
    (``friction.min_norm``) or, for the other strategies, ``kernels.batch.distribute_friction``.

    Args:
        a: ``(S, 6)`` torques at zero normal force (N*m).
        G: ``(S, 6, 2)`` torques per unit normal force.
        H: ``(S, 6, 2)`` torques per unit friction magnitude ``mu |N_k|``.
        tau_friction: ``(S, 6)`` motor friction (N*m), added to the delivered torques.
        mu: the HKP Coulomb coefficient.
        distribution: one of ``STRATEGIES``.
        weights: the weights of ``tau_dyn^T W tau_dyn`` (``weighted``; None: the identity).
        torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
        margin: the HKP margin (N) of ``compressive-hkp``.

    Returns:
        ``tau (S, 6)`` delivered, ``N (S, 2)`` normal forces, ``quadrant (S,)`` and
        ``infeasible (S,)`` (all False for ``min-norm`` and ``weighted``).

    Raises:
        OptionError: bad weights, missing or non-positive torque limits.
    """
    a, tau_friction, G, H = (np.ascontiguousarray(v, dtype=float) for v in (a, tau_friction, G, H))
    W = None if weights is None else weight_matrix(weights)
    tau_dyn, N, quadrant = friction.min_norm(a, G, H, mu, W)
    tau = tau_dyn + tau_friction
    infeasible = np.zeros(tau.shape[0], dtype=np.bool_)
    if distribution not in ("min-norm", "weighted"):
        batch.distribute_friction(
            STRATEGIES.index(distribution),
            strategy_limits(torque_limit, distribution),
            float(margin),
            a,
            tau_friction,
            G,
            H,
            mu,
            tau,
            tau_dyn,
            N,
            quadrant,
            infeasible,
        )
    return tau, N, quadrant, infeasible
