"""Friction in the Pinocchio simulation plant (issue 16).

Replaying the inverse-dynamics torques with friction reproduces the motion; with torques, bite
and gravity off, the energy falls by exactly the friction work.
"""

from dataclasses import replace

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import kinematics
from rapm_pin import simulation as S
from rapm_pin.trajectory import reference_trajectory_at

#: friction weak enough that the free motion keeps moving for the energy test's 0.5 s
WEAK = dict(
    friction=0.1,
    friction_velocity=1e-3,
    viscous_friction=1e-6,
    coulomb_friction=1e-6,
    coulomb_velocity=0.05,
)


@pytest.fixture(scope="module")
def plant(mf):
    return S.Plant(mf)


def test_forward_dynamics_with_friction_inverts_the_inverse_dynamics(plant, mf, traj):
    """The coupled normal forces and accelerations: those of the inverse dynamics."""
    for n in (333, 1500, 2600, 4100):
        sol = rp.inverse_dynamics(mf, traj.slice(n, n + 1))
        xdd, lam = plant.acceleration(traj.q[n], traj.qd[n], sol.tau[0], traj.bite_force[n])
        np.testing.assert_allclose(xdd, traj.qdd[n], rtol=1e-8, atol=1e-8 * np.abs(traj.qdd).max())
        np.testing.assert_allclose(
            lam[-2:], sol.hkp_force[0], atol=1e-8 * np.abs(sol.hkp_force[0]).max()
        )
        # the frictionless plant gives another motion for these torques
        xdd0, _ = S.Plant(rp.load_mechanism()).acceleration(
            traj.q[n], traj.qd[n], sol.tau[0], traj.bite_force[n]
        )
        assert np.max(np.abs(xdd0 - traj.qdd[n])) > 1e-4 * np.abs(traj.qdd[n]).max()


def test_open_loop_replay_with_friction_reproduces_the_motion(plant):
    """Same bound as the frictionless replay (tests/test_simulation.py): 1e-8 (m, rad)."""
    ref = rp.reference_trajectory(duration=1.0)
    r = S.simulate(plant, None, ref, reference_at=reference_trajectory_at)
    assert np.max(np.abs(r.x - r.x_ref)) < 1e-8
    assert r.max_constraint_residual < 1e-12
    assert np.any(r.hkp_force != 0)


def test_computed_torque_with_the_friction_model_tracks_the_friction_plant(plant, mf, mech):
    """A perfect model (friction included) tracks as in the frictionless test; without it not."""
    ref = rp.reference_trajectory(duration=0.5)
    r = S.simulate(plant, S.ComputedTorque(mf), ref)
    assert np.max(np.abs(r.x - r.x_ref)) < 1e-6
    r0 = S.simulate(plant, S.ComputedTorque(mech), ref)
    assert np.max(np.abs(r0.x - r0.x_ref)) > 10 * np.max(np.abs(r.x - r.x_ref))


def test_simulated_friction_work_is_that_of_the_inverse_dynamics(plant, mf):
    """Tracked with ideal sensing, the plant dissipates what the inverse dynamics predicts.

    Both by the trapezoidal rule over the same samples; the gap (measured 0.3%) is the
    controller's torques differing from the minimum-norm ones in the null space.
    """
    from rapm_pin import friction_work

    ref = rp.reference_trajectory().slice(0, 101)
    r = S.simulate(plant, S.ComputedTorque(mf), ref)
    simulated = friction_work.integrate_record(r.t, r.friction)
    predicted = friction_work.friction_work(mf, ref, rp.inverse_dynamics(mf, ref))
    np.testing.assert_allclose(simulated.hkp_work, predicted.hkp_work, rtol=1e-2)
    np.testing.assert_allclose(simulated.motor_work, predicted.motor_work, rtol=1e-2)
    np.testing.assert_allclose(simulated.peak_tangential, predicted.peak_tangential, rtol=1e-2)


def _dissipation(mech, x, xd, N, theta_d):
    """Friction power from the task-space point Jacobians of ``kinematics`` (own route)."""
    m = kinematics.ee_motion(mech, x[None], xd[None])
    p = float(
        np.sum(
            mech.viscous_friction * theta_d**2
            + mech.coulomb_friction * theta_d * np.tanh(theta_d / mech.coulomb_velocity)
        )
    )
    for k, T in enumerate(mech.hkp.condyles):
        v = kinematics.point_jacobian(m, T)[0] @ xd
        u = v / np.sqrt(v @ v + mech.hkp.friction_velocity**2)
        p += mech.hkp.friction * abs(N[k]) * (u @ v)
    return p


def test_energy_falls_by_the_friction_work_without_torques_and_gravity(mf):
    """``E(0) - E(t) = int P_friction dt``: RK4 on the state and the work together.

    Documented tolerance: 1e-9 of the initial energy over 0.5 s at 1 kHz (the integration
    error of RK4 at this step; measured below 1e-15); the friction removes 9% of the energy.
    """
    free = S.Plant(replace(mf.with_friction(**WEAK), gravity=np.zeros(3)))
    x, xd = np.array([0.001, 0.0, 0.005, 0.04]), np.array([0.002, -0.001, 0.01, 0.03])
    E0 = free.energy(x, xd)[0]
    dt, work = 1e-3, 0.0
    zero_tau, zero_f = np.zeros(6), np.zeros(3)

    def stage(y, yd):
        a, lam = free.acceleration(y, yd, zero_tau, zero_f)
        theta_d = free.crank_state(y, yd)[1]
        p_plant = free.dissipated_power(y, yd, lam[-2:])
        p = _dissipation(free.mech, y, yd, lam[-2:], theta_d)
        assert abs(p - p_plant) <= 1e-9 * abs(p) and p >= 0.0
        return yd, a, p

    for _ in range(500):
        k1 = stage(x, xd)
        k2 = stage(x + 0.5 * dt * k1[0], xd + 0.5 * dt * k1[1])
        k3 = stage(x + 0.5 * dt * k2[0], xd + 0.5 * dt * k2[1])
        k4 = stage(x + dt * k3[0], xd + dt * k3[1])
        x = x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        xd = xd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        work += dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    E = free.energy(x, xd)[0]
    assert work > 0.05 * E0
    assert abs(E + work - E0) <= 1e-9 * E0, (E0, E, work)
    assert free.max_residual < 1e-12


def test_the_6rss_plant_has_motor_friction_only(mf, mech, traj):
    n = 1500
    six = S.Plant(mf, counterpart=True)
    sol = rp.inverse_dynamics(mf, traj.slice(n, n + 1), counterpart=True)
    m = kinematics.ee_motion(mech, traj.q[n : n + 1], traj.qd[n : n + 1], traj.qdd[n : n + 1])
    xdd, _ = six.acceleration(m.x6[0], m.x6_d[0], sol.tau[0], traj.bite_force[n])
    np.testing.assert_allclose(xdd, m.x6_dd[0], rtol=1e-8, atol=1e-8 * np.abs(m.x6_dd).max())


def test_the_lean_plant_with_friction_agrees_with_the_pinocchio_plant(plant, mf, mech, traj):
    """Issue 25: the compiled DeNOC plant with friction against the Pinocchio plant.

    Two independent models (the DeNOC's task-space mass matrix with the friction as equivalent
    crank torques; Pinocchio's KKT system with the friction as external forces at the condyle
    frames) give the same accelerations, normal forces and friction record, along a chew in
    closed loop too; both refuse the same friction as too large for unique normal forces.
    """
    lean = S.LeanPlant(mf)
    rng = np.random.default_rng(25)
    for n in (333, 1500, 2600):
        tau = rp.inverse_dynamics(mf, traj.slice(n, n + 1)).tau[0] + 0.05 * rng.normal(size=6)
        args = (traj.q[n], traj.qd[n], tau, traj.bite_force[n])
        (a_l, N_l), (a_p, lam_p) = lean.acceleration(*args), plant.acceleration(*args)
        np.testing.assert_allclose(a_l, a_p, rtol=0, atol=1e-12 * np.abs(a_p).max())
        np.testing.assert_allclose(N_l, lam_p[-2:], rtol=0, atol=1e-12 * np.abs(N_l).max())
        rec_l, rec_p = lean.friction_record(*args[:2], N_l), plant.friction_record(*args[:2], N_l)
        np.testing.assert_allclose(rec_l, rec_p, rtol=0, atol=1e-12 * np.abs(rec_p).max())
    ref = rp.reference_trajectory(duration=0.05)
    controller = S.ComputedTorque(mf)
    r_l, r_p = S.simulate(lean, controller, ref), S.simulate(plant, controller, ref)
    for name in ("x", "tau", "hkp_force", "friction"):
        got, want = getattr(r_l, name), getattr(r_p, name)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max(), err_msg=name)
    # the friction changes the motion: the frictionless lean plant is off by far more
    r_0 = S.simulate(S.LeanPlant(mech), controller, ref)
    assert np.max(np.abs(r_0.x - r_p.x)) > 1e3 * np.max(np.abs(r_l.x - r_p.x))
    sticky = mech.with_friction(friction=10.0, friction_velocity=1e-3)
    n = 1500
    tau = rp.inverse_dynamics(mech, traj.slice(n, n + 1)).tau[0]
    for which in (S.LeanPlant(sticky), S.Plant(sticky)):
        with pytest.raises(rp.SingularDynamicsError, match=r"ambiguous \(mu \|dN/dT\|_inf = 1.22"):
            which.acceleration(traj.q[n], traj.qd[n], tau, traj.bite_force[n])


def test_auto_picks_the_lean_plant_with_friction(mf):
    assert S.plant_name(mf) == "lean" and S.plant_name(mf, "pinocchio") == "pinocchio"
