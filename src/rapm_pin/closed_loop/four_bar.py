"""Pinocchio's four-bar linkage (its example ``simulation-closed-kinematic-chains.py``), in code.

Three ``RY`` joints in series (``link_B1``, ``link_A2``, ``link_B2``: a 0.6 m, 5 kg link, a
1 m, 10 kg link, a 0.6 m, 5 kg link, box inertias 0.01 x 0.1 m across) hang from the middle of
a fixed 1 m link; a ``CONTACT_3D`` constraint in ``LOCAL`` joins the tip of ``link_B2`` to the
fixed link's other end. The loop is planar (x-z), so its 3 rows have rank 2 and the mobility is 1.
Geometry and inertias as in Pinocchio's example; the driven joints are our choice.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pinocchio as pin

from .model import ConstrainedModel

LENGTH_A, MASS_A = 1.0, 10.0
LENGTH_B, MASS_B = 0.6, 5.0
WIDTH, HEIGHT = 0.01, 0.1


def _link(
    model: pin.Model, parent: int, offset: float, name: str, length: float, mass: float
) -> int:
    placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
    jid = model.addJoint(parent, pin.JointModelRY(), placement, name)
    centre = pin.SE3(np.eye(3), np.array([length / 2, 0.0, 0.0]))
    model.appendBodyToJoint(jid, pin.Inertia.FromBox(mass, length, WIDTH, HEIGHT), centre)
    return jid


def four_bar_model() -> tuple[pin.Model, pin.RigidConstraintModel]:
    """The four-bar's tree and its loop.

    Returns:
        The three-joint ``pin.Model`` and its loop-closing ``RigidConstraintModel`` (named
        ``"four-bar loop"``, 3 rows of rank 2).

    """
    model = pin.Model()
    model.name = "four_bar"
    j1 = _link(model, 0, LENGTH_A / 2, "link_B1", LENGTH_B, MASS_B)
    j2 = _link(model, j1, LENGTH_B, "link_A2", LENGTH_A, MASS_A)
    j3 = _link(model, j2, LENGTH_A, "link_B2", LENGTH_B, MASS_B)
    loop = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D,
        model,
        j3,
        pin.SE3(np.eye(3), np.array([LENGTH_B, 0.0, 0.0])),
        0,
        pin.SE3(np.eye(3), np.array([-LENGTH_A / 2, 0.0, 0.0])),
        pin.LOCAL,
    )
    loop.name = "four-bar loop"
    return model, loop


def four_bar(actuated: Iterable[str] = ("link_B1",)) -> ConstrainedModel:
    """The four-bar as a :class:`ConstrainedModel` (one crank driven unless told otherwise).

    The links form a parallelogram (1, 0.6, 1, 0.6 m); the reference configuration is the loop
    closed by projection from ``(1.2, 1.5, 1.7)`` rad, away from its folded singularity.

    Args:
        actuated: the driven joints (``link_B1``, ``link_A2``, ``link_B2``).

    Returns:
        The model (nq = nv = 3, 3 rows, rank 2, mobility 1).

    Raises:
        ConstraintModelError: an unknown joint name.

    """
    model, loop = four_bar_model()
    cm = ConstrainedModel(model, [loop], actuated)
    cm.q_reference = cm.project_configuration(np.array([1.2, 1.5, 1.7]))
    return cm
