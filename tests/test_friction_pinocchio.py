"""Friction in the Pinocchio layer (issue 16): the same model as DeNOC and Lagrange.

The Pinocchio layer builds ``a, G, H`` from its own 6RSS model with external forces at the
condyle frames and its own frame velocities; only the quadrant search is shared.
"""

import numpy as np
import pytest
from conftest import assert_rel

import rapm_pin as rp
from rapm_pin.trajectory import reference_trajectory_at


@pytest.fixture(scope="module")
def chew(traj):
    """Every fifth sample of the reference chew (the HKP forces cross zero there)."""
    return reference_trajectory_at(traj.t[::5])


@pytest.mark.parametrize("counterpart", [False, True])
def test_denoc_lagrange_and_pinocchio_agree_with_friction(mf, chew, counterpart):
    sols = {
        m: rp.inverse_dynamics(mf, chew, method=m, counterpart=counterpart)
        for m in ("denoc", "lagrange", "pinocchio")
    }
    p = sols["pinocchio"]
    for m in ("denoc", "lagrange"):
        s = sols[m]
        assert_rel(p.tau, s.tau, 1e-9, f"tau {m} vs pinocchio")
        assert_rel(p.tau_friction, s.tau_friction, 1e-9, f"tau_friction {m} vs pinocchio")
        assert_rel(p.theta_d, s.theta_d, 1e-9, f"theta_d {m} vs pinocchio")
        if not counterpart:
            assert_rel(p.hkp_force, s.hkp_force, 1e-9, f"HKP forces {m} vs pinocchio")
    if not counterpart:
        # the friction changes the answer (the test is not of the frictionless model)
        # and the normal forces cross zero, so several quadrants are visited
        assert np.any(p.hkp_force > 0) and np.any(p.hkp_force < 0)
        fl = rp.inverse_dynamics(mf.with_friction(friction=0.0), chew, method="pinocchio")
        assert np.max(np.abs(fl.tau - p.tau)) > 1e-3 * np.max(np.abs(p.tau))
    else:
        assert p.hkp_force is None
    assert np.max(np.abs(p.tau_friction)) > 0


def test_pinocchio_loop_forces_follow_the_friction(mf, chew):
    """The loop forces with friction: same as DeNOC's loop forces of the chosen torques."""
    from rapm_pin import denoc, kinematics

    p = rp.inverse_dynamics(mf, chew, method="pinocchio")
    ck = kinematics.chain_kinematics(
        mf, kinematics.ee_motion(mf, chew.q, chew.qd, chew.qdd), check=False
    )
    ref = denoc.loop_forces(mf, ck, p.tau - p.tau_friction)
    assert_rel(p.loop_forces, ref, 1e-8, "loop forces pinocchio vs DeNOC")


@pytest.mark.parametrize("distribution", ["weighted", "min-max", "compressive-hkp"])
def test_pinocchio_distributions_with_friction(mf, chew, distribution):
    opts = {"weights": [1, 2, 3, 1, 2, 3]} if distribution == "weighted" else {}
    if distribution == "compressive-hkp":
        opts = {"margin": 0.1, "fallback": True}
    d = rp.inverse_dynamics(
        mf, chew, method="denoc", distribution=distribution, distribution_options=opts
    )
    p = rp.inverse_dynamics(
        mf, chew, method="pinocchio", distribution=distribution, distribution_options=opts
    )
    assert_rel(p.tau, d.tau, 1e-9, f"{distribution}: tau")
    assert_rel(p.hkp_force, d.hkp_force, 1e-9, f"{distribution}: HKP forces")
