"""A 16-loop, 44-DOF closed-loop model built in code: four legs of planar four-bar ladders.

The layer's large test case (and benchmark row): a fixed trunk with four legs. Each leg has a
hip abduction hinge (``x`` axis), then a planar ladder of four quadrilaterals in the leg's
``x-z`` plane (``y`` hinges): the first quad is a four-bar (crank, coupler, rocker: three
joints), each next quad a dyad of two bodies (an L-shaped rail-and-rung and a rail: two joints)
closed at its far corner, and a foot hinge. Per leg 11 joints, 4 loops (3-D point contacts in
world axes: 3 rows each, one of them dependent in a planar loop), mobility 3 (abduction, the
ladder, the foot), 3 motors. The whole: nv = 44, 48 rows of rank 32, mobility 12, 12 motors.
The quads are irregular (no parallelograms) so the reference pose is far from singular.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .model import ConstrainedModel

#: hip positions on the trunk (m)
HIPS = {"fl": (0.3, 0.15), "fr": (0.3, -0.15), "hl": (-0.3, 0.15), "hr": (-0.3, -0.15)}


def _body(model: pin.Model, parent: int, joint, origin, parent_origin, name: str, tip) -> int:
    """A joint at ``origin`` (world, axes aligned at the reference) and a rod to ``tip``."""
    placement = pin.SE3(np.eye(3), np.asarray(origin) - np.asarray(parent_origin))
    jid = model.addJoint(parent, joint, placement, name)
    rod = np.asarray(tip) - np.asarray(origin)
    length = max(float(np.linalg.norm(rod)), 0.02)
    inertia = pin.Inertia.FromCylinder(0.2 * length / 0.08, 0.008, length)
    model.appendBodyToJoint(
        jid, pin.Inertia(inertia.mass, rod / 2, inertia.inertia), pin.SE3.Identity()
    )
    return jid


def ladder_quadruped() -> ConstrainedModel:
    """The model of the module docstring, at its closed reference configuration.

    Returns:
        The :class:`~.model.ConstrainedModel` (nq = nv = 44, 48 rows, rank 32, mobility 12;
        actuated: each leg's abduction, crank and foot hinges).

    """
    model = pin.Model()
    loops, motors = [], []
    rng = np.random.default_rng(5)
    for leg, (hx, hy) in HIPS.items():
        hip = np.array([hx, hy, 0.0])
        # ladder nodes in the leg plane (y = hy): left rail L_i, right rail R_i
        L = [
            hip + np.array([-0.03, 0, -0.04]) + np.array([rng.uniform(-0.01, 0.01), 0, -0.08 * i])
            for i in range(5)
        ]
        R = [
            hip
            + np.array([0.035, 0, -0.04])
            + np.array([rng.uniform(-0.01, 0.01), 0, -0.08 * i + rng.uniform(-0.01, 0.01)])
            for i in range(5)
        ]
        ry = pin.JointModelRY
        # Pinocchio's tree algorithms need a depth-first joint order: the left chain (crank,
        # coupler, L-shaped rails, foot), then the right chain (rocker, rails)
        abd = _body(
            model, 0, pin.JointModelRX(), hip, np.zeros(3), f"{leg}_abduction", (L[0] + R[0]) / 2
        )
        crank = _body(model, abd, ry(), L[0], hip, f"{leg}_crank", L[1])
        left = [_body(model, crank, ry(), L[1], L[0], f"{leg}_coupler", R[1])]
        for i in range(1, 4):  # the L-shaped body: rail L_i -> L_{i+1}, then the rung to R_{i+1}
            left.append(
                _body(
                    model,
                    left[-1],
                    ry(),
                    L[i],
                    L[i - 1] if i > 1 else L[1],
                    f"{leg}_rail_left_{i + 1}",
                    R[i + 1],
                )
            )
        _body(model, left[-1], ry(), L[4], L[3], f"{leg}_foot", L[4] + np.array([0.05, 0, -0.03]))
        right = [_body(model, abd, ry(), R[0], hip, f"{leg}_rocker", R[1])]
        for i in range(1, 4):
            right.append(
                _body(model, right[-1], ry(), R[i], R[i - 1], f"{leg}_rail_right_{i + 1}", R[i + 1])
            )
        loops.append((left[0], L[1], right[0], R[0], R[1], f"{leg} loop 1"))
        for i in range(1, 4):
            loops.append((left[i], L[i], right[i], R[i], R[i + 1], f"{leg} loop {i + 1}"))
        motors += [f"{leg}_abduction", f"{leg}_crank", f"{leg}_foot"]
    constraints = []
    for j1, o1, j2, o2, point, name in loops:
        c = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D,
            model,
            j1,
            pin.SE3(np.eye(3), point - o1),
            j2,
            pin.SE3(np.eye(3), point - o2),
            pin.LOCAL_WORLD_ALIGNED,
        )
        c.name = name
        constraints.append(c)
    return ConstrainedModel(model, constraints, motors)
