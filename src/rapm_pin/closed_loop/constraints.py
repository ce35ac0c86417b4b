"""Rows of the closing constraints: residual, Jacobian and drift of each constraint.

Three kinds of constraint close a kinematic tree, each a block of rows ``phi(q) = 0`` with
velocity rows ``J_c v = 0`` and acceleration rows ``J_c a + drift = 0`` (``drift = J_c_dot v``):

* a ``CONTACT_3D`` ``RigidConstraintModel``: the origins of the frames ``c1`` (on ``joint1``) and
  ``c2`` (on ``joint2``; joint 0 is the world) coincide; 3 rows;
* a ``CONTACT_6D`` ``RigidConstraintModel``: the frames ``c1`` and ``c2`` are welded; 6 rows
  (linear, then angular);
* a :class:`PlaneContact`: the origin of a frame stays on a fixed plane ``n . p = offset``; 1 row;
* a :class:`JointCoupling`: two scalar joints coupled by a polynomial ``q_1 = poly(q_2)``; 1 row.

The rows of a rigid constraint are those of Pinocchio's ``getConstraintJacobian`` in its
``reference_frame`` (``LOCAL``: axes of ``c1``; ``LOCAL_WORLD_ALIGNED``: world axes at the origin of
``c1``; ``WORLD`` (6-D only): the twist of ``c1`` relative to ``c2`` at the world origin; for a
3-D contact, which Pinocchio refuses in ``WORLD``, its point velocity in world axes). With
``^{c1}X_{c2}`` the action of ``c1Mc2`` and ``v_1, v_2`` the frames' body twists, the ``LOCAL``
rows are ``J_1 - ^{c1}X_{c2} J_2`` (6-D) and ``J_1,lin - c1Rc2 J_2,lin`` (3-D). The force
``lambda`` of a block is expressed in the same frame: ``J_c^T lambda`` is the generalised force
it exerts (Pinocchio's sign: ``M a + h = tau + J_c^T lambda``).

The position residual (what ``project_configuration`` drives to zero) is frame independent:
``p_1 - p_2`` in world axes (m) for a 3-D contact, ``log6(c1Mc2)`` (m, rad) for a weld, ``n . p -
offset`` (m) for a plane; :meth:`ConstraintRows.residual_jacobian` is its exact derivative with
respect to a tangent displacement ``dq`` (``q + dq`` taken with ``pin.integrate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import surfaces
from ..errors import ConstraintModelError
from ..spatial import skew

#: A constraint the layer takes: rigid, or one of Pinocchio 4's anchor constraints, which
#: ``as_rigid_constraint`` converts.
AnyConstraint = (
    pin.RigidConstraintModel | pin.PointAnchorConstraintModel | pin.FrameAnchorConstraintModel
)

CONTACT_3D = pin.ContactType.CONTACT_3D
CONTACT_6D = pin.ContactType.CONTACT_6D


@dataclass(frozen=True)
class PlaneContact:
    """Bilateral contact keeping the origin of ``frame_id`` on the plane ``normal . p = offset``.

    Its force is positive along ``normal`` (pushing the frame's body).
    """

    name: str
    frame_id: int
    normal: np.ndarray
    offset: float


@dataclass(frozen=True)
class SurfaceContact:
    """Bilateral contact keeping the origin of ``frame_id`` on ``z = f(x, y)`` (world axes).

    ``f = c0 + c1 x + c2 y + c3 x^2 + c4 x y + c5 y^2`` (a second-order surface, issue 26). Its
    force is positive along the unit normal ``(-f_x, -f_y, 1)/|.|`` at the point.
    """

    name: str
    frame_id: int
    coefficients: np.ndarray  # (6,)


def jacobian_rows(J: np.ndarray, nv: int) -> np.ndarray:
    """A Jacobian from Pinocchio as a matrix: with ``nv = 1`` Pinocchio returns a vector.

    Args:
        J: what ``getFrameJacobian`` / ``getConstraintsJacobian`` returned.
        nv: the model's velocity dimension.

    Returns:
        ``(rows, nv)`` (a view when no copy is needed).

    """
    return np.reshape(J, (-1, nv))


def as_rigid_constraint(model: pin.Model, constraint: AnyConstraint) -> pin.RigidConstraintModel:
    """A ``RigidConstraintModel`` from itself or from Pinocchio 4's newer anchor constraints.

    Args:
        model: the model the constraint refers to.
        constraint: a ``RigidConstraintModel`` (returned as is) or an anchor constraint.

    Returns:
        The rigid constraint, keeping the name.

    Raises:
        ConstraintModelError: a constraint type that has no rigid equivalent.

    """
    if isinstance(constraint, pin.RigidConstraintModel):
        return constraint
    try:
        converted = pin.convertToRigidConstraintModel(model, constraint)
    except Exception as exc:  # Boost.Python raises ArgumentError for unsupported types
        name = getattr(constraint, "name", "")
        raise ConstraintModelError(
            f"constraint {name!r}: {type(constraint).__name__} has no rigid (3-D/6-D) equivalent"
        ) from exc
    converted.name = getattr(constraint, "name", "") or converted.name
    return converted


def generated_name(model: pin.Model, c: pin.RigidConstraintModel) -> str:
    """The name of a constraint the file left unnamed.

    Args:
        model: the model (for the joint names).
        c: the constraint.

    Returns:
        ``"connect <joint1>-<joint2>"`` (3-D) or ``"weld <joint1>-<joint2>"`` (6-D).

    """
    kind = "connect" if c.type == CONTACT_3D else "weld"
    return f"{kind} {model.names[c.joint1_id]}-{model.names[c.joint2_id]}"


def frame_point_constraint(model: pin.Model, frame_id: int) -> pin.RigidConstraintModel:
    """A ``CONTACT_3D`` of the origin of ``frame_id`` with the world (``LOCAL_WORLD_ALIGNED``).

    Its rows are the frame's linear Jacobian in world axes, so that stacked with the loop
    constraints one ``getConstraintsJacobian`` call also gives the Jacobians of plane contacts
    and of the points where external forces act.

    Args:
        model: the model carrying the frame.
        frame_id: the frame whose origin is constrained.

    Returns:
        The constraint (its 3 rows: ``J_frame,lin`` in world axes).

    """
    frame = model.frames[frame_id]
    return pin.RigidConstraintModel(
        CONTACT_3D,
        model,
        frame.parentJoint,
        frame.placement,
        0,
        pin.SE3.Identity(),
        pin.LOCAL_WORLD_ALIGNED,
    )


class ConstraintRows:
    """The rows of one rigid constraint, evaluated on a model that carries its two frames.

    Args:
        model: the (copied) model; two operational frames are added to it here (with fresh
            names when the model already has frames of those names).
        constraint: a ``CONTACT_3D`` or ``CONTACT_6D`` ``RigidConstraintModel``.
        name: the constraint's name (used in every message).

    Raises:
        ConstraintModelError: unsupported type, joints out of range, or a desired placement
            other than the identity.

    """

    def __init__(self, model: pin.Model, constraint: pin.RigidConstraintModel, name: str):
        """Check the constraint and add its two frames to ``model``."""
        self.constraint = constraint
        self.name = name
        if constraint.type not in (CONTACT_3D, CONTACT_6D):
            raise ConstraintModelError(
                f"constraint {name!r}: type {constraint.type} (only CONTACT_3D and CONTACT_6D)"
            )
        if constraint.reference_frame not in (pin.LOCAL, pin.LOCAL_WORLD_ALIGNED, pin.WORLD):
            raise ConstraintModelError(f"constraint {name!r}: unknown reference frame")
        for jid in (constraint.joint1_id, constraint.joint2_id):
            if not 0 <= jid < model.njoints:
                raise ConstraintModelError(f"constraint {name!r}: no joint {jid} in the model")
        if constraint.joint1_id == constraint.joint2_id:
            raise ConstraintModelError(f"constraint {name!r}: both sides on the same joint")
        if not constraint.desired_contact_placement.isIdentity():
            raise ConstraintModelError(
                f"constraint {name!r}: a desired contact placement other than the identity"
            )
        self.constraint_data = constraint.createData()
        self.dim = 3 if constraint.type == CONTACT_3D else 6
        self.reference_frame = constraint.reference_frame
        self.frames = []
        for side, (jid, placement) in enumerate(
            (
                (constraint.joint1_id, constraint.joint1_placement),
                (constraint.joint2_id, constraint.joint2_placement),
            )
        ):
            parent = model.getFrameId(model.names[jid], pin.JOINT) if jid else 0
            # addFrame returns an existing frame of the same name and type instead of adding
            # one: a model that already carries a constraint's frames needs fresh names
            label, k = f"_{name}_c{side + 1}", 2
            while model.existFrame(label):
                label, k = f"_{name}_c{side + 1} #{k}", k + 1
            frame = pin.Frame(label, jid, parent, placement, pin.OP_FRAME)
            self.frames.append(model.addFrame(frame, False))

    # -- helpers on a data placed at q ------------------------------------------------------
    def _frame_transform(self, data: pin.Data, rows: np.ndarray, oMc1: pin.SE3) -> np.ndarray:
        """LOCAL rows (or vectors) expressed in the constraint's reference frame."""
        if self.reference_frame == pin.LOCAL:
            return rows
        R1 = oMc1.rotation
        if self.dim == 3:
            return R1 @ rows
        if self.reference_frame == pin.LOCAL_WORLD_ALIGNED:
            return np.concatenate([R1 @ rows[:3], R1 @ rows[3:]])
        return oMc1.toActionMatrix() @ rows

    def placements(self, data: pin.Data) -> tuple[pin.SE3, pin.SE3]:
        """The placements of the constraint's two frames.

        Args:
            data: after ``updateFramePlacements`` at ``q``.

        Returns:
            ``oMc1, oMc2``.

        """
        return data.oMf[self.frames[0]], data.oMf[self.frames[1]]

    def residual(self, data: pin.Data) -> np.ndarray:
        """The position residual ``phi`` of the constraint.

        Args:
            data: after ``updateFramePlacements`` at ``q``.

        Returns:
            ``(dim,)``: ``p_1 - p_2`` in world axes (m) or ``log6(c1Mc2)`` (m, rad).

        """
        if self.dim == 3:  # ``homogeneous`` is read ~3x faster than ``translation``
            f1, f2 = self.frames
            return data.oMf[f1].homogeneous[:3, 3] - data.oMf[f2].homogeneous[:3, 3]
        oMc1, oMc2 = self.placements(data)
        return pin.log6(oMc1.actInv(oMc2)).vector

    def local_jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The rows in ``LOCAL`` (module formulas), whatever the reference frame.

        Args:
            model: the model carrying the frames.
            data: after ``computeJointJacobians`` and ``updateFramePlacements`` at ``q``.

        Returns:
            ``(dim, nv)``: ``J_1,lin - c1Rc2 J_2,lin`` (3-D) or ``J_1 - ^{c1}X_{c2} J_2`` (6-D).

        """
        oMc1, oMc2 = self.placements(data)
        c1Mc2 = oMc1.actInv(oMc2)
        J1 = jacobian_rows(pin.getFrameJacobian(model, data, self.frames[0], pin.LOCAL), model.nv)
        J2 = jacobian_rows(pin.getFrameJacobian(model, data, self.frames[1], pin.LOCAL), model.nv)
        if self.dim == 3:
            return J1[:3] - c1Mc2.rotation @ J2[:3]
        return J1 - c1Mc2.toActionMatrix() @ J2

    def frame_jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The rows in the reference frame, from the two frames' Jacobians.

        Args:
            model: the model carrying the frames.
            data: after ``computeJointJacobians`` and ``updateFramePlacements`` at ``q``.

        Returns:
            ``(dim, nv)``: :meth:`local_jacobian` expressed in ``reference_frame``.

        """
        return self._frame_transform(
            data, self.local_jacobian(model, data), self.placements(data)[0]
        )

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The velocity rows ``J_c`` of the constraint (``J_c v = 0``) in the reference frame.

        Pinocchio's ``getConstraintJacobian`` (one C++ call) where it has the frame;
        :meth:`frame_jacobian`, which equals it there (tested), for ``WORLD``.

        Args:
            model: the model carrying the frames.
            data: after ``computeJointJacobians`` and ``updateFramePlacements`` at ``q``.

        Returns:
            ``(dim, nv)`` rows.

        """
        if self.reference_frame == pin.WORLD:
            return self.frame_jacobian(model, data)
        self.constraint.calc(model, data, self.constraint_data)
        J = pin.getConstraintJacobian(model, data, self.constraint, self.constraint_data)
        return jacobian_rows(J, model.nv)

    def residual_jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The exact derivative of :meth:`residual` with respect to a tangent step ``dq``.

        Args:
            model: the model carrying the frames.
            data: after ``computeJointJacobians`` and ``updateFramePlacements`` at ``q``.

        Returns:
            ``d phi(q + dq) / d dq (dim, nv)`` at ``dq = 0`` (``Jlog6`` for a weld).

        """
        oMc1, oMc2 = self.placements(data)
        L = self.local_jacobian(model, data)
        if self.dim == 3:
            return oMc1.rotation @ L
        c1Mc2 = oMc1.actInv(oMc2)
        # log6(c1Mc2 exp(d)) with d = -c2Xc1 (v_1 - c1Xc2 v_2): the twist of c2 relative to c1
        return -pin.Jlog6(c1Mc2) @ c1Mc2.inverse().toActionMatrix() @ L

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The acceleration rows' constant term: ``J_c a + drift = 0`` on the constraint.

        Args:
            model: the model carrying the frames.
            data: after ``forwardKinematics(q, v, 0)`` (and ``updateFramePlacements`` for a
                weld or a ``LOCAL`` contact).

        Returns:
            ``drift = J_c_dot v (dim,)`` in the reference frame.

        """
        f1, f2 = self.frames
        if self.dim == 3:
            lwa = pin.LOCAL_WORLD_ALIGNED
            ddp = (
                pin.getFrameClassicalAcceleration(model, data, f1, lwa).linear
                - pin.getFrameClassicalAcceleration(model, data, f2, lwa).linear
            )
            if self.reference_frame != pin.LOCAL:
                return ddp  # d/dt (p_1_dot - p_2_dot)
            R1 = data.oMf[f1].rotation
            v1 = pin.getFrameVelocity(model, data, f1, lwa)
            dp = v1.linear - pin.getFrameVelocity(model, data, f2, lwa).linear
            # d/dt (R1^T dp) = R1^T ddp - w1_local x R1^T dp
            return R1.T @ ddp - skew(R1.T @ v1.angular) @ (R1.T @ dp)
        oMc1, oMc2 = self.placements(data)
        c1Mc2 = oMc1.actInv(oMc2)
        v1 = pin.getFrameVelocity(model, data, f1, pin.LOCAL)
        v2 = pin.getFrameVelocity(model, data, f2, pin.LOCAL)
        a1 = pin.getFrameAcceleration(model, data, f1, pin.LOCAL)
        a2 = pin.getFrameAcceleration(model, data, f2, pin.LOCAL)
        X = c1Mc2.toActionMatrix()
        v2_in_c1 = X @ v2.vector
        nu = v1.vector - v2_in_c1
        local = a1.vector - X @ a2.vector + v1.cross(pin.Motion(v2_in_c1)).vector
        if self.reference_frame == pin.LOCAL:
            return local
        if self.reference_frame == pin.LOCAL_WORLD_ALIGNED:
            R1, w = oMc1.rotation, skew(v1.angular)
            return np.concatenate([R1 @ (local[:3] + w @ nu[:3]), R1 @ (local[3:] + w @ nu[3:])])
        return oMc1.toActionMatrix() @ (local + v1.cross(pin.Motion(nu)).vector)


class PlaneRows:
    """The single row of a :class:`PlaneContact`."""

    dim = 1

    def __init__(self, plane: PlaneContact):
        """Wrap ``plane``.

        Args:
            plane: the plane contact (its frame, normal in world axes and offset).

        """
        self.plane = plane
        self.name = plane.name
        self.normal = np.asarray(plane.normal, float)

    def residual(self, data: pin.Data) -> np.ndarray:
        """The position residual of the plane contact.

        Args:
            data: after ``updateFramePlacements`` at ``q``.

        Returns:
            ``(1,)``: ``n . p - offset`` (m).

        """
        p = data.oMf[self.plane.frame_id].homogeneous[:3, 3]
        return np.array([self.normal @ p - self.plane.offset])

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The velocity row of the plane contact (also its residual's exact derivative).

        Args:
            model: the model carrying the frame.
            data: after ``computeJointJacobians`` at ``q``.

        Returns:
            ``n^T J_frame,lin (1, nv)`` (world axes).

        """
        J = pin.getFrameJacobian(model, data, self.plane.frame_id, pin.LOCAL_WORLD_ALIGNED)
        J = jacobian_rows(J, model.nv)
        return (self.normal @ J[:3])[None]

    residual_jacobian = jacobian

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The drift of the plane row (``J_c a + drift = 0``).

        Args:
            model: the model carrying the frame.
            data: after ``forwardKinematics(q, v, 0)``.

        Returns:
            ``(1,)``: ``n .`` the frame origin's classical acceleration at ``a = 0``.

        """
        acc = pin.getFrameClassicalAcceleration(
            model, data, self.plane.frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        return np.array([self.normal @ acc.linear])


@dataclass(frozen=True)
class JointCoupling:
    """Two scalar joints coupled by a polynomial (MJCF ``<equality><joint>``); 1 row.

    ``y = c_0 + c_1 x + c_2 x^2 + c_3 x^3 + c_4 x^4`` with ``y = q_1 - reference1`` and
    ``x = q_2 - reference2`` (``x = 0`` without ``joint2``: ``joint1`` is locked at
    ``reference1 + c_0``). The residual is ``y - poly(x)`` (m or rad); its force acts on
    ``joint1`` with ``+lambda`` and on ``joint2`` with ``-poly'(x) lambda``.
    """

    name: str
    joint1: str
    joint2: str | None
    polycoef: tuple[float, ...] = (0.0, 1.0, 0.0, 0.0, 0.0)
    reference1: float = 0.0
    reference2: float = 0.0


class TreeState:
    """The configuration and velocity the stack last placed ``data`` at.

    Pinocchio's ``data`` does not keep ``q``; the rows written on joint coordinates
    (:class:`CouplingRows`) read it here.
    """

    def __init__(self, model: pin.Model):
        """Start at the neutral configuration, at rest.

        Args:
            model: the tree.

        """
        self.q = pin.neutral(model)
        self.v = np.zeros(model.nv)


class CouplingRows:
    """The single row of a :class:`JointCoupling`, read from the stack's :class:`TreeState`.

    Args:
        model: the tree.
        coupling: the coupling.
        state: the stack's state (``q``, ``v`` of the last placement).

    Raises:
        ConstraintModelError: an unknown joint, or one that is not scalar (``nq = nv = 1``).

    """

    dim = 1

    def __init__(self, model: pin.Model, coupling: JointCoupling, state: TreeState):
        """Resolve the joints' coordinates."""
        self.coupling = coupling
        self.name = coupling.name
        self.state = state
        self.coef = np.asarray(coupling.polycoef, float)
        self.iq, self.iv = [], []
        for joint in (coupling.joint1, coupling.joint2):
            if joint is None:
                continue
            if not model.existJointName(joint):
                raise ConstraintModelError(f"constraint {self.name!r}: no joint {joint!r}")
            j = model.joints[model.getJointId(joint)]
            if j.nq != 1 or j.nv != 1:
                raise ConstraintModelError(
                    f"constraint {self.name!r}: joint {joint!r} is not a scalar joint"
                )
            self.iq.append(j.idx_q)
            self.iv.append(j.idx_v)
        if len(self.iv) == 2 and self.iv[0] == self.iv[1]:
            raise ConstraintModelError(f"constraint {self.name!r}: a joint coupled to itself")

    def _x(self) -> float:
        if len(self.iq) == 1:
            return 0.0
        return float(self.state.q[self.iq[1]]) - self.coupling.reference2

    def _poly(self, x: float, derivative: int = 0) -> float:
        c = np.polynomial.polynomial.polyder(self.coef, derivative) if derivative else self.coef
        return float(np.polynomial.polynomial.polyval(x, c))

    def residual(self, data: pin.Data) -> np.ndarray:
        """The position residual ``y - poly(x)`` (m, rad).

        Args:
            data: unused (the coordinates come from the stack's state).

        Returns:
            ``(1,)``.

        """
        y = float(self.state.q[self.iq[0]]) - self.coupling.reference1
        return np.array([y - self._poly(self._x())])

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The velocity row (also the residual's exact derivative).

        Args:
            model: the tree.
            data: unused.

        Returns:
            ``(1, nv)``: ``1`` at ``joint1``, ``-poly'(x)`` at ``joint2``.

        """
        row = np.zeros((1, model.nv))
        row[0, self.iv[0]] = 1.0
        if len(self.iv) == 2:
            row[0, self.iv[1]] -= self._poly(self._x(), 1)
        return row

    residual_jacobian = jacobian

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The drift of the row (``J_c a + drift = 0``).

        Args:
            model: the tree.
            data: unused.

        Returns:
            ``(1,)``: ``-poly''(x) v_2^2``.

        """
        if len(self.iv) == 1:
            return np.zeros(1)
        v2 = float(self.state.v[self.iv[1]])
        return np.array([-self._poly(self._x(), 2) * v2 * v2])


class SurfaceRows:
    """The single row of a :class:`SurfaceContact` (generalises :class:`PlaneRows`)."""

    dim = 1

    def __init__(self, surface: SurfaceContact):
        """Wrap ``surface``.

        Args:
            surface: the surface contact (its frame and coefficients in world axes).

        """
        self.plane = surface  # the frame and name, read like a plane's
        self.name = surface.name
        self.c = np.asarray(surface.coefficients, float)
        self.H = surfaces.hessian(self.c)

    def _gradient(self, p: np.ndarray) -> np.ndarray:
        """``g = (-f_x, -f_y, 1)`` at the point ``p`` (normal, not unit)."""
        fx, fy = surfaces.gradient(self.c, p[0], p[1])
        return np.array([-fx, -fy, 1.0])

    def _point(self, data: pin.Data) -> np.ndarray:
        return data.oMf[self.plane.frame_id].homogeneous[:3, 3]

    def residual(self, data: pin.Data) -> np.ndarray:
        """The position residual of the surface contact.

        Args:
            data: after ``updateFramePlacements`` at ``q``.

        Returns:
            ``(1,)``: ``z - f(x, y)`` (m).

        """
        p = self._point(data)
        return np.array([p[2] - surfaces.height(self.c, p[0], p[1])])

    def residual_jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The exact derivative of ``residual``.

        Args:
            model: the model carrying the frame.
            data: after ``computeJointJacobians`` and ``updateFramePlacements`` at ``q``.

        Returns:
            ``g^T J_frame,lin (1, nv)``, ``g = (-f_x, -f_y, 1)``.

        """
        J = pin.getFrameJacobian(model, data, self.plane.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return (self._gradient(self._point(data)) @ J[:3])[None]

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The velocity row (its force is the normal force, N).

        Args:
            model: the model carrying the frame.
            data: after ``computeJointJacobians`` and ``updateFramePlacements`` at ``q``.

        Returns:
            ``n^T J_frame,lin (1, nv)`` with the unit normal ``n = g/|g|``.

        """
        g = self._gradient(self._point(data))
        return self.residual_jacobian(model, data) / np.linalg.norm(g)

    def drift(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """The drift of the row (``J_c a + drift = 0``).

        ``d/dt (g . v) = g . a - v_xy^T H_f v_xy`` (``g_dot = -(H_f v_xy, 0)``), divided by
        ``|g|`` as the row is (on the constraint ``g . v = 0``).

        Args:
            model: the model carrying the frame.
            data: after ``forwardKinematics(q, v, 0)`` (and ``updateFramePlacements``).

        Returns:
            ``(1,)``: ``(g . a_0 - v_xy^T H_f v_xy) / |g|``, ``a_0`` the frame origin's
            classical acceleration at ``a = 0``.

        """
        f = self.plane.frame_id
        acc = pin.getFrameClassicalAcceleration(model, data, f, pin.LOCAL_WORLD_ALIGNED)
        v = pin.getFrameVelocity(model, data, f, pin.LOCAL_WORLD_ALIGNED).linear
        p = pin.updateFramePlacement(model, data, f).translation
        g = self._gradient(p)
        return np.array([(g @ acc.linear - v[:2] @ self.H @ v[:2]) / np.linalg.norm(g)])
