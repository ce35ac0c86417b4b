"""Completion, inverse and forward dynamics of a tree closed by constraints (any Pinocchio model).

With actuated joints ``S`` (rows of the identity), passive joint torques ``tau_p`` (springs,
dampers), external point forces ``f`` and the constraint rows ``J_c`` of :mod:`.constraints`,

    M a + h - J_f^T f - tau_p = S^T tau + J_c^T lambda,        J_c a + drift = 0.       (*)

Everything is rank revealing: ``J_c = U diag(s) V^T`` (SVD); rows whose singular value is below
``RANK_RTOL * s_max`` are dependent (a planar loop closed in 3-D or 6-D). ``N`` (the last
``nv - rank`` columns of ``V``) spans the motions the constraints allow; its dimension is the
mobility. Inverse dynamics solves ``(S N)^T tau = N^T b`` (as ``P S^T tau = P b`` with the
projector ``P = N N^T``, batched over samples) with the minimum-norm ``tau`` (a
redundantly actuated mechanism has internal torques that do no work), refuses the motion when
this system has no solution (under-actuation), and then takes the minimum-norm ``lambda`` of
``J_c^T lambda = b - S^T tau`` (forces in dependent directions are not determined by rigid
bodies: the reported ones are the minimum-norm ones). Forward dynamics is the null-space form of
the KKT system: ``a = -J_c^+ drift + N z`` with ``(N^T M N) z = N^T (rhs - M a_p)``; it refuses to
answer when ``N^T M N`` is singular (massless bodies that move freely).

Where a task selection leaves a square ``J_o`` (the other joints' columns, e.g. the RAPM) the
same answers come without SVD when the ranks are certain: ``|J_o^-1|_F |J_c|_F < 0.1 /
RANK_RTOL`` proves full row rank, ``N = [I; -J_o^-1 J_t]`` is then a basis of the motions, and
the solves run in it (:meth:`ConstrainedModel._task_minimum_norm`,
:meth:`ConstrainedModel._task_forward_dynamics`); a sample or state without the certificate
takes the SVD path, which keeps the last word on rank, infeasibility and singular mass.

Configurations move with ``pin.integrate`` and ``pin.difference`` only, so ball joints,
free-flyers and other ``nq != nv`` joints are handled like revolute ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import (
    ClosureError,
    ConstraintModelError,
    InfeasibleMotionError,
    SingularDynamicsError,
)
from ..spatial import skew
from .constraints import (
    ConstraintRows,
    PlaneRows,
    as_rigid_constraint,
    frame_point_constraint,
    generated_name,
)
from .points import FramePoints

#: Singular values of ``J_c`` below ``RANK_RTOL * s_max`` count as dependent rows.
RANK_RTOL = 1e-9
#: A state given to :meth:`ConstrainedModel.inverse_dynamics` must satisfy the constraints to
#: this (m, rad; m/s; m/s^2), times ``1 + |q|, |v|, |a|``.
STATE_TOL = 1e-8
#: The actuators must balance ``N^T b`` to this fraction of ``|b|`` (else the motion is refused).
FEASIBILITY_RTOL = 1e-8
#: threads of ``pin.rneaInParallel`` in the batch (1: on a shared 2-core machine a second
#: thread was slower than none; the batched call still saves the Python loop)
RNEA_THREADS = 1
#: ``N^T M N`` is singular when its smallest eigenvalue is below this fraction of its largest.
MASS_RTOL = 1e-11


@dataclass
class CompletedState:
    """A full state on the constraints and how well it satisfies them."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    J: np.ndarray  #: constraint rows at ``q`` (m, nv)
    residuals: dict = field(default_factory=dict)  #: position, velocity, acceleration (max abs)


@dataclass(frozen=True)
class InverseDynamicsResult:
    """Actuator torques and constraint forces of one state (Eq. (*) of the module).

    Attributes:
        tau: ``(na,)`` torques (N*m) or forces (N) of the actuated joints, in their order.
        constraint_forces: ``lambda`` of each constraint by name, in its reference frame.
        residual: max abs of ``b - S^T tau - J_c^T lambda`` (N, N*m): zero up to rounding.
        rank: independent constraint rows; ``n_rows - rank`` force directions are minimum-norm.
        mobility: ``nv - rank``, the dimension of the motion space.
        internal: dimension of the internal torques ``tau`` is minimal against (redundancy).

    """

    tau: np.ndarray
    constraint_forces: dict
    residual: float
    rank: int
    mobility: int
    internal: int
    lam: np.ndarray  #: all constraint forces stacked in constraint order (n_rows,)

    @property
    def minimum_norm_rows(self) -> int:
        """Number of force directions that rigid bodies leave undetermined (dependent rows)."""
        return self.lam.size - self.rank


@dataclass(frozen=True)
class InverseDynamicsSamples:
    """:class:`InverseDynamicsResult` of ``N`` samples, as arrays.

    Attributes:
        tau: ``(N, na)`` actuator torques.
        lam: ``(N, n_rows)`` constraint forces, stacked in constraint order.
        residual: ``(N,)`` max abs of ``b - S^T tau - J_c^T lambda``.
        rank: ``(N,)`` independent constraint rows.
        internal: ``(N,)`` internal-torque directions (redundancy).
    """

    tau: np.ndarray
    lam: np.ndarray
    residual: np.ndarray
    rank: np.ndarray
    internal: np.ndarray
    slices: dict

    @property
    def constraint_forces(self) -> dict:
        """``lambda`` by constraint name, ``(N, dim)`` each."""
        return {name: self.lam[:, s] for name, s in self.slices.items()}


def _joint_v_indices(model: pin.Model, names, what: str) -> np.ndarray:
    idx = []
    for name in names:
        if not model.existJointName(name):
            raise ConstraintModelError(f"{what}: no joint named {name!r} in the model")
        joint = model.joints[model.getJointId(name)]
        idx.extend(range(joint.idx_v, joint.idx_v + joint.nv))
    if len(set(idx)) != len(idx):
        raise ConstraintModelError(f"{what}: a joint is listed twice")
    return np.array(idx, dtype=int)


def _svd(J: np.ndarray):
    """``U, s, V^T`` and the numerical rank of ``J`` (relative tolerance ``RANK_RTOL``)."""
    u, s, vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    return u, s, vt, rank


def _certainly_full_row_rank(J: np.ndarray, Jo_inv: np.ndarray) -> np.ndarray:
    """Whether ``J (..., m, nv)`` has full row rank with a margin of 10 over ``RANK_RTOL``.

    ``s_min(J) >= s_min(J_o) >= 1 / |J_o^-1|_F`` (``J_o``: ``m`` of its columns) and ``s_max(J)
    <= |J|_F``, so the SVD's rank test keeps every row when ``|J_o^-1|_F |J|_F < 0.1 /
    RANK_RTOL``.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        bound = np.sqrt((Jo_inv**2).sum(axis=(-2, -1)) * (J**2).sum(axis=(-2, -1)))
    return bound < 0.1 / RANK_RTOL


class ConstrainedModel:
    """A kinematic tree, the constraints that close it, its actuated and (optionally) task joints.

    Args:
        model: the tree (copied; two frames per rigid constraint are added to the copy).
        constraints: ``RigidConstraintModel``s (``CONTACT_3D``/``CONTACT_6D``, any reference
            frame, between any two joints) or Pinocchio 4 anchor constraints that convert.
            Unnamed ones get ``"connect <joint1>-<joint2>"`` / ``"weld <joint1>-<joint2>"``.
        actuated: joint names; their velocity coordinates, in this order, are ``tau``.
        task: joint names whose coordinates parametrise the motion (for :meth:`complete_state`).
        planes: bilateral :class:`PlaneContact`s.

    Raises:
        ConstraintModelError: an unsupported constraint, an unknown joint, a duplicate name.

    """

    def __init__(self, model: pin.Model, constraints=(), actuated=(), task=None, planes=()):
        """Copy the model, add the constraint frames and index the rows (see the class)."""
        self.model = pin.Model(model)
        self.constraints = []
        self.rows = []
        seen = set()
        for c in constraints:
            c = as_rigid_constraint(self.model, c)
            name = c.name or generated_name(self.model, c)
            base, k = name, 2
            while name in seen and not c.name:
                name, k = f"{base} #{k}", k + 1
            if name in seen:
                raise ConstraintModelError(f"constraint {name!r}: the name is used twice")
            seen.add(name)
            self.constraints.append(c)
            self.rows.append(ConstraintRows(self.model, c, name))
        self.planes = list(planes)
        for p in self.planes:
            if p.name in seen:
                raise ConstraintModelError(f"constraint {p.name!r}: the name is used twice")
            seen.add(p.name)
            self.rows.append(PlaneRows(p))
        self.data = self.model.createData()
        self.actuated = tuple(actuated)
        self.actuated_v = _joint_v_indices(self.model, self.actuated, "actuated joints")
        self.task = None if task is None else tuple(task)
        self.task_v = (
            None if task is None else _joint_v_indices(self.model, self.task, "task joints")
        )
        self.other_v = None if task is None else np.setdiff1d(np.arange(self.model.nv), self.task_v)
        self.n_rigid_rows = sum(r.dim for r in self.rows[: len(self.constraints)])
        self.n_rows = sum(r.dim for r in self.rows)
        self.slices, start = {}, 0
        for r in self.rows:
            self.slices[r.name] = slice(start, start + r.dim)
            start += r.dim
        self.names = tuple(self.slices)
        self._row_slices = [(r, self.slices[r.name]) for r in self.rows]
        #: the drift of a 6-D or LOCAL 3-D constraint reads ``data.oMf``; the others do not
        self._drift_reads_frames = any(
            isinstance(r, ConstraintRows) and (r.dim == 6 or r.reference_frame == pin.LOCAL)
            for r in self.rows
        )
        #: joint torque per unit motor command of each actuated coordinate (1 unless loaded)
        self.gear = np.ones(self.actuated_v.size)
        #: joint springs ``tau = -k * difference(spring_reference, q)`` per velocity coordinate
        self.stiffness = np.zeros(self.model.nv)
        self.spring_reference = pin.neutral(self.model)
        #: a configuration on (or near) the constraints, used for the rank and the mobility
        self.q_reference = pin.neutral(self.model)
        self._zero = np.zeros(self.model.nv)
        self._rank_at_reference = None
        self._last_rows = None  # (q, v bytes, J, drift, J_o^-1) of the last complete_state
        # All rigid rows in one ``getConstraintsJacobian`` call (Pinocchio has no WORLD 3-D
        # contact, so a model with a WORLD constraint keeps the per-row path). The Python
        # references to the vector's elements are taken once: indexing a StdVec costs ~1 us.
        self._stacked = None
        rigid = self.rows[: len(self.constraints)]
        if rigid and all(r.reference_frame != pin.WORLD for r in rigid):
            models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
            for c in self.constraints:
                models.append(c)
                datas.append(c.createData())
            pairs = [(models[i], datas[i]) for i in range(len(self.constraints))]
            self._stacked = (models, datas, pairs)
        self._points = self._point_rows()
        self._point_stacks = {}  # force frames -> the stacked constraints of the point batch

    def _point_rows(self):
        """``(FramePoints, i1, i2, i_plane, normals, offsets)`` when every row is a point row.

        Point rows (3-D contacts in ``LOCAL_WORLD_ALIGNED`` or ``WORLD``, planes) depend on
        the frames' positions and classical accelerations only: the batch reads them in bulk
        (:mod:`.points`). ``None`` for any other model.
        """
        rigid, planes = self.rows[: len(self.constraints)], self.rows[len(self.constraints) :]
        if not self.rows or any(r.dim != 3 or r.reference_frame == pin.LOCAL for r in rigid):
            return None
        frames = [f for r in rigid for f in r.frames] + [r.plane.frame_id for r in planes]
        n_rigid = len(rigid)
        return (
            FramePoints(self.model, frames),
            np.arange(0, 2 * n_rigid, 2),
            np.arange(1, 2 * n_rigid, 2),
            np.arange(2 * n_rigid, len(frames)),
            np.array([r.normal for r in planes]).reshape(-1, 3),
            np.array([r.plane.offset for r in planes]),
        )

    def _point_values(self, X: np.ndarray, offsets: np.ndarray | float = 0.0) -> np.ndarray:
        """Rows ``(N, n_rows)`` of point rows from frame vectors ``X (N, n_frames, 3)``.

        ``x_1 - x_2`` for a contact, ``n . x - offset`` for a plane (positions: the residual;
        classical accelerations at ``a = 0``: the drift, as in :mod:`.constraints`).
        """
        _, i1, i2, ip, normals, _ = self._points
        contact = (np.take(X, i1, axis=1) - np.take(X, i2, axis=1)).reshape(X.shape[0], -1)
        plane = np.einsum("npk,pk->np", np.take(X, ip, axis=1), normals) - offsets
        return np.concatenate([contact, plane], axis=1)

    # ---- rows -----------------------------------------------------------------------------
    def _place(self, q: np.ndarray) -> None:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def residual(self, q: np.ndarray) -> np.ndarray:
        """Position residual ``(n_rows,)``: m for points and planes, (m, rad) for welds."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return self._residual_from_data()

    def _residual_from_data(self, out: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(self.n_rows) if out is None else out
        for r, s in self._row_slices:
            out[s] = r.residual(self.data)
        return out

    def jacobian(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``J_c (n_rows, nv)`` in each constraint's reference frame; leaves ``data`` at ``q``."""
        self._place(q)
        J = np.empty((self.n_rows, self.model.nv)) if out is None else out
        rows = self.rows
        if self._stacked is not None:
            models, datas, pairs = self._stacked
            for c, cd in pairs:
                c.calc(self.model, self.data, cd)
            J[: self.n_rigid_rows] = pin.getConstraintsJacobian(
                self.model, self.data, models, datas
            )
            rows = self.rows[len(self.constraints) :]
        for r in rows:
            J[self.slices[r.name]] = r.jacobian(self.model, self.data)
        return J

    def residual_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual and its exact derivative ``(n_rows, nv)`` w.r.t. a tangent step."""
        self._place(q)
        J = np.empty((self.n_rows, self.model.nv))
        for r in self.rows:
            J[self.slices[r.name]] = r.residual_jacobian(self.model, self.data)
        return self._residual_from_data(), J

    def drift(self, q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``J_c_dot v (n_rows,)``, so that ``J_c a + drift = 0`` on the constraints."""
        pin.forwardKinematics(self.model, self.data, q, v, self._zero)
        if self._drift_reads_frames:
            pin.updateFramePlacements(self.model, self.data)
        out = np.empty(self.n_rows) if out is None else out
        for r, s in self._row_slices:
            out[s] = r.drift(self.model, self.data)
        return out

    def jacobian_and_drift(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``J_c`` and ``J_c_dot v`` at ``(q, v)``."""
        return self.jacobian(q), self.drift(q, v)

    def split(self, lam: np.ndarray) -> dict:
        """Stacked constraint forces ``(n_rows,)`` by constraint name."""
        return {name: lam[s].copy() for name, s in self.slices.items()}

    def worst_constraint(self, values: np.ndarray) -> tuple[str, float]:
        """The constraint with the largest ``|values|`` in its rows, and that value."""
        best = ("", 0.0)
        for name, s in self.slices.items():
            x = float(np.max(np.abs(values[s]), initial=0.0))
            if x >= best[1]:
                best = (name, x)
        return best

    # ---- rank and mobility ----------------------------------------------------------------
    def rank(self, q: np.ndarray) -> int:
        """Independent constraint rows at ``q``."""
        return _svd(self.jacobian(q))[3] if self.n_rows else 0

    def _reference_rank(self) -> int:
        if self._rank_at_reference is None:
            self._rank_at_reference = self.rank(self.project_configuration(self.q_reference))
        return self._rank_at_reference

    @property
    def n_independent_rows(self) -> int:
        """Independent constraint rows at the (closed) reference configuration."""
        return self._reference_rank()

    @property
    def mobility(self) -> int:
        """Degrees of freedom of the closed mechanism at the reference configuration."""
        return self.model.nv - self._reference_rank()

    def null_space_basis(self, J: np.ndarray) -> np.ndarray:
        """``N (nv, k)`` with ``J N = 0``: ``dv/dv_task`` for a task selection, else orthonormal."""
        if self.task_v is not None:
            t, o = self.task_v, self.other_v
            N = np.zeros((self.model.nv, t.size))
            N[t] = np.eye(t.size)
            N[o] = -np.linalg.lstsq(J[:, o], J[:, t], rcond=RANK_RTOL)[0]
            return N
        if J.shape[0] == 0:
            return np.eye(self.model.nv)
        _, _, vt, rank = _svd(J)
        return vt[rank:].T

    # ---- configurations -------------------------------------------------------------------
    def project_configuration(
        self, q_guess: np.ndarray, *, fixed=None, tol: float = 1e-12, max_iter: int = 100
    ) -> np.ndarray:
        """A configuration near ``q_guess`` that satisfies every constraint.

        Gauss-Newton on the exact residual Jacobian with minimum-norm, rank-truncated steps
        (dependent rows are harmless), a backtracking line search on ``|r|^2`` and
        Levenberg-Marquardt damping when a step fails; ``q`` moves by ``pin.integrate``.

        Args:
            q_guess: ``(nq,)`` starting configuration.
            fixed: velocity indices that must not move (e.g. ``task_v``).
            tol: largest accepted residual (max abs, m and rad).
            max_iter: iteration limit.

        Returns:
            ``q (nq,)`` with ``max |residual(q)| <= tol``.

        Raises:
            ClosureError: no convergence; the message names the worst constraint.

        """
        return self._project(q_guess, fixed, tol, max_iter)[0]

    def _project(self, q_guess, fixed, tol: float, max_iter: int):
        """:meth:`project_configuration`, also returning the residual at the answer."""
        model = self.model
        q = np.array(q_guess, dtype=float)
        if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
            raise ClosureError(f"configuration of shape {q.shape} (expected ({model.nq},), finite)")
        q = pin.normalize(model, q)
        if fixed is None:
            free = np.arange(model.nv)
        elif fixed is self.task_v:
            free = self.other_v
        else:
            free = np.setdiff1d(np.arange(model.nv), fixed)
        r = self.residual(q)
        if np.max(np.abs(r), initial=0.0) <= tol:  # the common case: already closed
            return q, r
        r, Jr = self.residual_jacobian(q)
        cost = float(r @ r)
        damping = 0.0
        for _ in range(max_iter):
            if np.max(np.abs(r), initial=0.0) <= tol:
                return q, r
            u, s, vt, rank = _svd(Jr[:, free])
            if rank == 0:
                break
            s_r = s[:rank]
            gain = s_r / (s_r**2 + damping * s_r[0] ** 2)
            step = np.zeros(model.nv)
            step[free] = -(vt[:rank].T * gain) @ (u[:, :rank].T @ r)
            alpha, accepted = 1.0, False
            while alpha > 1e-4:
                q_new = pin.integrate(model, q, alpha * step)
                r_new, J_new = self.residual_jacobian(q_new)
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
        name, worst = self.worst_constraint(r)
        if worst <= tol:
            return q, r
        raise ClosureError(
            f"constraint {name!r}: the loops do not close from this configuration "
            f"(residual {worst:.3e} after {max_iter} iterations at most)",
            worst,
        )

    def complete_state(
        self, q_guess, v_task, a_task, *, tol: float = 1e-12, max_iter: int = 100
    ) -> CompletedState:
        """Full ``q, v, a`` on the constraints with the task coordinates given.

        The task joints keep their values of ``q_guess``; the other joints close the loops
        (:meth:`project_configuration`); then the velocity and acceleration rows give the other
        rates (minimum-norm, rank-revealing).

        Args:
            q_guess: ``(nq,)`` configuration near the constraints.
            v_task: ``(len(task_v),)`` task velocity coordinates.
            a_task: ``(len(task_v),)`` task accelerations.
            tol: position tolerance of the projection.
            max_iter: iteration limit of the projection.

        Returns:
            The :class:`CompletedState` with its residuals.

        Raises:
            ConstraintModelError: no task, or task joints that are not independent coordinates.
            ClosureError: the loops do not close.

        """
        if self.task_v is None:
            raise ConstraintModelError("complete_state needs a task selection")
        t, o = self.task_v, self.other_v
        try:
            q, r = self._project(q_guess, t, tol, max_iter)
        except ClosureError as exc:  # a task that cannot be held is the likelier cause
            self._check_task(self.jacobian(np.asarray(q_guess, float)))
            raise exc
        pos_res = float(np.max(np.abs(r), initial=0.0))
        J = self.jacobian(q)
        v = np.zeros(self.model.nv)
        a = np.zeros(self.model.nv)
        v[t], a[t] = v_task, a_task
        if self.n_rows:
            Jo_inv = pinv_o = self._task_inverse(J)  # the common square case: no SVD
            if pinv_o is None:
                u, s, vt, rank_o = self._check_task(J)
                pinv_o = (vt[:rank_o].T / s[:rank_o]) @ u[:, :rank_o].T
            v[o] = -pinv_o @ (J[:, t] @ v[t])
            drift = self.drift(q, v)
            a[o] = -pinv_o @ (J[:, t] @ a[t] + drift)
        else:
            drift, Jo_inv = np.zeros(0), None
        self._last_rows = (q.tobytes(), v.tobytes(), J.copy(), drift.copy(), Jo_inv)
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

    def _task_inverse(self, J: np.ndarray) -> np.ndarray | None:
        """``J_o^-1`` when ``J_o`` is square and ``J`` certainly has full row rank, else ``None``.

        At full rank the SVDs of :meth:`_check_task` and :func:`_svd` would keep every row;
        on ``None`` the caller takes the SVD path.
        """
        if self.task_v is None or self.other_v.size != self.n_rows or not self.n_rows:
            return None
        try:
            Jo_inv = np.linalg.inv(J[:, self.other_v])
        except np.linalg.LinAlgError:
            return None
        return Jo_inv if _certainly_full_row_rank(J, Jo_inv) else None

    def _check_task(self, J: np.ndarray):
        """SVD of the other joints' columns; they must resolve every independent row."""
        u, s, vt, rank_o = _svd(J[:, self.other_v])
        rank = rank_o if rank_o == self.n_rows else _svd(J)[3]
        if rank_o < rank:
            raise ConstraintModelError(
                f"task joints {list(self.task)}: not independent coordinates of the motion here "
                f"(the other joints resolve {rank_o} of the {rank} independent constraint rows)"
            )
        return u, s, vt, rank_o

    # ---- dynamics -------------------------------------------------------------------------
    def external_joint_forces(self, q: np.ndarray, forces) -> list:
        """Point forces ``(frame_id, f (3,))`` (world axes, at frame origins) as joint ``Force``s.

        ``data`` must hold the placements at ``q``.
        """
        fext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for frame_id, f in forces:
            frame = self.model.frames[frame_id]
            oMi = self.data.oMi[frame.parentJoint]
            R = oMi.rotation
            f_local = R.T @ np.asarray(f, float)
            r_local = R.T @ (self.data.oMf[frame_id].translation - oMi.translation)
            fext[frame.parentJoint] += pin.Force(f_local, skew(r_local) @ f_local)
        return fext

    def bias(self, q, v, a, forces=()) -> np.ndarray:
        """``M a + h - J_f^T f (nv,)`` by ``pin.rnea`` with external forces."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        fext = self.external_joint_forces(q, list(forces))
        return pin.rnea(self.model, self.data, q, v, a, fext).copy()

    def passive_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint springs and dampers ``-k * difference(spring_reference, q) - d * v (nv,)``."""
        spring = -self.stiffness * pin.difference(self.model, self.spring_reference, q)
        return spring - self.model.damping * v

    def state_residuals(self, q, v, a) -> dict:
        """``{"position"|"velocity"|"acceleration": (worst constraint, value)}`` of a state."""
        J = self.jacobian(q)
        r = self._residual_from_data()
        drift = self.drift(q, v)
        return {
            "position": self.worst_constraint(r),
            "velocity": self.worst_constraint(J @ v),
            "acceleration": self.worst_constraint(J @ a + drift),
        }

    def inverse_dynamics(
        self, q, v, a, forces=(), passive=None, *, state_tol: float = STATE_TOL
    ) -> InverseDynamicsResult:
        """Minimum-norm actuator torques and constraint forces at a state on the constraints.

        One sample of :meth:`inverse_dynamics_samples` (the same computation).

        Args:
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.
            a: ``(nv,)`` acceleration.
            forces: external point forces ``[(frame_id, f (3,))]`` in world axes.
            passive: ``(nv,)`` passive joint torques acting on the tree (springs, dampers).
            state_tol: tolerance on the state's constraint residuals (see ``STATE_TOL``).

        Returns:
            The :class:`InverseDynamicsResult`.

        Raises:
            InfeasibleMotionError: the state is off the constraints, or the actuators cannot
                produce the motion (``residual`` holds the unbalanced generalised force).
        """
        batch = self.inverse_dynamics_samples(
            np.asarray(q, float)[None],
            np.asarray(v, float)[None],
            np.asarray(a, float)[None],
            [(frame_id, np.asarray(f, float)[None]) for frame_id, f in forces],
            None if passive is None else np.asarray(passive, float)[None],
            state_tol=state_tol,
            _one_sample=True,
        )
        rank = int(batch.rank[0])
        return InverseDynamicsResult(
            batch.tau[0],
            self.split(batch.lam[0]),
            float(batch.residual[0]),
            rank,
            self.model.nv - rank,
            int(batch.internal[0]),
            batch.lam[0],
        )

    def _gather(self, Q, V, A, forces, passive):
        """Pinocchio per sample: ``J (N, m, nv)``, residual, drift ``(N, m)``, ``b (N, nv)``."""
        n_samples, m, nv = Q.shape[0], self.n_rows, self.model.nv
        J = np.empty((n_samples, m, nv))
        R = np.empty((n_samples, m))
        D = np.empty((n_samples, m))
        B = np.empty((n_samples, nv))
        for n in range(n_samples):
            self.jacobian(Q[n], out=J[n])
            R[n] = self._residual_from_data()
            self.drift(Q[n], V[n], out=D[n])
            B[n] = self.bias(Q[n], V[n], A[n], [(fid, F[n]) for fid, F in forces])
        if passive is not None:
            B -= passive
        return J, R, D, B

    def _check_states(self, Q, V, A, J, R, D, state_tol: float, prefix) -> None:
        """Refuse the first sample whose state is off the constraints (names the constraint)."""
        levels = (
            ("position", R, Q),
            ("velocity", (J @ V[..., None])[..., 0], V),
            ("acceleration", (J @ A[..., None])[..., 0] + D, A),
        )
        for level, values, x in levels:
            bad = np.abs(values).max(axis=1, initial=0.0) > state_tol * (1 + np.abs(x).max(axis=1))
            if np.any(bad):
                n = int(np.argmax(bad))
                name, worst = self.worst_constraint(values[n])
                raise InfeasibleMotionError(
                    f"{prefix(n)}constraint {name!r}: the state is off the constraints "
                    f"({level} residual {worst:.3e})",
                    worst,
                )

    def inverse_dynamics_samples(
        self,
        Q,
        V,
        A,
        forces=(),
        passive=None,
        *,
        state_tol: float = STATE_TOL,
        _one_sample: bool = False,
    ) -> InverseDynamicsSamples:
        """Minimum-norm torques and constraint forces of ``N`` states, the algebra batched.

        Pinocchio runs once per sample (rows, drift, ``rnea``); the SVDs and solves run on all
        samples at once. With ``P = I - V_r V_r^T`` the projector on the allowed motions
        (``V_r``: the independent rows of the SVD of ``J_c``), ``(S N)^T tau = N^T b`` is
        ``P S^T tau = P b``: its minimum-norm least-squares solution (truncated SVD) is the
        torque, and ``|P S^T tau - P b|`` what the actuators leave unbalanced.

        Args:
            Q: ``(N, nq)`` configurations.
            V: ``(N, nv)`` velocities.
            A: ``(N, nv)`` accelerations.
            forces: ``[(frame_id, F (N, 3))]`` point forces in world axes.
            passive: ``(N, nv)`` passive joint torques.
            state_tol: tolerance on the states' constraint residuals.

        Returns:
            The :class:`InverseDynamicsSamples`.

        Raises:
            InfeasibleMotionError: the first sample off the constraints or beyond the actuators,
                its message starting with ``"sample n: "``.
        """
        Q, V, A = (np.atleast_2d(np.asarray(x, float)) for x in (Q, V, A))
        m = self.n_rows
        prefix = (lambda n: "") if _one_sample else (lambda n: f"sample {n}: ")
        J, R, D, B = self._gather(Q, V, A, forces, passive)
        if m:
            self._check_states(Q, V, A, J, R, D, state_tol, prefix)
        return self._minimum_norm(J, B, prefix)

    def _minimum_norm(self, J: np.ndarray, B: np.ndarray, prefix) -> InverseDynamicsSamples:
        """The batched algebra of :meth:`inverse_dynamics_samples` on ``J (N, m, nv)``, ``b``."""
        n_samples, m, nv = J.shape
        if m:
            u, s, vt = np.linalg.svd(J, full_matrices=False)  # V_r is within the thin factors
            keep = s > RANK_RTOL * s[:, :1]
            rank = keep.sum(axis=1)
            rows = vt[:, : s.shape[1], :] * keep[..., None]  # V_r^T, zero beyond the rank
            P = np.eye(nv) - np.swapaxes(rows, 1, 2) @ rows
        else:
            rank = np.zeros(n_samples, dtype=int)
            P = np.broadcast_to(np.eye(nv), (n_samples, nv, nv))
        PS = P[:, :, self.actuated_v]  # (N, nv, na) = P S^T
        Pb = (P @ B[..., None])[..., 0]
        tau = np.zeros((n_samples, self.actuated_v.size))
        spanned = np.zeros(n_samples, dtype=int)
        if self.actuated_v.size:
            u2, s2, vt2 = np.linalg.svd(PS, full_matrices=False)
            keep2 = s2 > RANK_RTOL * s2[:, :1]
            inv2 = np.divide(1.0, s2, out=np.zeros_like(s2), where=keep2)
            coef = inv2 * (np.swapaxes(u2, 1, 2) @ Pb[..., None])[..., 0]
            tau = (np.swapaxes(vt2, 1, 2) @ coef[..., None])[..., 0]
            spanned = keep2.sum(axis=1)
        unbalanced = np.linalg.norm((PS @ tau[..., None])[..., 0] - Pb, axis=1)
        bad = unbalanced > FEASIBILITY_RTOL * (1.0 + np.linalg.norm(B, axis=1))
        if np.any(bad):
            n = int(np.argmax(bad))
            raise InfeasibleMotionError(
                f"{prefix(n)}the actuators cannot produce this motion: {nv - rank[n]} directions "
                f"of motion, the actuated joints {list(self.actuated)} span {spanned[n]} of them; "
                f"unbalanced generalised force {unbalanced[n]:.3e} (N, N*m)",
                float(unbalanced[n]),
            )
        rest = B.copy()
        rest[:, self.actuated_v] -= tau
        lam = np.zeros((n_samples, m))
        if m:  # minimum-norm lambda of J^T lambda = rest: U_r S_r^-1 V_r^T rest
            inv = np.divide(1.0, s, out=np.zeros_like(s), where=keep)
            coef = inv * (vt[:, : s.shape[1], :] @ rest[..., None])[..., 0]
            lam = (u[:, :, : s.shape[1]] @ coef[..., None])[..., 0]
        resid = rest - (np.swapaxes(J, 1, 2) @ lam[..., None])[..., 0]
        return InverseDynamicsSamples(
            tau,
            lam,
            np.abs(resid).max(axis=1, initial=0.0),
            rank,
            self.actuated_v.size - spanned,
            self.slices,
        )

    def _joints_moving(self, direction: np.ndarray, tol: float = 1e-6) -> list[str]:
        """Names of the joints whose rates in ``direction (nv,)`` exceed ``tol``."""
        names = []
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            if np.any(np.abs(direction[joint.idx_v : joint.idx_v + joint.nv]) > tol):
                names.append(self.model.names[j])
        return sorted(names)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M (nv, nv)`` (``pin.crba`` fills one triangle; armature included)."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def forward_dynamics(self, q, v, tau, forces=(), passive=None) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations and constraint forces for given actuator torques.

        Null-space form of ``[[M, -J_c^T], [J_c, 0]] [a; lambda] = [S^T tau + tau_p - h + J_f^T
        f; -drift]`` on the independent rows of ``J_c``; forces in dependent directions are the
        minimum-norm ones.

        Args:
            q: ``(nq,)`` configuration on the constraints.
            v: ``(nv,)`` velocity on the constraints.
            tau: ``(na,)`` actuator torques.
            forces: external point forces ``[(frame_id, f (3,))]``.
            passive: ``(nv,)`` passive joint torques.

        Returns:
            ``a (nv,)`` and ``lambda (n_rows,)``.

        Raises:
            SingularDynamicsError: ``N^T M N`` singular; the message names the joints that move
                without inertia.

        """
        q, v = np.asarray(q, float), np.asarray(v, float)
        nv = self.model.nv
        last = self._last_rows  # the state complete_state just returned (a simulation step)
        if last is not None and last[0] == q.tobytes() and last[1] == v.tobytes():
            J, drift, Jo_inv = last[2:]
        else:
            J, drift = self.jacobian_and_drift(q, v)
            Jo_inv = self._task_inverse(J)
        M = self.mass_matrix(q)
        rhs = -self.bias(q, v, self._zero, forces)
        rhs[self.actuated_v] += tau
        if passive is not None:
            rhs += np.asarray(passive, float)
        if Jo_inv is not None:
            solved = self._task_forward_dynamics(J, Jo_inv, drift, M, rhs)
            if solved is not None:
                return solved
        if self.n_rows:
            u, s, vt, rank = _svd(J)
        else:
            u, s, vt, rank = np.zeros((0, 0)), np.zeros(0), np.eye(nv), 0
        N = vt[rank:].T
        a_p = -(vt[:rank].T / s[:rank]) @ (u[:, :rank].T @ drift) if rank else np.zeros(nv)
        Mr = N.T @ M @ N
        if N.shape[1]:
            w, vec = np.linalg.eigh(Mr)
            if w[0] <= MASS_RTOL * max(w[-1], 1e-300):
                joints = self._joints_moving(N @ vec[:, 0])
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
        lam = (
            (u[:, :rank] / s[:rank]) @ (vt[:rank] @ (M @ a - rhs))
            if rank
            else np.zeros(self.n_rows)
        )
        return a, lam

    def _task_forward_dynamics(self, J, Jo_inv, drift, M, rhs):
        """:meth:`forward_dynamics` in the task basis ``N = [I; -J_o^-1 J_t]``, or ``None``.

        The same accelerations (``J a + drift = 0`` and ``N^T (M a - rhs) = 0`` determine
        them) and forces (``lambda = J_o^-T (M a - rhs)_o``, unique at full row rank). It
        answers only when ``N^T M N`` is certainly regular: with ``N_o`` the orthonormal basis
        of the SVD path, ``cond(N_o^T M N_o) <= cond(N^T M N) cond(N^T N)`` and ``cond(N^T N)
        <= 1 + |X|_F^2``; else the SVD path decides (and explains).
        """
        t, o = self.task_v, self.other_v
        X = Jo_inv @ J[:, t]
        Nb = np.empty((self.model.nv, t.size))
        Nb[t] = np.eye(t.size)
        Nb[o] = -X
        a_p = np.zeros(self.model.nv)
        a_p[o] = -Jo_inv @ drift
        Mr = Nb.T @ M @ Nb
        w = np.linalg.eigvalsh(Mr)
        if not w[0] > 10.0 * MASS_RTOL * w[-1] * (1.0 + float((X**2).sum())):
            return None
        a = a_p + Nb @ np.linalg.solve(Mr, Nb.T @ (rhs - M @ a_p))
        lam = Jo_inv.T @ (M @ a - rhs)[o]
        return a, lam

    # ---- many samples: Pinocchio per sample, linear algebra batched -----------------------
    def batch_inverse_dynamics(self, Q_seed, V_task, A_task, forces=(), *, tol: float = 1e-13):
        """State completion and minimum-norm inverse dynamics for ``N`` samples.

        For a task selection whose other joints resolve the constraint rows one to one (square,
        invertible ``J_o``, e.g. the RAPM). ``Q_seed (N, nq)`` are configurations near the
        constraints (projected where their residual exceeds ``tol``), ``V_task, A_task (N, k)``
        the task rates; ``forces`` a list of ``(frame_id, F (N, 3))``. Pinocchio runs twice per
        sample (rows at ``q``; drift and ``rnea`` at ``(q, v)``); the solves run on all samples
        at once (:func:`task_minimum_norm`, with the SVD of :meth:`inverse_dynamics_samples` for
        the samples it cannot certify).

        Returns:
            ``tau (N, na)``, ``lambda (N, m)``, the completed ``Q, V, A`` and the residuals.

        Raises:
            ConstraintModelError: no task selection, or ``J_o`` not square.
            InfeasibleMotionError: a sample beyond the actuators (``"sample n: "``).

        """
        if self.task_v is None or self.other_v.size != self.n_rows:
            raise ConstraintModelError(
                "batch_inverse_dynamics needs a task selection leaving one other joint rate per "
                f"constraint row ({self.n_rows} rows)"
            )
        Q = np.array(Q_seed, dtype=float)
        V_task, A_task = np.asarray(V_task, float), np.asarray(A_task, float)
        N, nv = Q.shape[0], self.model.nv
        t, o = self.task_v, self.other_v
        J, J_f, pos_res, P = self._batch_rows(Q, [frame_id for frame_id, _ in forces], tol)
        Jo_inv = self._batch_task_inverse(J)
        X = Jo_inv @ np.take(J, t, axis=2)  # dv_o / dv_t
        V = np.empty((N, nv))
        V[:, t] = V_task
        V[:, o] = -(X @ V_task[..., None])[..., 0]
        drift = self._batch_drift(Q, V, P)
        A = np.empty((N, nv))
        A[:, t] = A_task
        A[:, o] = -(X @ A_task[..., None])[..., 0] - (Jo_inv @ drift[..., None])[..., 0]
        B = self._batch_rnea(Q, V, A)
        for i, (_, F) in enumerate(forces):  # M a + h - J_f^T f
            B -= (np.swapaxes(J_f[i], 1, 2) @ np.asarray(F, float)[..., None])[..., 0]
        solution = self._task_minimum_norm(J, Jo_inv, X, B)
        tau, lam = solution.tau, solution.lam
        residuals = dict(
            position=float(pos_res.max(initial=0.0)),
            velocity=float(np.abs((J @ V[..., None])[..., 0]).max(initial=0.0)),
            acceleration=float(np.abs((J @ A[..., None])[..., 0] + drift).max(initial=0.0)),
            dynamics=float(solution.residual.max(initial=0.0)),
        )
        return tau, lam, Q, V, A, residuals

    def _batch_task_inverse(self, J: np.ndarray) -> np.ndarray:
        """``J_o^-1 (N, m, m)``: used three times, and its norm certifies the rank.

        Raises:
            ConstraintModelError: ``J_o`` singular at a sample (names the first).

        """
        Jo = np.take(J, self.other_v, axis=2)  # take: 3x faster than J[..., o]
        try:
            inv = np.linalg.inv(Jo)
            with np.errstate(over="ignore", invalid="ignore"):
                size = np.sqrt((inv**2).sum(axis=(-2, -1)) * (Jo**2).sum(axis=(-2, -1)))
            # LU meets an exact zero pivot only by luck of rounding: judge by the condition bound
            singular = ~(size < 1.0 / np.finfo(float).eps)
        except np.linalg.LinAlgError:
            inv = None
            singular = np.array([np.linalg.matrix_rank(a) < a.shape[0] for a in Jo])
        if np.any(singular):
            raise ConstraintModelError(
                f"sample {int(np.argmax(singular))}: "
                f"task joints {list(self.task)}: not independent coordinates of the motion here "
                "(the other joints' columns are singular)"
            )
        return inv

    def _batch_rows(self, Q: np.ndarray, force_frames, tol: float):
        """Rows, point-force Jacobians and position residuals of ``N`` configurations.

        Returns ``J (N, m, nv)``, ``J_f (len(force_frames), N, 3, nv)``, ``(N,)`` residuals and,
        for point rows, the frame positions ``P`` (else ``None``); configurations whose
        residual exceeds ``tol`` are projected in place (the task joints fixed).
        """
        model, data = self.model, self.data
        N, nv, m = Q.shape[0], model.nv, self.n_rows
        if self._points is not None and self._stacked is not None:
            return self._batch_point_rows(Q, list(force_frames), tol)
        J = np.empty((N, m, nv))
        J_f = np.empty((len(force_frames), N, 3, nv))  # LOCAL_WORLD_ALIGNED, linear rows
        R = np.empty((N, m))

        def evaluate(n: int) -> None:
            self.jacobian(Q[n], out=J[n])
            self._residual_from_data(out=R[n])
            for i, frame_id in enumerate(force_frames):
                J_f[i, n] = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]

        for n in range(N):
            evaluate(n)
        pos_res = np.abs(R).max(axis=1, initial=0.0)
        for n in np.flatnonzero(pos_res > tol):  # rare: the seed is off the manifold
            self._project_sample(Q, n, tol, pos_res)
            evaluate(n)
        return J, J_f, pos_res, None

    def _project_sample(self, Q: np.ndarray, n: int, tol: float, pos_res: np.ndarray) -> None:
        try:
            Q[n] = self.project_configuration(Q[n], fixed=self.task_v, tol=tol)
        except ClosureError:
            pass  # reported through the position residual
        pos_res[n] = np.abs(self.residual(Q[n])).max(initial=0.0)

    def _batch_point_rows(self, Q: np.ndarray, force_frames: list, tol: float):
        """:meth:`_batch_rows` for point rows, three reads per sample.

        One ``computeJointJacobians``, one ``getConstraintsJacobian`` (loops, plane points and
        force points stacked, see :func:`.frame_point_constraint`) and the parent joints'
        placements.
        """
        model, data = self.model, self.data
        N, nv, m = Q.shape[0], model.nv, self.n_rows
        points, *_, normals, offsets = self._points
        n_rigid, n_planes = self.n_rigid_rows, normals.shape[0]
        key = tuple(force_frames)
        if key not in self._point_stacks:
            models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
            aux = [r.plane.frame_id for r in self.rows[len(self.constraints) :]] + force_frames
            for c in self.constraints + [frame_point_constraint(model, f) for f in aux]:
                models.append(c)
                datas.append(c.createData())
            pairs = [(models[i], datas[i]) for i in range(len(models))]
            self._point_stacks[key] = (models, datas, pairs)
        models, datas, pairs = self._point_stacks[key]
        stacked = np.empty((N, n_rigid + 3 * (n_planes + len(force_frames)), nv))
        H = np.empty((N, len(points.joints), 4, 4))

        def evaluate(n: int) -> None:
            pin.computeJointJacobians(model, data, Q[n])
            for c, cd in pairs:
                c.calc(model, data, cd)
            stacked[n] = pin.getConstraintsJacobian(model, data, models, datas)
            points.read_placements(data, H[n])

        for n in range(N):
            evaluate(n)
        P = points.positions(H)
        pos_res = np.abs(self._point_values(P, offsets)).max(axis=1, initial=0.0)
        for n in np.flatnonzero(pos_res > tol):  # rare: the seed is off the manifold
            self._project_sample(Q, n, tol, pos_res)
            evaluate(n)
            P[n] = points.positions(H[n : n + 1])[0]
        J = np.empty((N, m, nv))
        J[:, :n_rigid] = stacked[:, :n_rigid]
        plane_points = stacked[:, n_rigid : n_rigid + 3 * n_planes].reshape(N, n_planes, 3, nv)
        J[:, n_rigid:] = np.einsum("npkv,pk->npv", plane_points, normals)
        J_f = stacked[:, n_rigid + 3 * n_planes :].reshape(N, len(force_frames), 3, nv)
        return J, np.swapaxes(J_f, 0, 1), pos_res, P

    def _batch_drift(self, Q: np.ndarray, V: np.ndarray, P) -> np.ndarray:
        """``J_c_dot v (N, m)`` of ``N`` states.

        Point rows: ``J`` and ``dJ`` read once per sample (frame positions ``P`` from
        :meth:`_batch_rows`); other rows: row by row.
        """
        N = Q.shape[0]
        drift = np.empty((N, self.n_rows))
        if self._points is None:
            for n in range(N):
                self.drift(Q[n], V[n], out=drift[n])
            return drift
        model, data = self.model, self.data
        points = self._points[0]
        nv = model.nv
        Jw, dJw = np.empty((N, 6, nv)), np.empty((N, 6, nv))
        for n in range(N):
            pin.computeJointJacobiansTimeVariation(model, data, Q[n], V[n])
            Jw[n] = data.J
            dJw[n] = data.dJ
        return self._point_values(points.classical_accelerations(Jw, dJw, V, P))

    def _batch_rnea(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> np.ndarray:
        """``M a + h (N, nv)`` in one call (``pin.rneaInParallel``, ``RNEA_THREADS`` threads).

        The pool copies the model now: ``self.model`` may have been edited since construction
        (loaders set damping and armature).
        """
        B = np.empty((Q.shape[0], self.model.nv))  # B.T is column-major: written in place
        pool = pin.ModelPool(self.model, RNEA_THREADS)
        Q, V, A = (np.ascontiguousarray(x) for x in (Q, V, A))
        pin.rneaInParallel(RNEA_THREADS, pool, Q.T, V.T, A.T, B.T)
        return B

    def _task_minimum_norm(self, J, Jo_inv, X, B) -> InverseDynamicsSamples:
        """:meth:`_minimum_norm` through the task coordinates, SVD-free where it is certified.

        With ``N = [I; -X]`` (rows ``task_v``, ``other_v``) a basis of the allowed motions and
        ``G = (S N)^T (k, na)``, the torques are ``tau = G^T (G G^T)^-1 N^T b`` (the same
        minimum-norm solution: ``P S^T tau = P b`` holds iff ``N^T S^T tau = N^T b``) and
        ``lambda = J_o^-T (b - S^T tau)_o`` (unique when ``J`` has full row rank). A sample
        takes this path when both ranks are certain with a margin of 10 over ``RANK_RTOL``:
        ``J`` has full row rank (``s_min(J) >= 1 / |J_o^-1|_F`` and ``s_max(J) <= |J|_F``) and
        the singular values of ``P S^T = N (N^T N)^-1 G``, whose condition number is at most
        ``cond(G) cond(N)``, are all kept. The other samples go through the SVDs.

        Args:
            J: ``(N, m, nv)`` constraint rows.
            Jo_inv: ``(N, m, m)`` inverse of the other joints' columns.
            X: ``(N, m, k)`` ``J_o^-1 J_t``.
            B: ``(N, nv)`` ``M a + h - J_f^T f - tau_p``.

        Returns:
            The :class:`InverseDynamicsSamples`.

        Raises:
            InfeasibleMotionError: the first sample beyond the actuators.

        """
        n_samples, m, nv = J.shape
        t, o, act = self.task_v, self.other_v, self.actuated_v
        k, na = t.size, act.size
        Nb = np.empty((n_samples, nv, k))  # N = [I; -X]
        Nb[:, t] = np.eye(k)
        Nb[:, o] = -X
        G = np.swapaxes(np.take(Nb, act, axis=1), 1, 2)  # (N, k, na)
        GGt = G @ np.swapaxes(G, 1, 2)
        w_G = np.linalg.eigvalsh(GGt)  # cond(G)^2 = w_max / w_min
        # N^T N = I + X^T X: its eigenvalues lie in [1, 1 + |X|_F^2], a bound on cond(N)^2
        cond2_N = 1.0 + (X**2).sum(axis=(1, 2))
        margin = (0.1 / RANK_RTOL) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            cond2 = (w_G[:, -1] / w_G[:, 0]) * cond2_N
        fast = (w_G[:, 0] > 0) & (cond2 < margin) & _certainly_full_row_rank(J, Jo_inv)
        fast &= k <= na
        rank = np.full(n_samples, m)
        internal = np.full(n_samples, na - k)
        # every sample through the fast formulas (no gathers), the doubtful ones overwritten
        GGt[~fast] = np.eye(k)
        with np.errstate(all="ignore"):
            B_o = np.take(B, o, axis=1)
            Ntb = np.take(B, t, axis=1) - (np.swapaxes(X, 1, 2) @ B_o[..., None])[..., 0]
            tau = (np.swapaxes(G, 1, 2) @ np.linalg.solve(GGt, Ntb[..., None]))[..., 0]
            rest = B.copy()
            rest[:, act] -= tau
            rest_o = np.take(rest, o, axis=1)
            lam = (np.swapaxes(Jo_inv, 1, 2) @ rest_o[..., None])[..., 0]
            resid = np.abs(rest - (np.swapaxes(J, 1, 2) @ lam[..., None])[..., 0]).max(
                axis=1, initial=0.0
            )
        slow = np.flatnonzero(~fast)
        if slow.size:
            sol = self._minimum_norm(J[slow], B[slow], lambda i: f"sample {slow[i]}: ")
            tau[slow], lam[slow], resid[slow] = sol.tau, sol.lam, sol.residual
            rank[slow], internal[slow] = sol.rank, sol.internal
        return InverseDynamicsSamples(tau, lam, resid, rank, internal, self.slices)
