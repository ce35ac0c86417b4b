"""Forward dynamics (``closed_loop.forward``): Pinocchio's solver, singular mass explained."""

import numpy as np
import pinocchio as pin
import pytest
from closed_loop_peers import EPR, constraint_dynamics, load_all, random_state

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop
from rapm_pin.errors import SingularDynamicsError


@pytest.fixture(scope="module")
def models():
    return load_all()


def test_pinocchio_constraint_dynamics_converges_on_full_rank_models(models):
    rng = np.random.default_rng(3)
    for name in ("5bar_linkage_iso3d", "digit_like"):
        cm = models[name]
        q, v, _, _ = random_state(cm, rng)
        assert constraint_dynamics(cm, q, v, rng.standard_normal(len(cm.actuated_v)))[1], name


def _massless_delta(armature: float) -> ConstrainedModel:
    """The Delta with exactly massless closure bodies and ``armature`` on passive joints.

    As the issue describes it (the published file gives them 6.5 mg and 1.6e-11 kg m^2).
    """
    cm = load_closed_loop(EPR / "robot_delta")
    model = cm.model
    for j in range(1, model.njoints):
        if model.names[j].startswith("closedloop"):
            model.inertias[j] = pin.Inertia.Zero()
        if model.names[j] not in cm.actuated:
            joint = model.joints[j]
            model.armature[joint.idx_v : joint.idx_v + joint.nv] = armature
    cm.data = model.createData()
    return cm


def test_massless_delta_forward_dynamics_says_why_and_armature_fixes_it():
    rng = np.random.default_rng(8)
    cm = _massless_delta(0.0)
    q, v, _, _ = random_state(cm, rng)
    with pytest.raises(SingularDynamicsError, match=r"closedloop.*move without inertia.*armature"):
        cm.forward_dynamics(q, v, np.ones(2))
    cm = _massless_delta(1e-6)  # kg m^2 on every passive joint
    tau = rng.standard_normal(2)
    a, _ = cm.forward_dynamics(q, v, tau)
    assert np.abs(cm.jacobian(q) @ a + cm.drift(q, v)).max() < 1e-9 * np.abs(a).max()
    np.testing.assert_allclose(
        cm.inverse_dynamics(q, v, a).tau, tau, rtol=0, atol=1e-8 * np.abs(tau).max()
    )
