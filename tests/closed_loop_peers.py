"""Peer models of the closed-loop tests and the helpers that check states on them."""

from pathlib import Path

import numpy as np
import pinocchio as pin

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop
from rapm_pin.closed_loop.four_bar import four_bar

PEERS = Path(__file__).parent / "data" / "peer_models"
EPR = PEERS / "example_parallel_robots"
CASSIE = PEERS / "mujoco_menagerie" / "cassie_dyn.xml"

#: rows, independent rows, mobility, motors (as published)
EXPECTED = {
    "four_bar": (3, 2, 1, 1),
    "5bar_linkage": (6, 3, 3, 2),
    "5bar_linkage_iso3d": (3, 3, 2, 2),
    "5bar_linkage_iso6d": (6, 6, 2, 2),
    "5bar_linkage_iso6d_spherical": (6, 6, 2, 2),
    "robot_delta": (18, 9, 5, 2),
    "digit_like": (18, 18, 9, 6),
    "cassie": (12, 10, 22, 10),
}


def load(name: str) -> ConstrainedModel:
    if name == "four_bar":
        return four_bar()
    if name == "cassie":
        return load_closed_loop(CASSIE)
    return load_closed_loop(EPR / name)


def pinocchio_residual(cm: ConstrainedModel, q: np.ndarray) -> float:
    """Largest constraint violation as Pinocchio's ``RigidConstraintData`` reports it."""
    data = cm.model.createData()
    pin.forwardKinematics(cm.model, data, q)
    worst = 0.0
    for c in cm.constraints:
        cd = c.createData()
        c.calc(cm.model, data, cd)
        if c.type == pin.ContactType.CONTACT_3D:
            worst = max(worst, np.abs(cd.c1Mc2.translation).max())
        else:
            worst = max(worst, np.abs(pin.log6(cd.c1Mc2).vector).max())
    return worst


def random_state(cm: ConstrainedModel, rng, spread: float = 0.05):
    """A closed configuration, a consistent velocity and the motion basis ``N``.

    The configuration is closed by ``project_configuration`` from a random guess near the
    reference, a random consistent velocity and the orthonormal motion basis ``N``.
    """
    q0 = cm.project_configuration(cm.q_reference)
    q = cm.project_configuration(
        pin.integrate(cm.model, q0, spread * rng.standard_normal(cm.model.nv))
    )
    J = cm.jacobian(q)
    N = cm.null_space_basis(J) if cm.task_v is None else None
    v = N @ rng.standard_normal(N.shape[1])
    return q, v, J, N


def static_scale(cm: ConstrainedModel, q: np.ndarray) -> float:
    """Size of the gravity torques at the motors.

    Random torques of this size give accelerations of order one (the 5-bar's closure bodies
    weigh 654,498 kg each).
    """
    g = cm.bias(q, np.zeros(cm.model.nv), np.zeros(cm.model.nv))
    return max(1.0, float(np.abs(cm.actuation_matrix.T @ g).max(initial=0.0)))


def constraint_dynamics(cm: ConstrainedModel, q, v, tau, passive=None):
    """``pin.constraintDynamics`` with proximal settings; ``(a, converged)``."""
    models = pin.StdVec_RigidConstraintModel()
    datas = pin.StdVec_RigidConstraintData()
    for c in cm.constraints:
        models.append(c)
        datas.append(c.createData())
    data = cm.model.createData()
    pin.initConstraintDynamics(cm.model, data, models, datas)
    prox = pin.ProximalSettings(1e-12, 1e-10, 1e-8, 200)
    full = cm.actuation_matrix @ tau
    if passive is not None:
        full = full + passive
    a = pin.constraintDynamics(cm.model, data, q, v, full, models, datas, prox)
    return a, prox.iter < 200


def load_all() -> dict[str, ConstrainedModel]:
    """Every model of ``EXPECTED``, by name (loading takes ~10 ms each)."""
    return {name: load(name) for name in EXPECTED}
