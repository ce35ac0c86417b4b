"""Positions and classical accelerations of many frame origins from a few Pinocchio reads.

Reading one placement or one frame acceleration through the bindings costs about as much as a
``pin.rnea`` on a small tree, so a model whose rows are all point contacts (3-D contacts in
``LOCAL_WORLD_ALIGNED`` or ``WORLD``) and plane contacts reads, per sample, only the placements
of the distinct parent joints and the world Jacobian ``J`` (and its time variation ``dJ``,
``pin.computeJointJacobiansTimeVariation``, where the drift is not taken from ``J``); the rest is
compiled arithmetic over all samples (``rapm_pin.kernels.points``).

With ``J_j`` the columns of ``J`` on the support of joint ``j``, ``(v_j; w_j) = J_j v`` is the
spatial velocity of the joint (world axes, at the world origin) and ``(a_j; alpha_j) = dJ_j v``
its spatial acceleration at ``a = 0``. A point ``p`` of that body moves with ``p_dot = v_j + w_j
x p`` and has the classical acceleration

    p_ddot = a_j + alpha_j x p + w_j x p_dot    (+ J_point a, zero here).

:class:`PointRows` turns such vectors into constraint rows: ``x_1 - x_2`` for a contact, ``n . x
- offset`` for a plane, ``z - f(x, y)`` for a quadric surface (its normal at the point).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..kernels import points as point_kernels
from ..spatial import cross


class FramePoints:
    """The origins of ``frame_ids``, grouped by parent joint.

    Args:
        model: the model carrying the frames.
        frame_ids: the frames whose origins are needed.

    """

    def __init__(self, model: pin.Model, frame_ids: Iterable[int]):
        """Index the parent joints, their support columns and the frames' local origins."""
        self.frame_ids = list(frame_ids)
        parents = [model.frames[f].parentJoint for f in self.frame_ids]
        self.joints = sorted(set(parents))
        slot = {j: k for k, j in enumerate(self.joints)}
        #: for each frame: index into ``joints``
        self.joint_of = np.array([slot[j] for j in parents], dtype=int)
        #: ``(n_frames, 3)`` frame origins in their joint's axes
        self.local = np.array([model.frames[f].placement.translation for f in self.frame_ids])
        #: ``(n_joints, nv)`` 1 on the velocity columns of the joint's support (root to joint)
        self.support = np.zeros((len(self.joints), model.nv))
        for k, j in enumerate(self.joints):
            self.support[k] = _support_columns(model, j)
        #: for each joint: its support's velocity columns, and its frames (indices)
        self.columns = [np.flatnonzero(row) for row in self.support]
        self.frames_on = [np.flatnonzero(self.joint_of == k) for k in range(len(self.joints))]
        #: ``(nv, nv)`` row ``i``: the support columns of the joint of velocity column ``i``
        self.column_support = np.zeros((model.nv, model.nv))
        for j in range(1, model.njoints):
            joint = model.joints[j]
            self.column_support[joint.idx_v : joint.idx_v + joint.nv] = _support_columns(model, j)
        # the supports as the kernels take them (kernels.points: start and index lists)
        self.support_start, self.support_index = _compressed(self.support)
        self.column_start, self.column_index = _compressed(self.column_support)
        #: the placements read per sample: the joints ``first_joint ...`` (one block of
        #: ``data.oMi``, ``n_placements`` rows of 12: ``kernels.points``' layout)
        self.first_joint = self.joints[0]
        self.n_placements = self.joints[-1] - self.first_joint + 1
        #: for each frame: its parent joint's row among the placements
        self.placement_of = np.array([j - self.first_joint for j in parents], dtype=np.intp)
        self.joint_of = self.joint_of.astype(np.intp)
        self.local = np.ascontiguousarray(self.local, dtype=float).reshape(-1, 3)
        self._block = None  # (data, its placements' block): see placement_block

    def placement_block(self, data: pin.Data) -> np.ndarray | None:
        """The parent joints' placements in ``data``'s own memory, ``(n_placements, 12)``.

        The bindings' ``SE3`` of ``data.oMi`` are references into a contiguous ``std::vector``
        whose elements are the rotation (column-major) then the translation: one read-only
        view over the block follows every evaluation, so a sample's placements are one copy
        (reading each ``.homogeneous`` cost ~0.3 us a joint). ``None`` when the addresses do
        not show that layout (then :meth:`read_placements` reads joint by joint).

        Args:
            data: the data the view follows (kept alive with it).

        Returns:
            The view, or ``None``.

        """
        # the view is kept while it still starts where data's first placement is (a copied
        # model's data, or a copied view, does not)
        start = _address(data.oMi[self.first_joint].rotation)
        if self._block is not None and self._block[0] is data and self._block[2] == start:
            return self._block[1]
        oMi = data.oMi.tolist()  # references into data (not copies)
        view = _placement_view(oMi[self.first_joint : self.first_joint + self.n_placements])
        self._block = (data, view, None if view is None else _address(view))
        return view

    def __getstate__(self) -> dict:
        """A copy or a pickle holds no view of this data's memory (made again when read)."""
        return {**self.__dict__, "_block": None}

    def read_placements(self, data: pin.Data, out: np.ndarray) -> None:
        """Read the placements of the parent joints.

        Args:
            data: after ``forwardKinematics`` (or ``computeJointJacobians``) at ``q``.
            out: ``(n_placements, 12)`` filled with ``oMi`` of the joints ``first_joint, ...``
                (``kernels.points``' layout: the rotation column by column, the translation).

        """
        known = self._block is not None and self._block[0] is data  # checked per batch, not here
        block = self._block[1] if known else self.placement_block(data)
        if block is not None:
            out[:] = block
            return
        oMi = data.oMi.tolist()  # one conversion; indexing the StdVec costs ~1 us a read
        for k in range(self.n_placements):
            H = oMi[self.first_joint + k].homogeneous
            out[k, :9] = H[:3, :3].T.ravel()
            out[k, 9:] = H[:3, 3]

    def empty_placements(self, n_samples: int) -> np.ndarray:
        """``(n_samples, n_placements, 12)`` to be filled by :meth:`read_placements`.

        Args:
            n_samples: samples.

        Returns:
            An uninitialised array.

        """
        return np.empty((n_samples, self.n_placements, 12))

    def positions(self, O: np.ndarray) -> np.ndarray:
        """World positions of the frame origins, ``p = R l + t`` (``kernels.points``).

        Args:
            O: ``(N, n_placements, 12)`` parent placements (:meth:`read_placements`).

        Returns:
            ``(N, n_frames, 3)`` positions (m).

        """
        O = np.ascontiguousarray(O, dtype=float)
        P = np.empty((O.shape[0], len(self.frame_ids), 3))
        point_kernels.frame_positions(O, self.placement_of, self.local, P)
        return P

    def rotations(self, O: np.ndarray) -> np.ndarray:
        """The parent joints' rotations of the frames, ``(N, n_frames, 3, 3)``.

        Args:
            O: ``(N, n_placements, 12)`` parent placements (:meth:`read_placements`).

        Returns:
            World axes of each frame's parent joint.

        """
        R = np.take(O[..., :9], self.placement_of, axis=1).reshape(O.shape[0], -1, 3, 3)
        return np.swapaxes(R, -1, -2)  # stored column by column

    def classical_accelerations(
        self, J: np.ndarray, dJ: np.ndarray | None, v: np.ndarray, P: np.ndarray
    ) -> np.ndarray:
        """``p_ddot (N, n_frames, 3)`` at ``a = 0`` (module equation).

        Args:
            J: ``(N, 6, nv)`` world Jacobian ``data.J``.
            dJ: ``(N, 6, nv)`` its time variation ``data.dJ``, or ``None``: then ``dJ v`` of
                each joint by Pinocchio's own formula, in bulk (:meth:`joint_motions`).
            v: ``(N, nv)`` velocities.
            P: ``(N, n_frames, 3)`` positions.

        Returns:
            ``(N, n_frames, 3)`` classical accelerations in world axes (m/s^2).

        """
        return self.point_motions(J, dJ, v, P)[1]

    def point_motions(
        self, J: np.ndarray, dJ: np.ndarray | None, v: np.ndarray, P: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``p_dot`` and ``p_ddot`` (at ``a = 0``) of the frame origins, ``(N, n_frames, 3)`` each.

        Args:
            J: ``(N, 6, nv)`` world Jacobian ``data.J``.
            dJ: ``(N, 6, nv)`` its time variation, or ``None`` (:meth:`joint_motions`).
            v: ``(N, nv)`` velocities.
            P: ``(N, n_frames, 3)`` positions.

        Returns:
            Velocities (m/s) and classical accelerations (m/s^2) in world axes.

        """
        twist, acc = self.joint_motions(J, v) if dJ is None else self.joint_rates(J, dJ, v)
        return self.frame_motions(twist, acc, P)

    def frame_motions(
        self, twist: np.ndarray, acc: np.ndarray, P: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``p_dot`` and ``p_ddot`` (at ``a = 0``) from the parent joints' motions (module eq.).

        Args:
            twist: ``(N, n_joints, 6)`` the joints' twists (:meth:`joint_motions`).
            acc: ``(N, n_joints, 6)`` their accelerations at ``a = 0``.
            P: ``(N, n_frames, 3)`` positions.

        Returns:
            ``(N, n_frames, 3)`` velocities (m/s) and classical accelerations (m/s^2).

        """
        P = np.ascontiguousarray(P, dtype=float)
        P_dot, P_ddot = np.empty(P.shape), np.empty(P.shape)
        point_kernels.point_motions(twist, acc, self.joint_of, P, P_dot, P_ddot)
        return P_dot, P_ddot

    def joint_rates(
        self, J: np.ndarray, dJ: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Twists ``J_j v`` and accelerations ``dJ_j v`` of the parent joints (``data.dJ``).

        Args:
            J: ``(N, 6, nv)`` world Jacobians ``data.J``.
            dJ: ``(N, 6, nv)`` their time variations ``data.dJ``.
            v: ``(N, nv)`` velocities.

        Returns:
            ``(N, n_joints, 6)`` twists and accelerations at ``a = 0`` (world axes, origin).

        """
        J, dJ, v = (np.ascontiguousarray(x, dtype=float) for x in (J, dJ, v))
        twist, acc = (np.empty((v.shape[0], len(self.joints), 6)) for _ in range(2))
        point_kernels.joint_motions_from_rates(
            J, dJ, v, self.support_start, self.support_index, twist, acc
        )
        return twist, acc

    def weighted_jacobians(
        self,
        J: np.ndarray,
        P: np.ndarray,
        frames: np.ndarray,
        weights: np.ndarray,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Rows ``w . J_p`` of frame origins' linear Jacobians (world axes), all in one product.

        ``p_dot = v_j + w_j x p`` with ``(v_j; w_j) = J_j v`` (module docstring), so ``w . p_dot
        = (w; p x w) . J_j v``: each row is one ``(1, 6) @ (6, nv)`` product with the world
        Jacobian ``data.J``, kept on the support of the frame's parent joint (the other columns
        are zero in ``J_j``): what Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian holds,
        row by row.

        Args:
            J: ``(N, 6, nv)`` world Jacobians ``data.J``.
            P: ``(N, n_frames, 3)`` the frames' positions (:meth:`positions`).
            frames: ``(r,)`` the frame (index into ``frame_ids``) of each row.
            weights: ``(r, 3)`` or ``(N, r, 3)`` the vector ``w`` of each row.
            out: ``(N, r, nv)`` array to write into (else a new one).

        Returns:
            ``(N, r, nv)`` rows.

        """
        J, P = (np.ascontiguousarray(x, dtype=float) for x in (J, P))
        frames = np.asarray(frames, dtype=np.intp)
        weights = np.asarray(weights, dtype=float)
        weights = np.ascontiguousarray(weights[None] if weights.ndim == 2 else weights)
        out = np.empty((J.shape[0], frames.size, J.shape[2])) if out is None else out
        self.point_rows(J, P, frames, np.full(frames.size, -1, np.intp), weights, out)
        return out

    def point_rows(
        self,
        J: np.ndarray,
        P: np.ndarray,
        first: np.ndarray,
        second: np.ndarray,
        weights: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """Rows ``w . (J_p1 - J_p2)`` (:meth:`weighted_jacobians`), by ``kernels.points``.

        Args:
            J: ``(N, 6, nv)`` world Jacobians (C-contiguous).
            P: ``(N, n_frames, 3)`` the frames' positions (C-contiguous).
            first: ``(r,)`` each row's frame (``np.intp``).
            second: ``(r,)`` the frame whose rows are subtracted, or ``-1``.
            weights: ``(1, r, 3)`` or ``(N, r, 3)`` the rows' vectors ``w``.
            out: ``(N, r, nv)`` C-contiguous, written.

        """
        point_kernels.point_rows(
            J,
            P,
            first,
            second,
            weights,
            self.joint_of,
            self.support_start,
            self.support_index,
            out,
        )

    def joint_motions(self, J: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Twists and accelerations at ``a = 0`` of the parent joints, from ``J`` alone.

        Pinocchio's ``computeJointJacobiansTimeVariation`` sets each column of ``dJ`` to
        ``o_v_i x J_i`` (spatial motion cross product, ``o_v_i`` the velocity of the column's
        joint in world axes at the world origin); the same formula on all samples at once:
        with ``c_k = J_k v_k``, ``o_v_i = sum_{k in support(i)} c_k`` and ``dJ_j v = sum_{i in
        support(j)} o_v_i x c_i``.

        Args:
            J: ``(N, 6, nv)`` world Jacobians ``data.J``.
            v: ``(N, nv)`` velocities.

        Returns:
            ``(N, n_joints, 6)`` twists ``(v_j; w_j)`` and accelerations ``(a_j; alpha_j) = dJ_j
            v`` (world axes, at the world origin).

        """
        J, v = (np.ascontiguousarray(x, dtype=float) for x in (J, v))
        twist, acc = (np.empty((v.shape[0], len(self.joints), 6)) for _ in range(2))
        point_kernels.joint_motions(
            J,
            v,
            self.column_start,
            self.column_index,
            self.support_start,
            self.support_index,
            np.empty((2, 6, v.shape[1])),
            twist,
            acc,
        )
        return twist, acc


def _compressed(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nonzero columns of each row of ``mask``: ``(start (rows + 1,), index)``."""
    start = np.zeros(mask.shape[0] + 1, dtype=np.intp)
    start[1:] = np.cumsum(np.count_nonzero(mask, axis=1))
    return start, np.flatnonzero(np.ravel(mask)) % mask.shape[1]


def _address(a: np.ndarray) -> int:
    """The address of an array's first element."""
    return a.__array_interface__["data"][0]


def _placement_view(placed: list) -> np.ndarray | None:
    """One read-only ``(n, 12)`` view over consecutive ``SE3`` references, if laid out so.

    Each ``SE3`` must hold its rotation column-major with the translation right after it, and
    the next one must follow without a gap (the elements of one ``std::vector``), as the
    addresses the bindings give show; else ``None``.
    """
    address = _address
    rotations = [p.rotation for p in placed]
    first, item = address(rotations[0]), rotations[0].itemsize
    for k, p in enumerate(placed):
        R, t = rotations[k], p.translation
        if (
            R.dtype != np.float64
            or t.dtype != np.float64
            or R.strides != (item, 3 * item)
            or t.strides != (item,)
            or address(R) != first + 12 * item * k
            or address(t) != address(R) + 9 * item
        ):
            return None
    return np.lib.stride_tricks.as_strided(
        rotations[0], shape=(len(placed), 12), strides=(12 * item, item), writeable=False
    )


def _support_columns(model: pin.Model, joint_id: int) -> np.ndarray:
    """``(nv,)``: 1 on the velocity columns of the joints from the root to ``joint_id``."""
    out = np.zeros(model.nv)
    for i in model.supports[joint_id]:
        if i:
            joint = model.joints[i]
            out[joint.idx_v : joint.idx_v + joint.nv] = 1.0
    return out


class PointRows:
    """Constraint rows that depend on frame origins only: 3-D point contacts, planes, quadrics.

    A quadric row (:class:`.constraints.SurfaceRows`, ``z = f(x, y)``) is ``z - f(x, y)`` in
    position, ``n . J_p`` in velocity (``n = g / |g|``, ``g = (-f_x, -f_y, 1)`` at the point) and
    ``(g . p_ddot - v_xy^T H_f v_xy) / |g|`` in drift, as the row's per-sample methods.

    Args:
        model: the model carrying the frames.
        contacts: ``(frame 1, frame 2)`` of each 3-D contact (rows ``x_1 - x_2``, world axes).
        planes: ``(frame, normal (3,), offset)`` of each plane contact (row ``n . x - offset``).
        quadrics: per entry of ``planes``: ``None`` (a plane) or the six coefficients of the
            quadric ``f`` the point is kept on (its ``normal`` and ``offset`` unused); empty:
            only planes.

    """

    def __init__(
        self,
        model: pin.Model,
        contacts: Iterable[tuple[int, int]],
        planes: Iterable[tuple[int, ArrayLike, float]],
        quadrics: Iterable[ArrayLike | None] = (),
    ):
        """Index the frames: contact pairs first, then the plane points."""
        contacts, planes = list(contacts), list(planes)
        quadrics = list(quadrics) or [None] * len(planes)
        #: indices (among the planes) of the quadric rows, and their ``(n_q, 6)`` coefficients
        self.quadric_rows = np.array([k for k, c in enumerate(quadrics) if c is not None], int)
        self.quadrics = np.array([np.asarray(c, float) for c in quadrics if c is not None])
        self.quadrics = self.quadrics.reshape(-1, 6)
        frames = [f for pair in contacts for f in pair] + [frame for frame, _, _ in planes]
        #: the frame origins read per sample
        self.frames = FramePoints(model, frames)
        n = len(contacts)
        self._first = np.arange(0, 2 * n, 2, dtype=np.intp)
        self._second = np.arange(1, 2 * n, 2, dtype=np.intp)
        self._plane_points = np.arange(2 * n, len(frames), dtype=np.intp)
        #: ``(n_planes, 3)`` plane normals
        self.normals = np.array([np.asarray(normal, float) for _, normal, _ in planes])
        self.normals = np.ascontiguousarray(self.normals.reshape(-1, 3))
        #: ``(n_planes,)`` plane offsets (m)
        self.offsets = np.array([float(offset) for _, _, offset in planes])
        # the rows of :meth:`jacobians` as ``kernels.points.point_rows`` takes them: each row's
        # frame, the contacts' second frame (-1: none) and the row's vector ``(1, rows, 3)``
        self._row_first = np.concatenate([np.repeat(self._first, 3), self._plane_points])
        self._row_first = self._row_first.astype(np.intp)
        self._row_second = np.full(self._row_first.size, -1, np.intp)
        self._row_second[: 3 * n] = np.repeat(self._second, 3)
        self._row_weights = np.concatenate([np.tile(np.eye(3), (n, 1)), self.normals])[None]

    def values(self, X: np.ndarray, offsets: np.ndarray | float = 0.0) -> np.ndarray:
        """Row values from frame vectors (positions: the residual; accelerations: the drift).

        Args:
            X: ``(N, n_frames, 3)`` positions or classical accelerations of the frames (any
                frames after the rows' ones are not read).
            offsets: subtracted from the plane rows: ``self.offsets`` for positions, 0 for
                accelerations (the drift of a fixed plane).

        Returns:
            ``(N, n_rows)``: the contacts' ``x_1 - x_2`` (3 rows each), then ``n . x - offset``.

        """
        X = np.ascontiguousarray(X, dtype=float)
        offsets = np.array(np.broadcast_to(offsets, self.offsets.shape), dtype=float)
        out = np.empty((X.shape[0], 3 * self._first.size + self._plane_points.size))
        point_kernels.point_row_values(
            X, self._first, self._second, self._plane_points, self.normals, offsets, out
        )
        return out

    def _quadric_terms(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The quadric rows' points ``(N, n_q, 3)``, ``g (N, n_q, 3)`` and ``|g| (N, n_q)``."""
        p = np.take(P, self._plane_points[self.quadric_rows], axis=1)
        c = self.quadrics
        x, y = p[..., 0], p[..., 1]
        g = np.empty(p.shape)
        g[..., 0] = -(c[:, 1] + 2 * c[:, 3] * x + c[:, 4] * y)  # surfaces.gradient
        g[..., 1] = -(c[:, 2] + c[:, 4] * x + 2 * c[:, 5] * y)
        g[..., 2] = 1.0
        return p, g, np.sqrt(np.einsum("nqk,nqk->nq", g, g))

    def residuals(self, P: np.ndarray) -> np.ndarray:
        """Position residuals: :meth:`values` with the plane offsets, a quadric's ``z - f(x, y)``.

        Args:
            P: ``(N, n_frames, 3)`` the frames' positions (:meth:`FramePoints.positions`).

        Returns:
            ``(N, n_rows)`` residuals (m).

        """
        R = self.values(P, self.offsets)
        if self.quadric_rows.size:
            p = np.take(P, self._plane_points[self.quadric_rows], axis=1)
            c, x, y = self.quadrics, p[..., 0], p[..., 1]
            f = c[:, 0] + c[:, 1] * x + c[:, 2] * y + c[:, 3] * x * x + c[:, 4] * x * y
            f += c[:, 5] * y * y  # surfaces.height
            R[:, 3 * self._first.size + self.quadric_rows] = p[..., 2] - f
        return R

    def drifts(self, P: np.ndarray, P_dot: np.ndarray, P_ddot: np.ndarray) -> np.ndarray:
        """Drifts: :meth:`values` of the accelerations; a quadric: ``(g . a - v^T H v) / |g|``.

        Args:
            P: ``(N, n_frames, 3)`` the frames' positions.
            P_dot: ``(N, n_frames, 3)`` their velocities (:meth:`FramePoints.point_motions`).
            P_ddot: ``(N, n_frames, 3)`` their classical accelerations at ``a = 0``.

        Returns:
            ``(N, n_rows)`` drifts ``J_c_dot v`` (m/s^2; ``v`` of a quadric: ``p_dot``'s x, y).

        """
        D = self.values(P_ddot)
        if self.quadric_rows.size:
            frames = self._plane_points[self.quadric_rows]
            _, g, size = self._quadric_terms(P)
            a, v = np.take(P_ddot, frames, axis=1), np.take(P_dot, frames, axis=1)
            c, vx, vy = self.quadrics, v[..., 0], v[..., 1]
            curvature = 2 * c[:, 3] * vx * vx + 2 * c[:, 4] * vx * vy + 2 * c[:, 5] * vy * vy
            rows = 3 * self._first.size + self.quadric_rows
            D[:, rows] = (np.einsum("nqk,nqk->nq", g, a) - curvature) / size
        return D

    def jacobians(
        self, points: FramePoints, J: np.ndarray, P: np.ndarray, n_forces: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rows' Jacobians (the derivative of :meth:`values`) and the force points' ones.

        Each row ``w . (J_1 - J_2)`` (a contact's unit ``w``, a plane's ``n . J``) and the force
        points' ``J_p`` from the world Jacobians (:meth:`FramePoints.point_rows`, compiled).

        Args:
            points: the :class:`FramePoints` of :attr:`frames`' frames followed by ``n_forces``
                force points.
            J: ``(N, 6, nv)`` world Jacobians ``data.J``.
            P: ``(N, n_frames + n_forces, 3)`` the frames' positions (with quadric rows: their
                normals follow from them).
            n_forces: force points after the rows' frames.

        Returns:
            ``(N, n_rows, nv)``: the contacts' ``J_1 - J_2`` (3 rows each), then ``n . J``; and
            ``(n_forces, N, 3, nv)`` the force points' linear Jacobians (world axes).

        """
        N, nv = J.shape[0], J.shape[2]
        J, P = (np.ascontiguousarray(x, dtype=float) for x in (J, P))
        weights = self._row_weights
        if self.quadric_rows.size:  # per sample: the planes' constant normals, the quadrics' n
            _, g, size = self._quadric_terms(P)
            weights = np.repeat(weights, N, axis=0)
            weights[:, 3 * self._first.size + self.quadric_rows] = g / size[..., None]
        rows = np.empty((N, self._row_first.size, nv))
        points.point_rows(J, P, self._row_first, self._row_second, weights, rows)
        J_f = np.empty((n_forces, N, 3, nv))
        unit = np.eye(3)[None]
        for i in range(n_forces):
            frame = np.full(3, len(self.frames.frame_ids) + i, np.intp)
            points.point_rows(J, P, frame, np.full(3, -1, np.intp), unit, J_f[i])
        return rows, J_f


class LocalDrifts:
    """The drifts of ``LOCAL`` rigid constraints from the world Jacobian and its rate.

    With ``(v_j; w_j) = J_j v`` and ``(a_j; alpha_j) = dJ_j v`` the twist and the spatial
    acceleration at ``a = 0`` of joint ``j``'s body (world axes, at the world origin; zero for
    the world), a constraint between frames ``c1`` (on ``j1``) and ``c2`` has, with ``X`` the
    change from world-at-origin to ``c1``'s axes at ``c1``:

    * a weld (6 rows): ``drift = X (A_1 - A_2) - (X V_1) x (X (V_1 - V_2))``;
    * a point contact (3 rows): ``drift = R_1^T ddp - w_1,local x (R_1^T dp)`` with ``dp``,
      ``ddp`` the difference of the origins' velocities and classical accelerations
      (:meth:`FramePoints.classical_accelerations`),

    the same as :meth:`.constraints.ConstraintRows.drift` (``a_1 - X a_2 + v_1 x X v_2`` with
    the frames' local quantities), from one ``computeJointJacobiansTimeVariation`` per sample.

    Args:
        model: the model carrying the frames.
        pairs: ``(frame 1, frame 2)`` of each constraint.
        dims: ``3`` or ``6`` for each.

    """

    def __init__(self, model: pin.Model, pairs: Iterable[tuple[int, int]], dims: Iterable[int]):
        """Index the frames of the constraints (:class:`FramePoints` for their parent joints)."""
        pairs, self.dims = list(pairs), list(dims)
        self.points = FramePoints(model, [f for pair in pairs for f in pair])
        self.n = len(pairs)
        #: ``(n_frames, 3, 3)`` frame rotations in their joint's axes
        self.rotations = np.array(
            [model.frames[f].placement.rotation for f in self.points.frame_ids]
        ).reshape(-1, 3, 3)

    def drifts(self, J: np.ndarray, dJ: np.ndarray, v: np.ndarray, O: np.ndarray) -> np.ndarray:
        """``(N, n_rows)`` drifts (module formulas), in the constraints' order.

        Args:
            J: ``(N, 6, nv)`` world Jacobians ``data.J``.
            dJ: ``(N, 6, nv)`` their time variations ``data.dJ``.
            v: ``(N, nv)`` velocities.
            O: ``(N, n_placements, 12)`` parent joint placements (``FramePoints.read_placements``).

        Returns:
            The drifts (m/s^2, rad/s^2) in the axes of each constraint's first frame.

        """
        pts = self.points
        twist, acc = pts.joint_rates(J, dJ, v)
        P = pts.positions(O)  # (N, n_f, 3) frame origins
        p_dot, p_ddot = pts.frame_motions(twist, acc, P)
        twist = np.take(twist, pts.joint_of, axis=1)  # (N, n_f, 6)
        acc = np.take(acc, pts.joint_of, axis=1)
        R = pts.rotations(O) @ self.rotations  # (N, n_f, 3, 3) frame axes in the world
        first, second = slice(0, 2 * self.n, 2), slice(1, 2 * self.n, 2)
        Rt, p1 = np.swapaxes(R[:, first], -1, -2), P[:, first]

        def rotate(x: np.ndarray) -> np.ndarray:  # world axes -> c1 axes
            return (Rt @ x[..., None])[..., 0]

        def local(m: np.ndarray) -> np.ndarray:  # world-at-origin motion -> c1 axes at c1
            return np.concatenate(
                [rotate(m[..., :3] + cross(m[..., 3:], p1)), rotate(m[..., 3:])], -1
            )

        v1 = local(twist[:, first])
        nu = local(twist[:, first] - twist[:, second])
        alpha = local(acc[:, first] - acc[:, second])
        w1, u1 = v1[..., 3:], v1[..., :3]
        weld = alpha - np.concatenate(
            [cross(w1, nu[..., :3]) + cross(u1, nu[..., 3:]), cross(w1, nu[..., 3:])], axis=-1
        )
        dp = rotate(p_dot[:, first] - p_dot[:, second])
        point = rotate(p_ddot[:, first] - p_ddot[:, second]) - cross(w1, dp)
        return np.concatenate(
            [weld[:, k] if d == 6 else point[:, k] for k, d in enumerate(self.dims)], axis=1
        )
