"""Friction work along a chew (issue 16): the dissipated energy and the comparison table."""

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import friction_work as fw
from rapm_pin.trajectory import reference_trajectory_at

MOTOR = dict(viscous_friction=1e-4, coulomb_friction=2e-3, coulomb_velocity=0.05)


@pytest.fixture(scope="module")
def chew(traj):
    return reference_trajectory_at(traj.t[::4])


def test_work_is_the_integral_of_the_dissipated_power(mech, chew):
    mf = mech.with_friction(friction=0.1, friction_velocity=1e-3, **MOTOR)
    sol = rp.inverse_dynamics(mf, chew)
    w = fw.friction_work(mf, chew, sol)
    T, v = fw.tangential_forces(mf, chew, sol.hkp_force)
    # the HKP work: -T.v = mu |N| |v|^2 / sqrt(|v|^2 + v_s^2), integrated independently
    speed2 = np.sum(v**2, -1)
    p = 0.1 * np.abs(sol.hkp_force) * speed2 / np.sqrt(speed2 + 1e-6)
    np.testing.assert_allclose(w.hkp_work, np.trapezoid(p, chew.t, axis=0), rtol=1e-12)
    assert np.all(w.hkp_work > 0.0)
    p_motor = np.sum(1e-4 * sol.theta_d**2 + 2e-3 * sol.theta_d * np.tanh(sol.theta_d / 0.05), 1)
    assert w.motor_work == pytest.approx(np.trapezoid(p_motor, chew.t), rel=1e-12)
    assert w.total == pytest.approx(w.hkp_work.sum() + w.motor_work)
    np.testing.assert_allclose(w.peak_tangential, np.linalg.norm(T, axis=-1).max(0))
    # |T_k| < mu |N_k|: the regularised Coulomb force never exceeds the cone
    assert np.all(np.linalg.norm(T, axis=-1) < 0.1 * np.abs(sol.hkp_force) + 1e-15)


def test_comparison_more_friction_more_work(mech, chew):
    cases = {"none": {}, "motors": MOTOR}
    cases.update({f"mu={mu}": dict(friction=mu, friction_velocity=1e-3) for mu in (0.05, 0.2)})
    rows = {r.label: r for r in fw.friction_comparison(mech, chew, cases)}
    assert rows["none"].rapm.total == 0.0 and rows["none"].rss.total == 0.0
    assert rows["motors"].rapm.motor_work == pytest.approx(rows["motors"].rss.motor_work)
    assert rows["motors"].rapm.motor_work > 0.0
    assert np.all(rows["mu=0.2"].rapm.hkp_work > rows["mu=0.05"].rapm.hkp_work)
    np.testing.assert_array_equal(rows["mu=0.2"].rss.hkp_work, 0.0)  # no HKPs on the 6RSS
    # HKP friction does not touch the 6RSS, and costs the RAPM torque
    assert rows["mu=0.2"].F_6rss == rows["none"].F_6rss
    assert rows["mu=0.2"].F_rapm > rows["mu=0.05"].F_rapm > rows["none"].F_rapm
    assert rows["mu=0.2"].ratio < rows["none"].ratio
