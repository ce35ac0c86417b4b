"""The constrained model: a tree, the rows that close it, its actuated and task joints.

With actuated joints ``S`` (rows of the identity), passive joint torques ``tau_p`` (springs,
dampers), external point forces ``f`` and the constraint rows ``J_c`` of :mod:`.rows`,

    M a + h - J_f^T f - tau_p = S^T tau + J_c^T lambda,        J_c a + drift = 0.       (*)

``S^T`` is :attr:`ConstrainedModel.actuation_matrix` ``(nv, n_actuators)``: by default the
columns of the identity at the actuated joints times their ``gear``; a loader sets it for
actuators that drive several joints (an MJCF fixed tendon). ``tau`` holds one force per actuator
(:attr:`ConstrainedModel.actuators`).

Everything is rank revealing (:mod:`.rank`): ``J_c = U diag(s) V^T``; ``N`` (the last ``nv -
rank`` columns of ``V``) spans the motions the constraints allow, its dimension is the mobility.
A task selection (joints whose coordinates parametrise the motion, the others ``o``) gives the
basis ``N = [I; -J_o^-1 J_t]`` instead, without SVD where the ranks are certain.

:class:`ConstrainedModel` holds the selection and the tree's dynamics terms; the algorithms are
modules, each one concept, bound here as methods:

* :mod:`.projection`: closing the loops (``phi(q) = 0``) and completing ``v``, ``a`` from the
  task rates: :meth:`~ConstrainedModel.project_configuration`,
  :meth:`~ConstrainedModel.complete_state`;
* :mod:`.inverse`: minimum-norm torques and forces of given states, refusing infeasible ones:
  :meth:`~ConstrainedModel.inverse_dynamics`, :meth:`~ConstrainedModel.inverse_dynamics_samples`;
* :mod:`.batch`: completion and inverse dynamics of many task samples at once:
  :meth:`~ConstrainedModel.batch_inverse_dynamics`;
* :mod:`.forward`: accelerations and forces for given torques:
  :meth:`~ConstrainedModel.forward_dynamics`.

Configurations move with ``pin.integrate`` and ``pin.difference`` only, so ball joints,
free-flyers and other ``nq != nv`` joints are handled like revolute ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import ConstraintModelError, RapmError
from ..spatial import skew
from . import batch, forward, inverse, projection
from .arguments import configurations, numbers, point_forces
from .constraints import AnyConstraint, JointCoupling, PlaneContact
from .rank import Tolerances, certainly_full_row_rank, svd_rank, task_basis
from .rows import ConstraintStack


def joint_v_indices(model: pin.Model, names: Iterable[str], what: str) -> np.ndarray:
    """The velocity coordinates of named joints, in their order.

    Args:
        model: the tree.
        names: joint names.
        what: how the list is called in messages (``"actuated joints"``).

    Returns:
        ``(sum of the joints' nv,)`` integer indices into ``v``.

    Raises:
        ConstraintModelError: an unknown joint, or one listed twice.

    """
    idx = []
    for name in names:
        if not model.existJointName(name):
            raise ConstraintModelError(f"{what}: no joint named {name!r} in the model")
        joint = model.joints[model.getJointId(name)]
        idx.extend(range(joint.idx_v, joint.idx_v + joint.nv))
    if len(set(idx)) != len(idx):
        raise ConstraintModelError(f"{what}: a joint is listed twice")
    return np.array(idx, dtype=int)


class ConstrainedModel(ConstraintStack):
    """A kinematic tree, the constraints that close it, its actuated and (optionally) task joints.

    The rows (``residual``, ``jacobian``, ``drift``, ``slices``, ...) are those of
    :class:`~.rows.ConstraintStack`; the dynamics are the equations (*) of the module.

    Args:
        model: the tree (copied; two frames per rigid constraint are added to the copy).
        constraints: ``RigidConstraintModel``s (``CONTACT_3D``/``CONTACT_6D``, any reference
            frame, between any two joints) or Pinocchio 4 anchor constraints that convert.
            Unnamed ones get ``"connect <joint1>-<joint2>"`` / ``"weld <joint1>-<joint2>"``.
        actuated: joint names; their velocity coordinates, in this order, are ``tau``.
        task: joint names whose coordinates parametrise the motion (for :meth:`complete_state`
            and :meth:`batch_inverse_dynamics`).
        planes: bilateral :class:`~.constraints.PlaneContact`s.
        couplings: :class:`~.constraints.JointCoupling`s of scalar joints.
        tolerances: a :class:`~.rank.Tolerances` to start from (default: the documented
            defaults); the keyword options below override its fields.
        rank_rtol: relative singular-value threshold of dependent rows (default 1e-5).
        closure_tol: position residual accepted by the projection in the independent rows'
            directions (default ``1e-12 max(1, L)``, ``L`` the model's size in m).
        dependent_tol: residual accepted in the dependent rows' directions (default
            ``10 rank_rtol L``: what a geometric error the rank test ignores leaves open).
        state_tol: states given to the dynamics must satisfy the independent rows to
            ``state_tol (1 + |x|)`` (default 1e-8).

    Raises:
        ConstraintModelError: an unsupported constraint, an unknown joint, a duplicate name, a
            tolerance that is not a positive number.

    """

    def __init__(
        self,
        model: pin.Model,
        constraints: Iterable[AnyConstraint] = (),
        actuated: Iterable[str] = (),
        task: Iterable[str] | None = None,
        planes: Sequence[PlaneContact] = (),
        couplings: Sequence[JointCoupling] = (),
        tolerances: Tolerances | None = None,
        *,
        rank_rtol: float | None = None,
        closure_tol: float | None = None,
        dependent_tol: float | None = None,
        state_tol: float | None = None,
    ):
        """Copy the model, add the constraint frames, index the rows and the selections."""
        super().__init__(model, constraints, planes, couplings)
        options = dict(
            rank_rtol=rank_rtol,
            closure_tol=closure_tol,
            dependent_tol=dependent_tol,
            state_tol=state_tol,
        )
        base = Tolerances() if tolerances is None else tolerances
        if not isinstance(base, Tolerances):
            raise ConstraintModelError(f"tolerances: a Tolerances, not {type(base).__name__}")
        given = {k: v for k, v in options.items() if v is not None}
        #: the resolved :class:`~.rank.Tolerances` every algorithm reads
        self.tolerances = dataclasses.replace(base, **given).resolved(self.model)
        self.actuated = tuple(actuated)
        #: ``(na,)`` velocity coordinates of the actuated joints (``S``)
        self.actuated_v = joint_v_indices(self.model, self.actuated, "actuated joints")
        #: motors the file names but froze (a URDF+YAML ``FIXED`` motor): not in ``actuated``
        self.frozen_motors = ()
        self.task = None if task is None else tuple(task)
        #: ``(k,)`` velocity coordinates of the task joints (``None`` without a task)
        self.task_v = (
            None if task is None else joint_v_indices(self.model, self.task, "task joints")
        )
        #: ``(nv - k,)`` the other velocity coordinates (``o``)
        self.other_v = None if task is None else np.setdiff1d(np.arange(self.model.nv), self.task_v)
        #: joint torque per unit motor command of each actuated coordinate (1 unless loaded)
        self.gear = np.ones(self.actuated_v.size)
        #: joint springs ``tau = -k * difference(spring_reference, q)`` per velocity coordinate
        self.stiffness = np.zeros(self.model.nv)
        self.spring_reference = pin.neutral(self.model)
        #: a configuration on (or near) the constraints, used for the rank and the mobility
        self.q_reference = pin.neutral(self.model)
        self._rank_at_reference = None
        self._actuators = None  # set by set_actuation; else the actuated joints with gear
        self._actuation_matrix = None
        #: the compiled MuJoCo model and its coordinate maps (a model loaded from MJCF)
        self.mujoco = None
        # (q bytes, v bytes, J, drift, J_o^-1) of the last complete_state, for forward_dynamics
        self._last_rows = None
        self._sub_rows = {}  # (parent other_v, rows, m) -> the indices of batch.sub_samples
        self._rnea_pool = None  # batch.batch_rnea's pin.ModelPool (a copy of the model)

    # ---- the algorithms, one module each -----------------------------------------------
    project_configuration = projection.project_configuration
    complete_state = projection.complete_state
    inverse_dynamics = inverse.inverse_dynamics
    inverse_dynamics_samples = inverse.inverse_dynamics_samples
    batch_inverse_dynamics = batch.batch_inverse_dynamics
    forward_dynamics = forward.forward_dynamics

    # ---- the actuators ------------------------------------------------------------------
    @property
    def actuators(self) -> tuple[str, ...]:
        """The actuators' names, the order of ``tau`` (default: the actuated coordinates)."""
        if self._actuators is not None:
            return self._actuators
        names = []
        for name in self.actuated:
            nv = self.model.joints[self.model.getJointId(name)].nv
            names.extend([name] if nv == 1 else [f"{name}[{k}]" for k in range(nv)])
        return tuple(names)

    @property
    def actuation_matrix(self) -> np.ndarray:
        """``S^T (nv, n_actuators)``: the generalised force of each unit actuator force.

        Default: ``gear`` at the actuated coordinates (a copy; set it with
        :meth:`set_actuation`).
        """
        if self._actuation_matrix is not None:
            return self._actuation_matrix
        A = np.zeros((self.model.nv, self.actuated_v.size))
        A[self.actuated_v, np.arange(self.actuated_v.size)] = self.gear
        return A

    def set_actuation(self, names: Sequence[str], actuation_matrix: ArrayLike) -> None:
        """Actuators that are not (only) joint motors: their names and ``S^T``.

        Args:
            names: the actuators, the order of ``tau``.
            actuation_matrix: ``(nv, len(names))`` generalised force per unit actuator force.

        Raises:
            ConstraintModelError: a wrong shape, a non-finite entry, a duplicate name.

        """
        names = tuple(str(n) for n in names)
        try:
            A = np.array(actuation_matrix, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ConstraintModelError(f"actuation_matrix: not numbers ({exc})") from exc
        if A.size == 0 and not names:
            A = A.reshape(self.model.nv, 0)
        if A.shape != (self.model.nv, len(names)):
            raise ConstraintModelError(
                f"actuation_matrix: shape {A.shape}, expected ({self.model.nv}, {len(names)})"
            )
        if not np.all(np.isfinite(A)):
            raise ConstraintModelError("actuation_matrix: non-finite entries")
        if len(set(names)) != len(names):
            raise ConstraintModelError("actuators: a name is listed twice")
        A.setflags(write=False)
        self._actuators, self._actuation_matrix = names, A

    # ---- rank and mobility -------------------------------------------------------------
    def _reference_rank(self) -> int:
        if self._rank_at_reference is None:
            self._rank_at_reference = self.rank(self.project_configuration(self.q_reference))
        return self._rank_at_reference

    def _row_basis(self) -> np.ndarray | None:
        """Indices of ``rank`` independent rows at the reference (pivoted QR), or ``None``.

        The inverse dynamics certify per sample that these rows stay independent and span the
        others (:func:`.inverse.certified_minimum_norm`) instead of an SVD per sample.
        """
        key = self.q_reference.tobytes()
        if getattr(self, "_row_basis_cache", (None,))[0] != key:
            import scipy.linalg  # only here: the pivoted QR

            try:
                J = self.jacobian(self.project_configuration(self.q_reference))
            except RapmError:
                rows = None
            else:
                rank = svd_rank(J, self.tolerances.rank_rtol)[3]
                rows = np.sort(scipy.linalg.qr(J.T, pivoting=True, mode="r")[1][:rank])
            self._row_basis_cache = (key, rows)
        return self._row_basis_cache[1]

    @property
    def n_independent_rows(self) -> int:
        """Independent constraint rows at the (closed) reference configuration."""
        return self._reference_rank()

    @property
    def mobility(self) -> int:
        """Degrees of freedom of the closed mechanism at the reference configuration."""
        return self.model.nv - self._reference_rank()

    def null_space_basis(self, J: np.ndarray) -> np.ndarray:
        """A basis ``N`` of the motions the rows allow (``J_c N = 0``).

        Args:
            J: ``(n_rows, nv)`` constraint rows.

        Returns:
            ``N (nv, k)``: ``dv / dv_task`` (``[I; -J_o^+ J_t]``) with a task selection, else
            orthonormal (the last ``nv - rank`` right singular vectors).

        Raises:
            ArgumentError: ``J`` of the wrong shape or not finite.

        """
        J = numbers("null_space_basis", "J", J, (self.n_rows, self.model.nv))
        if self.task_v is not None:
            t, o = self.task_v, self.other_v
            rcond = self.tolerances.rank_rtol
            return task_basis(t, o, np.linalg.lstsq(J[:, o], J[:, t], rcond=rcond)[0])
        if J.shape[0] == 0:
            return np.eye(self.model.nv)
        _, _, vt, rank = svd_rank(J, self.tolerances.rank_rtol)
        return vt[rank:].T

    # ---- the task selection ------------------------------------------------------------
    def _task_inverse(self, J: np.ndarray) -> np.ndarray | None:
        """``J_o^-1 (m, m)`` when ``J_o`` is square and ``J`` certainly has full row rank.

        At full rank the SVDs of :meth:`_check_task` and :func:`.rank.svd_rank` would keep
        every row; on ``None`` the caller takes the SVD path.
        """
        if self.task_v is None or self.other_v.size != self.n_rows or not self.n_rows:
            return None
        try:
            Jo_inv = np.linalg.inv(J[:, self.other_v])
        except np.linalg.LinAlgError:
            return None
        full = certainly_full_row_rank(J, Jo_inv, self.tolerances.rank_rtol)
        return Jo_inv if full else None

    def _check_task(self, J: np.ndarray):
        """SVD of the other joints' columns; they must resolve every independent row.

        Raises:
            ConstraintModelError: the task joints are not independent coordinates at ``J``.

        """
        rtol = self.tolerances.rank_rtol
        u, s, vt, rank_o = svd_rank(J[:, self.other_v], rtol)
        rank = rank_o if rank_o == self.n_rows else svd_rank(J, rtol)[3]
        if rank_o < rank:
            raise ConstraintModelError(
                f"task joints {list(self.task)}: not independent coordinates of the motion here "
                f"(the other joints resolve {rank_o} of the {rank} independent constraint rows)"
            )
        return u, s, vt, rank_o

    # ---- the tree's dynamics terms -----------------------------------------------------
    def external_joint_forces(self, q: np.ndarray, forces: Iterable[tuple[int, ArrayLike]]) -> list:
        """Point forces as the joint ``Force``s of ``pin.rnea`` (``-J_f^T f`` in (*)).

        Args:
            q: ``(nq,)`` configuration; ``data`` must hold the placements at ``q``.
            forces: ``[(frame_id, f (3,))]``, ``f`` in world axes (N) at the frame's origin.

        Returns:
            ``njoints`` ``pin.Force``s in the joints' local frames.

        Raises:
            ArgumentError: ``q`` or a force of the wrong shape, an unknown frame.

        """
        configurations("external_joint_forces", "q", self.model, q, False)
        return self._external_joint_forces(
            point_forces("external_joint_forces", self, forces, None)
        )

    def _external_joint_forces(self, forces: list) -> list:
        fext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for frame_id, f in forces:
            frame = self.model.frames[frame_id]
            oMi = self.data.oMi[frame.parentJoint]
            R = oMi.rotation
            f_local = R.T @ f
            r_local = R.T @ (self.data.oMf[frame_id].translation - oMi.translation)
            fext[frame.parentJoint] += pin.Force(f_local, skew(r_local) @ f_local)
        return fext

    def bias(
        self,
        q: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        forces: Iterable[tuple[int, ArrayLike]] = (),
    ) -> np.ndarray:
        """The left side of (*) without the passive torques, by ``pin.rnea``.

        Args:
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.
            a: ``(nv,)`` acceleration.
            forces: ``[(frame_id, f (3,))]`` external point forces in world axes.

        Returns:
            ``M a + h - J_f^T f (nv,)`` (N, N*m).

        Raises:
            ArgumentError: an argument of the wrong kind or shape, or not finite (named).

        """
        nv = self.model.nv
        q = configurations("bias", "q", self.model, q, False)
        v, a = numbers("bias", "v", v, (nv,)), numbers("bias", "a", a, (nv,))
        return self._bias(q, v, a, point_forces("bias", self, forces, None))

    def _bias(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, forces: list) -> np.ndarray:
        if not forces:  # rnea does its own kinematics: the frames are only needed for forces
            return pin.rnea(self.model, self.data, q, v, a).copy()
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        fext = self._external_joint_forces(forces)
        return pin.rnea(self.model, self.data, q, v, a, fext).copy()

    def passive_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Joint springs and dampers ``tau_p`` of (*).

        Args:
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.

        Returns:
            ``-k * difference(spring_reference, q) - d * v (nv,)`` (``k``: :attr:`stiffness`,
            ``d``: ``model.damping``).

        Raises:
            ArgumentError: ``q`` or ``v`` of the wrong shape or not finite.

        """
        q = configurations("passive_torques", "q", self.model, q, False)
        v = numbers("passive_torques", "v", v, (self.model.nv,))
        spring = -self.stiffness * pin.difference(self.model, self.spring_reference, q)
        return spring - self.model.damping * v

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The joint-space mass matrix ``M`` of (*), armature included.

        Args:
            q: ``(nq,)`` configuration.

        Returns:
            ``M (nv, nv)``, symmetric (``pin.crba`` fills one triangle).

        Raises:
            ArgumentError: ``q`` of the wrong shape, not finite, non-unit quaternions.

        """
        return self._mass_matrix(configurations("mass_matrix", "q", self.model, q, False))

    def _mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T
