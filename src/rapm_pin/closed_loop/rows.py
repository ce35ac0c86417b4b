"""All constraint rows of a model, stacked: residual ``phi(q)``, ``J_c``, drift, names and rank.

The rigid constraints come first (in their order), then the plane contacts; each owns the slice
:attr:`ConstraintStack.slices` ``[name]`` of the ``n_rows`` stacked rows, and its force ``lambda``
the same slice of the stacked forces. Per constraint the rows are those of :mod:`.constraints`:

    phi(q) = 0,        J_c v = 0,        J_c a + drift = 0,        drift = J_c_dot v.

Two shortcuts read Pinocchio fewer times and give the same rows (tested): every rigid row in
one ``getConstraintsJacobian`` call when no constraint is in ``WORLD`` (Pinocchio has no
``WORLD`` 3-D contact), and, when every row is a point row (3-D contacts in
``LOCAL_WORLD_ALIGNED`` or ``WORLD``, planes, quadric surfaces), the bulk frame reads of
:mod:`.points` used by the batch (:mod:`.batch`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pinocchio as pin

from ..errors import ArgumentError, ConstraintModelError
from .arguments import configurations, numbers
from .constraints import (
    AnyConstraint,
    ConstraintRows,
    CouplingRows,
    JointCoupling,
    PlaneContact,
    PlaneRows,
    SurfaceContact,
    SurfaceRows,
    TreeState,
    as_rigid_constraint,
    generated_name,
    jacobian_rows,
)
from .points import LocalDrifts, PointRows
from .rank import DEFAULT_TOLERANCES, svd_rank


class ConstraintStack:
    """The constraints that close a kinematic tree, as one stack of ``n_rows`` rows.

    Args:
        model: the tree (copied; two frames per rigid constraint are added to the copy).
        constraints: ``RigidConstraintModel``s (``CONTACT_3D``/``CONTACT_6D``, any reference
            frame, between any two joints) or Pinocchio 4 anchor constraints that convert.
            Unnamed ones get ``"connect <joint1>-<joint2>"`` / ``"weld <joint1>-<joint2>"``
            (``" #2"``, ... when that name repeats).
        planes: bilateral :class:`~.constraints.PlaneContact`s.
        couplings: :class:`~.constraints.JointCoupling`s (their rows come after the planes').

    Raises:
        ConstraintModelError: an unsupported constraint, a duplicate name, a tree whose joints
            are not in depth-first order.

    """

    def __init__(
        self,
        model: pin.Model,
        constraints: Iterable[AnyConstraint] = (),
        planes: Sequence[PlaneContact] = (),
        couplings: Sequence[JointCoupling] = (),
    ):
        """Copy the model, add the constraint frames and index the rows (see the class)."""
        self.model = pin.Model(model)
        check_depth_first(self.model)
        #: the numerical tolerances (a :class:`~.model.ConstrainedModel` sets its own)
        self.tolerances = DEFAULT_TOLERANCES
        #: the rigid constraints (converted), in row order
        self.constraints = []
        #: one :class:`~.constraints.ConstraintRows` or :class:`~.constraints.PlaneRows` each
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
            self.rows.append(SurfaceRows(p) if isinstance(p, SurfaceContact) else PlaneRows(p))
        #: ``q``, ``v`` of the last placement (read by the coupling rows)
        self._state = TreeState(self.model)
        self.couplings = list(couplings)
        for c in self.couplings:
            if c.name in seen:
                raise ConstraintModelError(f"constraint {c.name!r}: the name is used twice")
            seen.add(c.name)
            self.rows.append(CouplingRows(self.model, c, self._state))
        self.data = self.model.createData()
        #: rows of the rigid constraints (they come first)
        self.n_rigid_rows = sum(r.dim for r in self.rows[: len(self.constraints)])
        self.n_rows = sum(r.dim for r in self.rows)
        #: constraint name -> its slice of the stacked rows (and forces)
        self.slices, start = {}, 0
        for r in self.rows:
            self.slices[r.name] = slice(start, start + r.dim)
            start += r.dim
        self.names = tuple(self.slices)
        self._row_slices = [(r, self.slices[r.name]) for r in self.rows]
        # the drift of a 6-D or LOCAL 3-D constraint reads ``data.oMf``; the others do not
        self._drift_reads_frames = any(
            isinstance(r, ConstraintRows) and (r.dim == 6 or r.reference_frame == pin.LOCAL)
            for r in self.rows
        )
        self._zero = np.zeros(self.model.nv)
        # All rigid rows in one ``getConstraintsJacobian`` call. The Python references to the
        # vector's elements are taken once: indexing a StdVec costs ~1 us.
        self._stacked = None
        rigid = self.rows[: len(self.constraints)]
        if rigid and all(r.reference_frame != pin.WORLD for r in rigid):
            self._stacked = stacked_constraints(self.constraints)
        self._points = self._point_rows()
        # only LOCAL rigid constraints: their drifts in bulk (``_drifts``), no per-row Python
        local = bool(self.rows) and all(
            isinstance(r, ConstraintRows) and r.reference_frame == pin.LOCAL for r in self.rows
        )
        self._welds = (
            LocalDrifts(
                self.model, [tuple(r.frames) for r in self.rows], [r.dim for r in self.rows]
            )
            if local
            else None
        )
        self._point_stacks = {}  # force frames -> the stacked constraints of the point batch

    def _point_rows(self) -> PointRows | None:
        """The rows as :class:`~.points.PointRows` when every row is a point row, else ``None``."""
        rigid, planes = self.rows[: len(self.constraints)], self.rows[len(self.constraints) :]
        if self.couplings:
            return None
        if not self.rows or any(r.dim != 3 or r.reference_frame == pin.LOCAL for r in rigid):
            return None
        quadric = [isinstance(r, SurfaceRows) for r in planes]
        return PointRows(
            self.model,
            [tuple(r.frames) for r in rigid],
            [
                (r.plane.frame_id, (0.0, 0.0, 1.0), 0.0)
                if q
                else (r.plane.frame_id, r.normal, r.plane.offset)
                for r, q in zip(planes, quadric)
            ],
            [r.c if q else None for r, q in zip(planes, quadric)],
        )

    def _place(self, q: np.ndarray) -> None:
        self._state.q = q
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def residual(self, q: np.ndarray) -> np.ndarray:
        """The position residual ``phi(q)`` (what :mod:`.projection` drives to zero).

        Args:
            q: ``(nq,)`` configuration.

        Returns:
            ``(n_rows,)``: ``p_1 - p_2`` (m) for a point contact, ``log6(c1Mc2)`` (m, rad) for a
            weld, ``n . p - offset`` (m) for a plane. Leaves ``data`` placed at ``q``.

        Raises:
            ArgumentError: ``q`` of the wrong shape, not finite, non-unit quaternions.

        """
        return self._residual(configurations("residual", "q", self.model, q, False))

    def _residual(self, q: np.ndarray) -> np.ndarray:
        self._state.q = q
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return self._residual_from_data()

    def _residual_from_data(self, out: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(self.n_rows) if out is None else out
        for r, s in self._row_slices:
            out[s] = r.residual(self.data)
        return out

    def jacobian(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The velocity rows ``J_c`` (``J_c v = 0`` on the constraints).

        Args:
            q: ``(nq,)`` configuration.
            out: ``(n_rows, nv)`` array to write into (else a new one).

        Returns:
            ``J_c (n_rows, nv)``, each block in its constraint's reference frame. Leaves
            ``data`` at ``q`` (joint Jacobians and frame placements).

        Raises:
            ArgumentError: ``q`` or ``out`` of the wrong shape, ``q`` not finite.

        """
        q = configurations("jacobian", "q", self.model, q, False)
        if out is not None and (
            not isinstance(out, np.ndarray) or out.shape != (self.n_rows, self.model.nv)
        ):
            raise ArgumentError(f"jacobian: out: expected a ({self.n_rows}, {self.model.nv}) array")
        return self._jacobian(q, out)

    def _jacobian(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        self._place(q)
        J = np.empty((self.n_rows, self.model.nv)) if out is None else out
        rows = self.rows
        if self._stacked is not None:
            models, datas, pairs = self._stacked
            for c, cd in pairs:
                c.calc(self.model, self.data, cd)
            J[: self.n_rigid_rows] = jacobian_rows(
                pin.getConstraintsJacobian(self.model, self.data, models, datas), self.model.nv
            )
            rows = self.rows[len(self.constraints) :]
        for r in rows:
            J[self.slices[r.name]] = r.jacobian(self.model, self.data)
        return J

    def residual_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual and its exact derivative with respect to a tangent step.

        Args:
            q: ``(nq,)`` configuration.

        Returns:
            ``phi(q) (n_rows,)`` and ``d phi(q + dq) / d dq (n_rows, nv)`` at ``dq = 0``
            (``q + dq`` by ``pin.integrate``; ``Jlog6`` for a weld).

        Raises:
            ArgumentError: ``q`` of the wrong shape, not finite, non-unit quaternions.

        """
        return self._residual_jacobian(
            configurations("residual_jacobian", "q", self.model, q, False)
        )

    def _residual_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._place(q)
        J = np.empty((self.n_rows, self.model.nv))
        for r in self.rows:
            J[self.slices[r.name]] = r.residual_jacobian(self.model, self.data)
        return self._residual_from_data(), J

    def drift(self, q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The acceleration rows' constant term, so that ``J_c a + drift = 0`` on the constraints.

        Args:
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.
            out: ``(n_rows,)`` array to write into (else a new one).

        Returns:
            ``drift = J_c_dot v (n_rows,)`` (m/s^2, rad/s^2), in the rows' frames.

        Raises:
            ArgumentError: ``q`` or ``v`` of the wrong shape or not finite.

        """
        q = configurations("drift", "q", self.model, q, False)
        v = numbers("drift", "v", v, (self.model.nv,))
        if out is not None and (not isinstance(out, np.ndarray) or out.shape != (self.n_rows,)):
            raise ArgumentError(f"drift: out: expected a ({self.n_rows},) array")
        return self._drift(q, v, out)

    def _drift(self, q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        self._state.q, self._state.v = q, v
        pin.forwardKinematics(self.model, self.data, q, v, self._zero)
        if self._drift_reads_frames:
            pin.updateFramePlacements(self.model, self.data)
        out = np.empty(self.n_rows) if out is None else out
        for r, s in self._row_slices:
            out[s] = r.drift(self.model, self.data)
        return out

    def _drifts(
        self, Q: np.ndarray, V: np.ndarray, J: np.ndarray | None = None, P: np.ndarray | None = None
    ) -> np.ndarray:
        """``(N, n_rows)`` drifts of ``N`` states, in bulk where the rows allow.

        LOCAL rigid rows and point rows from one Jacobian rate per sample (:mod:`.points`),
        other rows row by row. Point rows take the world Jacobians ``J (N, 6, nv)`` and the
        rows' frame positions ``P`` already read at ``Q`` (``batch.PointStates``) when given:
        then no Pinocchio call at all.
        """
        D = np.empty((Q.shape[0], self.n_rows))
        bulk = self._welds.points if self._welds is not None else None
        if bulk is None and self._points is not None:
            bulk = self._points.frames
        if bulk is None:
            for n in range(Q.shape[0]):
                self._drift(Q[n], V[n], out=D[n])
            return D
        N, nv = Q.shape[0], self.model.nv
        if J is not None and P is not None and self._welds is None:
            # no Pinocchio pass: dJ v by Pinocchio's formula on the Jacobians read at Q
            return self._points.drifts(P, *bulk.point_motions(J, None, V, P))
        J, dJ = np.empty((N, 6, nv)), np.empty((N, 6, nv))
        H = bulk.empty_placements(N)
        for n in range(N):
            pin.computeJointJacobiansTimeVariation(self.model, self.data, Q[n], V[n])
            J[n], dJ[n] = self.data.J, self.data.dJ
            bulk.read_placements(self.data, H[n])
        if self._welds is not None:
            return self._welds.drifts(J, dJ, V, H)
        P = bulk.positions(H)
        return self._points.drifts(P, *bulk.point_motions(J, dJ, V, P))

    def jacobian_and_drift(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`jacobian` and :meth:`drift` at one state.

        Args:
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.

        Returns:
            ``J_c (n_rows, nv)`` and ``J_c_dot v (n_rows,)``.

        Raises:
            ArgumentError: ``q`` or ``v`` of the wrong shape or not finite.

        """
        return self.jacobian(q), self.drift(q, v)

    def split(self, lam: np.ndarray) -> dict[str, np.ndarray]:
        """Stacked values (forces, residuals) by constraint name.

        Args:
            lam: ``(n_rows,)`` stacked values.

        Returns:
            ``{name: (dim,) copy}`` in row order.

        """
        return {name: lam[s].copy() for name, s in self.slices.items()}

    def worst_constraint(self, values: np.ndarray) -> tuple[str, float]:
        """The constraint with the largest ``|values|`` in its rows (for error messages).

        Args:
            values: ``(n_rows,)`` stacked values (residuals).

        Returns:
            The constraint's name (the last of equal ones) and that max abs value.

        """
        best = ("", 0.0)
        for name, s in self.slices.items():
            x = float(np.max(np.abs(values[s]), initial=0.0))
            if x >= best[1]:
                best = (name, x)
        return best

    def rank(self, q: np.ndarray) -> int:
        """Independent constraint rows at ``q`` (singular values above ``rank_rtol * s_max``).

        Args:
            q: ``(nq,)`` configuration.

        Returns:
            The numerical rank of ``J_c(q)``.

        Raises:
            ArgumentError: ``q`` of the wrong shape, not finite, non-unit quaternions.

        """
        J = self.jacobian(q)
        return svd_rank(J, self.tolerances.rank_rtol)[3] if self.n_rows else 0


def check_depth_first(model: pin.Model) -> None:
    """Refuse a tree whose joints are not numbered depth-first.

    Pinocchio's parsers number joints depth-first and its algorithms (``crba``'s subtree
    blocks) rely on it: a hand-built tree that adds the joints of two branches in turn gets a
    mass matrix that is not ``rnea``'s, with no error.

    Args:
        model: the tree.

    Raises:
        ConstraintModelError: the first joint whose subtree is not a contiguous range of ids.

    """
    for j in range(1, model.njoints):
        subtree = list(model.subtrees[j])
        if subtree != list(range(j, j + len(subtree))):
            raise ConstraintModelError(
                f"joint {model.names[j]!r}: the tree's joints are not numbered depth-first (its "
                "subtree is not contiguous); add each branch's joints before the next branch"
            )


def stacked_constraints(constraints: Iterable[pin.RigidConstraintModel]) -> tuple:
    """Constraints ready for one ``pin.getConstraintsJacobian`` call.

    Args:
        constraints: ``RigidConstraintModel``s (not in ``WORLD``).

    Returns:
        ``(models, datas, pairs)``: the two Pinocchio vectors and the ``(model, data)`` pairs to
        ``calc`` before the call (references taken once: indexing a StdVec costs ~1 us).

    """
    models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    for c in constraints:
        models.append(c)
        datas.append(c.createData())
    pairs = [(models[i], datas[i]) for i in range(len(models))]
    return models, datas, pairs
