"""Forward dynamics of the constrained tree: accelerations and forces for given torques.

The KKT system of (*) in :mod:`.model`,

    [[M, -J_c^T], [J_c, 0]] [a; lambda] = [rhs; -drift],    rhs = S^T tau + tau_p - h + J_f^T f,

is solved in null-space form on the independent rows of ``J_c``: ``a = a_p + N z`` with the
particular ``a_p = -J_c^+ drift`` and ``(N^T M N) z = N^T (rhs - M a_p)``, then ``lambda =
J_c^{+T} (M a - rhs)`` (minimum-norm in dependent directions). It refuses to answer when
``N^T M N`` is singular (smallest eigenvalue below ``MASS_RTOL`` times the largest: massless
bodies that move freely) and names the joints that move without inertia.

With a task selection whose ``J_o`` is square and certainly invertible, ``N = [I; -J_o^-1 J_t]``,
``a_p = [0; -J_o^-1 drift]`` and ``lambda = J_o^-T (M a - rhs)_o`` give the same answers without
SVD (:func:`_task_forward_dynamics`); a state without the certificate takes the SVD path, which
keeps the last word on rank and singular mass.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import SingularDynamicsError
from .arguments import configurations, numbers, point_forces
from .inverse import check_states
from .rank import DEFAULT_TOLERANCES, svd_rank, task_basis

if TYPE_CHECKING:  # the model binds these functions as its methods
    from .model import ConstrainedModel

#: ``N^T M N`` is singular when its smallest eigenvalue is below this fraction of its largest
#: (the default of ``Tolerances.mass_rtol``).
MASS_RTOL = DEFAULT_TOLERANCES.mass_rtol


def forward_dynamics(
    cm: ConstrainedModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    forces: Iterable[tuple[int, ArrayLike]] = (),
    passive: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Accelerations and constraint forces for given actuator torques (module equations).

    Args:
        cm: the constrained model (``self`` of :meth:`.ConstrainedModel.forward_dynamics`).
        q: ``(nq,)`` configuration on the constraints.
        v: ``(nv,)`` velocity on the constraints.
        tau: ``(na,)`` actuator forces, in the order of ``cm.actuators``.
        forces: external point forces ``[(frame_id, f (3,))]`` in world axes (N).
        passive: ``(nv,)`` passive joint torques ``tau_p``.

    Returns:
        ``a (nv,)`` and ``lambda (n_rows,)``.

    Raises:
        SingularDynamicsError: ``N^T M N`` singular; the message names the joints that move
            without inertia.
        InfeasibleMotionError: ``q`` or ``v`` off the constraints (the constraint named).
        ArgumentError: an argument of the wrong kind or shape, or not finite (named).

    """
    where, nv = "forward_dynamics", cm.model.nv
    q = configurations(where, "q", cm.model, q, False)
    v = numbers(where, "v", v, (nv,))
    tau = numbers(where, "tau", tau, (cm.actuation_matrix.shape[1],))
    forces = point_forces(where, cm, forces, None)
    passive = None if passive is None else numbers(where, "passive", passive, (nv,))
    last = cm._last_rows  # the state complete_state just returned (a simulation step)
    if last is not None and last[0] == q.tobytes() and last[1] == v.tobytes():
        J, drift, Jo_inv = last[2:]
    else:
        J = cm._jacobian(q)
        residual = cm._residual_from_data()
        drift = cm._drift(q, v)
        if cm.n_rows:  # the accelerations of a state off the constraints mean nothing
            check_states(
                cm,
                q[None],
                v[None],
                None,
                J[None],
                residual[None],
                None,
                cm.tolerances.state_tol,
                lambda n: "",
            )
        Jo_inv = cm._task_inverse(J)
    M = cm._mass_matrix(q)
    rhs = -cm._bias(q, v, cm._zero, forces)
    rhs += cm.actuation_matrix @ tau
    if passive is not None:
        rhs += passive
    if Jo_inv is not None:
        solved = _task_forward_dynamics(cm, J, Jo_inv, drift, M, rhs)
        if solved is not None:
            return solved
    if cm.n_rows:
        u, s, vt, rank = svd_rank(J, cm.tolerances.rank_rtol)
    else:
        u, s, vt, rank = np.zeros((0, 0)), np.zeros(0), np.eye(nv), 0
    N = vt[rank:].T
    a_p = -(vt[:rank].T / s[:rank]) @ (u[:, :rank].T @ drift) if rank else np.zeros(nv)
    Mr = N.T @ M @ N
    if N.shape[1]:
        w, vec = np.linalg.eigh(Mr)
        if w[0] <= cm.tolerances.mass_rtol * max(w[-1], 1e-300):
            joints = _joints_moving(cm, N @ vec[:, 0])
            raise SingularDynamicsError(
                f"forward dynamics: the mass matrix is singular on the {N.shape[1]}-"
                f"dimensional motion space of the constraints (smallest eigenvalue "
                f"{w[0]:.3e}, largest "
                f"{w[-1]:.3e}): joints {joints} move without inertia; give their bodies mass "
                f"or the joints armature"
            )
        z = np.linalg.solve(Mr, N.T @ (rhs - M @ a_p))
        a = a_p + N @ z
    else:
        a = a_p
    lam = (u[:, :rank] / s[:rank]) @ (vt[:rank] @ (M @ a - rhs)) if rank else np.zeros(cm.n_rows)
    return a, lam


def _task_forward_dynamics(cm: ConstrainedModel, J, Jo_inv, drift, M, rhs):
    """:func:`forward_dynamics` in the task basis ``N = [I; -J_o^-1 J_t]``, or ``None``.

    The same accelerations (``J a + drift = 0`` and ``N^T (M a - rhs) = 0`` determine them) and
    forces (``lambda = J_o^-T (M a - rhs)_o``, unique at full row rank). It answers only when
    ``N^T M N`` is certainly regular: with ``N_o`` the orthonormal basis of the SVD path,
    ``cond(N_o^T M N_o) <= cond(N^T M N) cond(N^T N)`` and ``cond(N^T N) <= 1 + |X|_F^2``; else
    the SVD path decides (and explains).
    """
    t, o = cm.task_v, cm.other_v
    X = Jo_inv @ J[:, t]
    Nb = task_basis(t, o, X)
    a_p = np.zeros(cm.model.nv)
    a_p[o] = -Jo_inv @ drift
    Mr = Nb.T @ M @ Nb
    w = np.linalg.eigvalsh(Mr)
    if not w[0] > 10.0 * cm.tolerances.mass_rtol * w[-1] * (1.0 + float((X**2).sum())):
        return None
    a = a_p + Nb @ np.linalg.solve(Mr, Nb.T @ (rhs - M @ a_p))
    lam = Jo_inv.T @ (M @ a - rhs)[o]
    return a, lam


def _joints_moving(cm: ConstrainedModel, direction: np.ndarray, tol: float = 1e-6) -> list[str]:
    """Names of the joints whose rates in ``direction (nv,)`` exceed ``tol``."""
    model = cm.model
    names = []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if np.any(np.abs(direction[joint.idx_v : joint.idx_v + joint.nv]) > tol):
            names.append(model.names[j])
    return sorted(names)
