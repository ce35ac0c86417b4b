"""Minimum-norm inverse dynamics of states on the constraints, and the refusal of infeasible ones.

With ``b = M a + h - J_f^T f - tau_p`` (the left side of (*) in :mod:`.model`), ``S^T`` the
actuation matrix and ``N`` a basis of the allowed motions, the torques solve
``(S N)^T tau = N^T b``, written ``P S^T tau = P b`` with the projector ``P = I - V_r V_r^T``
(``V_r``: the independent rows of the SVD of ``J_c``).
Its minimum-norm least-squares solution (truncated SVD of ``P S^T``) is the torque: a
redundantly actuated mechanism has internal torques that do no work. When ``|P S^T tau - P b|``
exceeds ``FEASIBILITY_RTOL (1 + |b|)`` the actuators cannot produce the motion
(under-actuation) and it is refused. Then ``lambda`` is the minimum-norm solution of ``J_c^T
lambda = b - S^T tau``: forces in dependent directions are not determined by rigid bodies.

Pinocchio runs once per sample (rows, drift, ``rnea``); the SVDs and solves run on all samples
at once, so one state (:func:`inverse_dynamics`) is the batch of one
(:func:`inverse_dynamics_samples`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InfeasibleMotionError
from .arguments import configurations, numbers, point_forces, positive
from .rank import DEFAULT_TOLERANCES, single_blas_thread, split_residual
from .results import InverseDynamicsResult, InverseDynamicsSamples

if TYPE_CHECKING:  # the model binds these functions as its methods
    from .model import ConstrainedModel

#: A state given to :func:`inverse_dynamics` must satisfy the constraints to this (m, rad; m/s;
#: m/s^2), times ``1 + |q|, |v|, |a|`` (the default of ``Tolerances.state_tol``).
STATE_TOL = DEFAULT_TOLERANCES.state_tol
#: The actuators must balance ``N^T b`` to this fraction of ``|b|`` (else the motion is refused;
#: the default of ``Tolerances.feasibility_rtol``).
FEASIBILITY_RTOL = DEFAULT_TOLERANCES.feasibility_rtol


def inverse_dynamics(
    cm: ConstrainedModel,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    forces: Iterable[tuple[int, ArrayLike]] = (),
    passive: np.ndarray | None = None,
    *,
    state_tol: float | None = None,
) -> InverseDynamicsResult:
    """Minimum-norm actuator torques and constraint forces at a state on the constraints.

    One sample of :func:`inverse_dynamics_samples` (the same computation, module equations).

    Args:
        cm: the constrained model (``self`` of :meth:`.ConstrainedModel.inverse_dynamics`).
        q: ``(nq,)`` configuration.
        v: ``(nv,)`` velocity.
        a: ``(nv,)`` acceleration.
        forces: external point forces ``[(frame_id, f (3,))]`` in world axes (N).
        passive: ``(nv,)`` passive joint torques ``tau_p`` acting on the tree (springs, dampers).
        state_tol: tolerance on the state's constraint residuals (default
            ``cm.tolerances.state_tol``).

    Returns:
        The :class:`~.results.InverseDynamicsResult`.

    Raises:
        InfeasibleMotionError: the state is off the constraints (the message names the
            constraint), or the actuators cannot produce the motion (``residual`` holds the
            unbalanced generalised force).
        ArgumentError: an argument of the wrong kind or shape, or not finite (named).

    """
    where, nv = "inverse_dynamics", cm.model.nv
    q = configurations(where, "q", cm.model, q, False)
    v, a = numbers(where, "v", v, (nv,)), numbers(where, "a", a, (nv,))
    forces = point_forces(where, cm, forces, None)
    passive = None if passive is None else numbers(where, "passive", passive, (nv,))
    state_tol = (
        cm.tolerances.state_tol if state_tol is None else positive(where, "state_tol", state_tol)
    )
    batch = _samples(
        cm,
        q[None],
        v[None],
        a[None],
        [(frame_id, f[None]) for frame_id, f in forces],
        None if passive is None else passive[None],
        state_tol,
        lambda n: "",
    )
    rank = int(batch.rank[0])
    return InverseDynamicsResult(
        batch.tau[0],
        cm.split(batch.lam[0]),
        float(batch.residual[0]),
        rank,
        cm.model.nv - rank,
        int(batch.internal[0]),
        batch.lam[0],
    )


def inverse_dynamics_samples(
    cm: ConstrainedModel,
    Q: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    forces: Sequence[tuple[int, np.ndarray]] = (),
    passive: np.ndarray | None = None,
    *,
    state_tol: float | None = None,
) -> InverseDynamicsSamples:
    """Minimum-norm torques and constraint forces of ``N`` states, the algebra batched.

    Args:
        cm: the constrained model (``self`` of
            :meth:`.ConstrainedModel.inverse_dynamics_samples`).
        Q: ``(N, nq)`` configurations.
        V: ``(N, nv)`` velocities.
        A: ``(N, nv)`` accelerations.
        forces: ``[(frame_id, F (N, 3))]`` point forces in world axes (N).
        passive: ``(N, nv)`` passive joint torques.
        state_tol: tolerance on the states' constraint residuals (default
            ``cm.tolerances.state_tol``).

    Returns:
        The :class:`~.results.InverseDynamicsSamples`.

    Raises:
        InfeasibleMotionError: the first sample off the constraints or beyond the actuators,
            its message starting with ``"sample n: "``.
        ArgumentError: an argument of the wrong kind or shape (a ragged batch, sample counts
            that differ), or not finite (named).

    """
    where, nv = "inverse_dynamics_samples", cm.model.nv
    Q = configurations(where, "Q", cm.model, Q, True)
    V, A = numbers(where, "V", V, (Q.shape[0], nv)), numbers(where, "A", A, (Q.shape[0], nv))
    forces = point_forces(where, cm, forces, Q.shape[0])
    if passive is not None:
        passive = numbers(where, "passive", passive, (Q.shape[0], nv))
    state_tol = (
        cm.tolerances.state_tol if state_tol is None else positive(where, "state_tol", state_tol)
    )
    return _samples(cm, Q, V, A, forces, passive, state_tol, lambda n: f"sample {n}: ")


def _samples(cm: ConstrainedModel, Q, V, A, forces, passive, state_tol: float, prefix):
    """:func:`inverse_dynamics_samples` on checked arguments."""
    J, R, D, B = _gather(cm, Q, V, A, forces, passive)
    if cm.n_rows:
        check_states(cm, Q, V, A, J, R, D, state_tol, prefix)
    return minimum_norm(cm, J, B, prefix)


def _gather(cm: ConstrainedModel, Q, V, A, forces, passive):
    """Pinocchio per sample: ``J (N, m, nv)``, residual, drift ``(N, m)``, ``b (N, nv)``."""
    n_samples, m, nv = Q.shape[0], cm.n_rows, cm.model.nv
    J = np.empty((n_samples, m, nv))
    R = np.empty((n_samples, m))
    B = np.empty((n_samples, nv))
    points = cm._points  # point rows: the residuals from the parent placements, in bulk
    H = None if points is None else points.frames.empty_placements(n_samples)
    for n in range(n_samples):
        cm._jacobian(Q[n], out=J[n])
        if points is None:
            R[n] = cm._residual_from_data()
        else:
            points.frames.read_placements(cm.data, H[n])
        B[n] = cm._bias(Q[n], V[n], A[n], [(fid, F[n]) for fid, F in forces])
    if points is not None:
        R = points.residuals(points.frames.positions(H))
    D = cm._drifts(Q, V)
    if passive is not None:
        B -= passive
    return J, R, D, B


def check_states(
    cm: ConstrainedModel,
    Q: np.ndarray,
    V: np.ndarray,
    A: np.ndarray | None,
    J: np.ndarray,
    R: np.ndarray,
    D: np.ndarray | None,
    state_tol: float,
    prefix: Callable[[int], str],
) -> None:
    """Refuse the first sample whose state is off the constraints (names the constraint).

    A residual passes when it is within ``state_tol (1 + |x|)``, or when its part in the span
    of the independent rows is and the rest (the dependent rows' directions, where the data
    may be inconsistent to its precision) is within ``dependent_tol`` (positions) or ``10
    rank_rtol s_max (1 + |x|)`` (rates).

    Args:
        cm: the constrained model.
        Q: ``(N, nq)`` configurations.
        V: ``(N, nv)`` velocities.
        A: ``(N, nv)`` accelerations (``None``: positions and velocities only).
        J: ``(N, m, nv)`` rows at ``Q``.
        R: ``(N, m)`` position residuals.
        D: ``(N, m)`` drifts (``None`` with ``A``).
        state_tol: the tolerance.
        prefix: sample index -> the start of an error message (``"sample n: "``).

    Raises:
        InfeasibleMotionError: the first sample off the constraints.

    """
    tols = cm.tolerances
    levels = [("position", R, Q), ("velocity", (J @ V[..., None])[..., 0], V)]
    if A is not None:
        levels.append(("acceleration", (J @ A[..., None])[..., 0] + D, A))
    for level, values, x in levels:
        scale = 1 + np.abs(x).max(axis=1)
        bad = np.abs(values).max(axis=1, initial=0.0) > state_tol * scale
        for n in np.flatnonzero(bad):  # rare on consistent data: split by the rows' SVD
            if level == "position":
                rows, dependent_tol = cm._residual_jacobian(Q[n])[1], tols.dependent_tol
            else:
                rows = J[n]
                s_max = np.linalg.norm(rows, 2) if rows.size else 0.0
                dependent_tol = 10 * tols.rank_rtol * s_max * scale[n]
            independent, rest = split_residual(rows, values[n], tols.rank_rtol)
            bad[n] = independent > state_tol * scale[n] or rest > dependent_tol
        if np.any(bad):
            n = int(np.argmax(bad))
            name, worst = cm.worst_constraint(values[n])
            raise InfeasibleMotionError(
                f"{prefix(n)}constraint {name!r}: the state is off the constraints "
                f"({level} residual {worst:.3e})",
                worst,
                n if prefix(n) else None,  # a batch: the chunk loop shifts it
            )


def minimum_norm(
    cm: ConstrainedModel, J: np.ndarray, B: np.ndarray, prefix: Callable[[int], str]
) -> InverseDynamicsSamples:
    """The batched algebra of the module on given rows and left sides, rank revealing.

    Args:
        cm: the constrained model (its actuated coordinates ``S`` and row names).
        J: ``(N, m, nv)`` constraint rows.
        B: ``(N, nv)`` ``b = M a + h - J_f^T f - tau_p``.
        prefix: sample index -> the start of an error message (``"sample n: "``).

    Returns:
        The :class:`~.results.InverseDynamicsSamples`.

    Raises:
        InfeasibleMotionError: the first sample beyond the actuators.

    """
    with single_blas_thread():
        return _minimum_norm(cm, J, B, prefix)


def _minimum_norm(
    cm: ConstrainedModel, J: np.ndarray, B: np.ndarray, prefix
) -> InverseDynamicsSamples:
    fast = certified_minimum_norm(cm, J, B)
    if fast is None:
        return _solved(cm, J, B, prefix, *_svd_solution(cm, J, B))
    ok, solved = fast[0], list(fast[1:])
    doubtful = np.flatnonzero(~ok)
    if doubtful.size:  # the SVD decides for the samples whose ranks are not certain
        for mine, theirs in zip(solved, _svd_solution(cm, J[doubtful], B[doubtful])):
            mine[doubtful] = theirs
    return _solved(cm, J, B, prefix, *solved)


def _svd_solution(cm: ConstrainedModel, J: np.ndarray, B: np.ndarray) -> tuple:
    """The module's algebra by two truncated SVDs: ``(P S^T, P b, tau, lambda, rank, spanned)``."""
    n_samples, m, nv = J.shape
    rtol = cm.tolerances.rank_rtol
    if m:
        u, s, vt = np.linalg.svd(J, full_matrices=False)  # V_r is within the thin factors
        keep = s > rtol * s[:, :1]
        rank = keep.sum(axis=1)
        rows = vt[:, : s.shape[1], :] * keep[..., None]  # V_r^T, zero beyond the rank
        P = np.eye(nv) - np.swapaxes(rows, 1, 2) @ rows
    else:
        rank = np.zeros(n_samples, dtype=int)
        P = np.broadcast_to(np.eye(nv), (n_samples, nv, nv))
    actuation = cm.actuation_matrix  # S^T (nv, na)
    PS = P @ actuation  # (N, nv, na) = P S^T
    Pb = (P @ B[..., None])[..., 0]
    tau = np.zeros((n_samples, actuation.shape[1]))
    spanned = np.zeros(n_samples, dtype=int)
    if actuation.shape[1]:
        u2, s2, vt2 = np.linalg.svd(PS, full_matrices=False)
        keep2 = s2 > rtol * s2[:, :1]
        inv2 = np.divide(1.0, s2, out=np.zeros_like(s2), where=keep2)
        coef = inv2 * (np.swapaxes(u2, 1, 2) @ Pb[..., None])[..., 0]
        tau = (np.swapaxes(vt2, 1, 2) @ coef[..., None])[..., 0]
        spanned = keep2.sum(axis=1)
    lam = np.zeros((n_samples, m))
    if m:  # minimum-norm lambda of J^T lambda = rest: U_r S_r^-1 V_r^T rest
        rest = B - tau @ actuation.T
        inv = np.divide(1.0, s, out=np.zeros_like(s), where=keep)
        coef = inv * (vt[:, : s.shape[1], :] @ rest[..., None])[..., 0]
        lam = (u[:, :, : s.shape[1]] @ coef[..., None])[..., 0]
    return PS, Pb, tau, lam, rank, spanned


def _solved(cm: ConstrainedModel, J, B, prefix, PS, Pb, tau, lam, rank, spanned):
    """Feasibility check and residual of solved samples (both paths)."""
    nv = J.shape[2]
    actuation = cm.actuation_matrix
    unbalanced = np.linalg.norm((PS @ tau[..., None])[..., 0] - Pb, axis=1)
    bad = unbalanced > cm.tolerances.feasibility_rtol * (1.0 + np.linalg.norm(B, axis=1))
    if np.any(bad):
        n = int(np.argmax(bad))
        raise InfeasibleMotionError(
            f"{prefix(n)}the actuators cannot produce this motion: {nv - rank[n]} directions "
            f"of motion, the actuators {list(cm.actuators)} span {spanned[n]} of them; "
            f"unbalanced generalised force {unbalanced[n]:.3e} (N, N*m)",
            float(unbalanced[n]),
            n if prefix(n) else None,
        )
    rest = B - tau @ actuation.T
    resid = rest - (np.swapaxes(J, 1, 2) @ lam[..., None])[..., 0]
    return InverseDynamicsSamples(
        tau,
        lam,
        np.abs(resid).max(axis=1, initial=0.0),
        rank,
        actuation.shape[1] - spanned,
        cm.slices,
    )


def certified_minimum_norm(cm: ConstrainedModel, J: np.ndarray, B: np.ndarray) -> tuple | None:
    """:func:`minimum_norm` without SVD where the ranks are certain (module equations).

    With ``J_r`` the model's ``r`` reference-independent rows (:meth:`~.model.ConstrainedModel.
    _row_basis`), ``G = J_r J_r^T``, ``J_r^T = Q R`` (thin QR) and the other rows ``J_d = C J_r +
    E`` (``C = J_d J_r^T G^-1``): ``P = I - J_r^T G^-1 J_r = I - Q Q^T``; with ``H = S P S^T``
    (the actuators independent on the motions) ``tau = H^-1 S P b``; ``mu = G^-1 J_r (b - S^T
    tau) = R^-1 Q^T (b - S^T tau)`` and the minimum-norm ``lambda_r = (I + C^T C)^-1 mu``,
    ``lambda_d = C lambda_r``. A sample is certified when the SVD would find the same ranks
    (rigorous bounds, a margin of 2) and the same answers:
    ``|E|_F < 1e-4 rtol |J_r|_F / sqrt(r)`` (Weyl: ``s_{r+1}(J) <= |E|``; the answers differ
    from the SVD's by ``O(|E| / s_r)``, so CAD-rounded rows go to the SVD), ``|R^-1|_F^-1 > 2
    rtol |J|_F`` (``s_r(J) >= s_r(J_r)``) and ``|H^-1|_F^-1 > 4 rtol^2 trace(H)``.

    Args:
        cm: the constrained model.
        J: ``(N, m, nv)`` rows.
        B: ``(N, nv)`` left sides ``b``.

    Returns:
        ``(certified (N,), P S^T, P b, tau, lambda, rank, spanned)`` (values of uncertified
        samples are meaningless), or ``None`` when the layout does not allow it (no rows, no
        actuators, more actuators than motions, no reference row basis).

    """
    n_samples, m, nv = J.shape
    actuation = cm.actuation_matrix  # S^T (nv, na)
    na = actuation.shape[1]
    rows = cm._row_basis() if m and na else None
    if rows is None or na > nv - rows.size or rows.size == 0:
        return None
    rtol = cm.tolerances.rank_rtol
    others = np.setdiff1d(np.arange(m), rows)
    J_r = np.take(J, rows, axis=1)
    with np.errstate(all="ignore"):
        # J_r^T = Q R (thin QR): P = I - Q Q^T and G^-1 J_r = R^-1 Q^T, the conditioning of
        # J_r not squared as by normal equations
        Qm, Rm = np.linalg.qr(np.swapaxes(J_r, 1, 2))
        QT = np.swapaxes(Qm, 1, 2)
        try:
            R_inv = np.linalg.inv(Rm)
            ok = np.isfinite(R_inv).all(axis=(1, 2))
        except np.linalg.LinAlgError:  # one exactly singular sample: find it
            ok = np.abs(np.diagonal(Rm, axis1=1, axis2=2)).min(axis=1) > 0
            Rm[~ok] = np.eye(rows.size)
            R_inv = np.linalg.inv(Rm)
        size_J = np.sqrt((J**2).sum(axis=(1, 2)))
        # s_r(J) >= s_r(J_r) = s_min(R) >= 1 / |R^-1|_F
        ok &= 1.0 / np.sqrt((R_inv**2).sum(axis=(1, 2))) > 2 * rtol * size_J
        Y = R_inv @ QT  # (N, r, nv) = G^-1 J_r
        if others.size:
            J_d = np.take(J, others, axis=1)
            J_dQ = J_d @ Qm
            C = J_dQ @ np.swapaxes(R_inv, 1, 2)  # (N, m - r, r) = J_d J_r^T G^-1
            E = J_d - J_dQ @ QT
            size_r = np.sqrt((J_r**2).sum(axis=(1, 2)) / rows.size)
            ok &= np.sqrt((E**2).sum(axis=(1, 2))) < 1e-4 * rtol * size_r
        # P = I - Q Q^T, never formed: P S^T and P b only
        PS = actuation - Qm @ (QT @ actuation)
        Pb = B - (Qm @ (QT @ B[..., None]))[..., 0]
        H = actuation.T @ PS  # S P S^T (P is symmetric and idempotent)
        ok &= np.linalg.det(H) > 0
        H[~ok] = np.eye(na)
        H_inv = np.linalg.inv(H)
        trace = np.trace(H, axis1=1, axis2=2)
        ok &= 1.0 / np.sqrt((H_inv**2).sum(axis=(1, 2))) > 4 * rtol**2 * trace
        tau = (H_inv @ (Pb @ actuation)[..., None])[..., 0]
        rest = B - tau @ actuation.T
        mu = (Y @ rest[..., None])[..., 0]
        lam = np.empty((n_samples, m))
        if others.size:
            K = np.eye(rows.size) + np.swapaxes(C, 1, 2) @ C
            K[~ok] = np.eye(rows.size)
            lam_r = np.linalg.solve(K, mu[..., None])[..., 0]
            lam[:, rows] = lam_r
            lam[:, others] = (C @ lam_r[..., None])[..., 0]
        else:
            lam[:, rows] = mu
    rank = np.full(n_samples, rows.size)
    spanned = np.full(n_samples, na)
    return ok, PS, Pb, tau, lam, rank, spanned
