"""Positions and classical accelerations of many frame origins from a few Pinocchio reads.

Reading one placement or one frame acceleration through the bindings costs about as much as a
``pin.rnea`` on a small tree, so a model whose rows are all point contacts (3-D contacts in
``LOCAL_WORLD_ALIGNED`` or ``WORLD``) and plane contacts reads, per sample, only the placements
of the distinct parent joints and the world Jacobian ``J`` and its time variation ``dJ``
(``pin.computeJointJacobiansTimeVariation``); the rest is array arithmetic over all samples.

With ``J_j`` the columns of ``J`` on the support of joint ``j``, ``(v_j; w_j) = J_j v`` is the
spatial velocity of the joint (world axes, at the world origin) and ``(a_j; alpha_j) = dJ_j v``
its spatial acceleration at ``a = 0``. A point ``p`` of that body moves with ``p_dot = v_j + w_j
x p`` and has the classical acceleration

    p_ddot = a_j + alpha_j x p + w_j x p_dot    (+ J_point a, zero here).

:class:`PointRows` turns such vectors into constraint rows: ``x_1 - x_2`` for a contact, ``n . x
- offset`` for a plane.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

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
            for i in model.supports[j]:
                if i:
                    joint = model.joints[i]
                    self.support[k, joint.idx_v : joint.idx_v + joint.nv] = 1.0

    def read_placements(self, data: pin.Data, out: np.ndarray) -> None:
        """Read the placements of the parent joints.

        Args:
            data: after ``forwardKinematics`` (or ``computeJointJacobians``) at ``q``.
            out: ``(n_joints, 4, 4)`` filled with the homogeneous ``oMi``.

        """
        oMi = data.oMi.tolist()  # one conversion; indexing the StdVec costs ~1 us a read
        for k, j in enumerate(self.joints):
            out[k] = oMi[j].homogeneous

    def positions(self, H: np.ndarray) -> np.ndarray:
        """World positions of the frame origins.

        Args:
            H: ``(N, n_joints, 4, 4)`` parent placements (:meth:`read_placements`).

        Returns:
            ``(N, n_frames, 3)`` positions (m).

        """
        Hf = np.take(H, self.joint_of, axis=1)  # np.take: ~3x faster than fancy indexing
        return (Hf[..., :3, :3] @ self.local[..., None])[..., 0] + Hf[..., :3, 3]

    def classical_accelerations(
        self, J: np.ndarray, dJ: np.ndarray, v: np.ndarray, P: np.ndarray
    ) -> np.ndarray:
        """``p_ddot (N, n_frames, 3)`` at ``a = 0`` (module equation).

        Args:
            J: ``(N, 6, nv)`` world Jacobian ``data.J``.
            dJ: ``(N, 6, nv)`` its time variation ``data.dJ``.
            v: ``(N, nv)`` velocities.
            P: ``(N, n_frames, 3)`` positions.

        Returns:
            ``(N, n_frames, 3)`` classical accelerations in world axes (m/s^2).

        """
        masked_v = v[:, :, None] * self.support.T  # (N, nv, n_joints)
        twist = np.take(np.swapaxes(J @ masked_v, 1, 2), self.joint_of, axis=1)  # (N, n_f, 6)
        acc = np.take(np.swapaxes(dJ @ masked_v, 1, 2), self.joint_of, axis=1)
        w = twist[..., 3:]
        p_dot = twist[..., :3] + cross(w, P)
        return acc[..., :3] + cross(acc[..., 3:], P) + cross(w, p_dot)


class PointRows:
    """Constraint rows that depend on frame origins only: 3-D point contacts and planes.

    Args:
        model: the model carrying the frames.
        contacts: ``(frame 1, frame 2)`` of each 3-D contact (rows ``x_1 - x_2``, world axes).
        planes: ``(frame, normal (3,), offset)`` of each plane contact (row ``n . x - offset``).

    """

    def __init__(
        self,
        model: pin.Model,
        contacts: Iterable[tuple[int, int]],
        planes: Iterable[tuple[int, ArrayLike, float]],
    ):
        """Index the frames: contact pairs first, then the plane points."""
        contacts, planes = list(contacts), list(planes)
        frames = [f for pair in contacts for f in pair] + [frame for frame, _, _ in planes]
        #: the frame origins read per sample
        self.frames = FramePoints(model, frames)
        n = len(contacts)
        self._first, self._second = np.arange(0, 2 * n, 2), np.arange(1, 2 * n, 2)
        self._plane_points = np.arange(2 * n, len(frames))
        #: ``(n_planes, 3)`` plane normals
        self.normals = np.array([np.asarray(normal, float) for _, normal, _ in planes])
        self.normals = self.normals.reshape(-1, 3)
        #: ``(n_planes,)`` plane offsets (m)
        self.offsets = np.array([float(offset) for _, _, offset in planes])

    def values(self, X: np.ndarray, offsets: np.ndarray | float = 0.0) -> np.ndarray:
        """Row values from frame vectors (positions: the residual; accelerations: the drift).

        Args:
            X: ``(N, n_frames, 3)`` positions or classical accelerations of the frames.
            offsets: subtracted from the plane rows: ``self.offsets`` for positions, 0 for
                accelerations (the drift of a fixed plane).

        Returns:
            ``(N, n_rows)``: the contacts' ``x_1 - x_2`` (3 rows each), then ``n . x - offset``.

        """
        contact = np.take(X, self._first, axis=1) - np.take(X, self._second, axis=1)
        plane = np.einsum("npk,pk->np", np.take(X, self._plane_points, axis=1), self.normals)
        return np.concatenate([contact.reshape(X.shape[0], -1), plane - offsets], axis=1)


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

    def drifts(self, J: np.ndarray, dJ: np.ndarray, v: np.ndarray, H: np.ndarray) -> np.ndarray:
        """``(N, n_rows)`` drifts (module formulas), in the constraints' order.

        Args:
            J: ``(N, 6, nv)`` world Jacobians ``data.J``.
            dJ: ``(N, 6, nv)`` their time variations ``data.dJ``.
            v: ``(N, nv)`` velocities.
            H: ``(N, n_joints, 4, 4)`` parent joint placements (``FramePoints.read_placements``).

        Returns:
            The drifts (m/s^2, rad/s^2) in the axes of each constraint's first frame.

        """
        pts = self.points
        masked_v = v[:, :, None] * pts.support.T  # (N, nv, n_joints)
        twist = np.take(np.swapaxes(J @ masked_v, 1, 2), pts.joint_of, axis=1)  # (N, n_f, 6)
        acc = np.take(np.swapaxes(dJ @ masked_v, 1, 2), pts.joint_of, axis=1)
        P = pts.positions(H)  # (N, n_f, 3) frame origins
        Hf = np.take(H, pts.joint_of, axis=1)
        R = Hf[..., :3, :3] @ self.rotations  # (N, n_f, 3, 3) frame axes in the world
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
        w = twist[..., 3:]
        p_dot = twist[..., :3] + cross(w, P)
        p_ddot = acc[..., :3] + cross(acc[..., 3:], P) + cross(w, p_dot)
        dp = rotate(p_dot[:, first] - p_dot[:, second])
        point = rotate(p_ddot[:, first] - p_ddot[:, second]) - cross(w1, dp)
        return np.concatenate(
            [weld[:, k] if d == 6 else point[:, k] for k, d in enumerate(self.dims)], axis=1
        )
