"""Closing the loops (``phi(q) = 0``), then completing ``v`` and ``a`` on the constraints.

:func:`project_configuration` is Gauss-Newton on the exact residual Jacobian of :mod:`.rows`
with minimum-norm, rank-truncated steps (dependent rows are harmless), a backtracking line
search on ``|phi|^2`` and Levenberg-Marquardt damping when a step fails; ``q`` moves by
``pin.integrate``. :func:`complete_state` holds the task joints, closes the loops with the
others and solves the velocity and acceleration rows for the other rates:

    v_o = -J_o^+ J_t v_t,        a_o = -J_o^+ (J_t a_t + drift),

with ``J_o^+ = J_o^-1`` where ``J_o`` is square and the rank certain (no SVD), else the
rank-truncated pseudo-inverse.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import ArgumentError, ClosureError, ConstraintModelError
from .arguments import numbers, positive
from .rank import svd_rank
from .results import CompletedState

if TYPE_CHECKING:  # the model binds these functions as its methods
    from .model import ConstrainedModel


def project_configuration(
    cm: ConstrainedModel,
    q_guess: np.ndarray,
    *,
    fixed: ArrayLike | None = None,
    tol: float | None = None,
    max_iter: int = 100,
) -> np.ndarray:
    """A configuration near ``q_guess`` that satisfies every constraint (module docstring).

    Args:
        cm: the constrained model (``self`` of :meth:`.ConstrainedModel.project_configuration`).
        q_guess: ``(nq,)`` starting configuration.
        fixed: velocity indices that must not move (e.g. ``task_v``).
        tol: largest accepted residual (max abs, m and rad) in the directions the free joints
            can close (default ``cm.tolerances.closure_tol``); in the other directions (rows
            dependent to ``rank_rtol``) up to ``cm.tolerances.dependent_tol`` is accepted.
        max_iter: iteration limit.

    Returns:
        ``q (nq,)`` with ``max |phi(q)| <= tol`` (or the split residual within its bounds).

    Raises:
        ClosureError: no convergence; the message names the worst constraint and ``residual``
            holds its value.
        ArgumentError: an argument of the wrong kind or shape, or not finite (named).

    """
    where = "project_configuration"
    q_guess = numbers(where, "q_guess", q_guess, (cm.model.nq,))
    if fixed is not None and fixed is not cm.task_v:
        fixed = numbers(where, "fixed", fixed, (-1,))
        if np.any(fixed != np.round(fixed)) or np.any((fixed < 0) | (fixed >= cm.model.nv)):
            raise ArgumentError(f"{where}: fixed: not velocity indices 0..{cm.model.nv - 1}")
        fixed = fixed.astype(int)
    tol = None if tol is None else positive(where, "tol", tol)
    return _project(cm, q_guess, fixed, tol, _iterations(where, max_iter))[0]


def _iterations(where: str, max_iter: object) -> int:
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ArgumentError(f"{where}: max_iter={max_iter!r}: not a positive integer")
    return int(max_iter)


def _project(cm: ConstrainedModel, q_guess, fixed, tol: float | None, max_iter: int):
    """:func:`project_configuration`, also returning the residual at the answer."""
    model = cm.model
    tol = cm.tolerances.closure_tol if tol is None else tol
    rtol, dependent_tol = cm.tolerances.rank_rtol, cm.tolerances.dependent_tol
    q = pin.normalize(model, np.array(q_guess, dtype=float))
    if fixed is None:
        free = np.arange(model.nv)
    elif fixed is cm.task_v:
        free = cm.other_v
    else:
        free = np.setdiff1d(np.arange(model.nv), fixed)
    r = cm._residual(q)
    if np.max(np.abs(r), initial=0.0) <= tol:  # the common case: already closed
        return q, r
    r, Jr = cm._residual_jacobian(q)
    cost = float(r @ r)
    damping = 0.0
    for _ in range(max_iter):
        if np.max(np.abs(r), initial=0.0) <= tol:
            return q, r
        u, s, vt, rank = svd_rank(Jr[:, free], rtol)
        if rank == 0:
            break
        # what the free joints can close is closed; the rest is the data's inconsistency
        closable = u[:, :rank] @ (u[:, :rank].T @ r)
        if np.abs(closable).max() <= tol and np.abs(r - closable).max() <= dependent_tol:
            return q, r
        s_r = s[:rank]
        gain = s_r / (s_r**2 + damping * s_r[0] ** 2)
        step = np.zeros(model.nv)
        step[free] = -(vt[:rank].T * gain) @ (u[:, :rank].T @ r)
        alpha, accepted = 1.0, False
        while alpha > 1e-4:
            q_new = pin.integrate(model, q, alpha * step)
            r_new, J_new = cm._residual_jacobian(q_new)
            cost_new = float(r_new @ r_new)
            if cost_new < cost * (1.0 - 1e-4 * alpha) or cost_new < tol**2:
                accepted = True
                break
            alpha *= 0.5
        if accepted:
            q, r, Jr, cost = q_new, r_new, J_new, cost_new
            damping = damping / 10.0 if damping > 1e-12 else 0.0
        else:
            damping = max(1e-8, damping * 100.0)
            if damping > 1e4:
                break
    name, worst = cm.worst_constraint(r)
    if worst <= tol:
        return q, r
    raise ClosureError(
        f"constraint {name!r}: the loops do not close from this configuration "
        f"(residual {worst:.3e} after {max_iter} iterations at most)",
        worst,
    )


def complete_state(
    cm: ConstrainedModel,
    q_guess: np.ndarray,
    v_task: np.ndarray,
    a_task: np.ndarray,
    *,
    tol: float | None = None,
    max_iter: int = 100,
) -> CompletedState:
    """Full ``q, v, a`` on the constraints with the task coordinates given (module equations).

    The task joints keep their values of ``q_guess``; the other joints close the loops
    (:func:`project_configuration`); then the velocity and acceleration rows give the other
    rates (minimum-norm, rank-revealing).

    Args:
        cm: the constrained model (``self`` of :meth:`.ConstrainedModel.complete_state`).
        q_guess: ``(nq,)`` configuration near the constraints.
        v_task: ``(k,)`` task velocity coordinates (``k = len(task_v)``).
        a_task: ``(k,)`` task accelerations.
        tol: position tolerance of the projection (default ``cm.tolerances.closure_tol``).
        max_iter: iteration limit of the projection.

    Returns:
        The :class:`~.results.CompletedState` with its residuals.

    Raises:
        ConstraintModelError: no task, or task joints that are not independent coordinates.
        ClosureError: the loops do not close.
        ArgumentError: an argument of the wrong kind or shape, or not finite (named).

    """
    if cm.task_v is None:
        raise ConstraintModelError("complete_state needs a task selection")
    t, o = cm.task_v, cm.other_v
    where = "complete_state"
    q_guess = numbers(where, "q_guess", q_guess, (cm.model.nq,))
    v_task = numbers(where, "v_task", v_task, (t.size,))
    a_task = numbers(where, "a_task", a_task, (t.size,))
    tol = None if tol is None else positive(where, "tol", tol)
    max_iter = _iterations(where, max_iter)
    try:
        q, r = _project(cm, q_guess, t, tol, max_iter)
    except ClosureError as exc:  # a task that cannot be held is the likelier cause
        cm._check_task(cm._jacobian(pin.normalize(cm.model, q_guess.copy())))
        raise exc
    pos_res = float(np.max(np.abs(r), initial=0.0))
    J = cm._jacobian(q)
    v = np.zeros(cm.model.nv)
    a = np.zeros(cm.model.nv)
    v[t], a[t] = v_task, a_task
    if cm.n_rows:
        Jo_inv = pinv_o = cm._task_inverse(J)  # the common square case: no SVD
        if pinv_o is None:
            u, s, vt, rank_o = cm._check_task(J)
            pinv_o = (vt[:rank_o].T / s[:rank_o]) @ u[:, :rank_o].T
        v[o] = -pinv_o @ (J[:, t] @ v[t])
        drift = cm._drift(q, v)
        a[o] = -pinv_o @ (J[:, t] @ a[t] + drift)
    else:
        drift, Jo_inv = np.zeros(0), None
    cm._last_rows = (q.tobytes(), v.tobytes(), J.copy(), drift.copy(), Jo_inv)
    return CompletedState(
        q,
        v,
        a,
        J,
        dict(
            position=pos_res,
            velocity=float(np.max(np.abs(J @ v), initial=0.0)),
            acceleration=float(np.max(np.abs(J @ a + drift), initial=0.0)),
        ),
    )
