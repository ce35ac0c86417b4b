"""Friction in the inverse dynamics (issue 16).

DeNOC vs Lagrange, power balance, the 6-D
balance of the end effector, the exact minimum over the normal forces, the online call.
"""

import numpy as np
import pytest
from conftest import assert_rel

import rapm_pin as rp
from rapm_pin import denoc, friction, kinematics, lagrange, simulation
from rapm_pin.online import OnlineInverseDynamics, Status
from rapm_pin.trajectory import reference_trajectory_at


@pytest.fixture(scope="module")
def chew(traj):
    """Every fifth sample of the reference chew (the HKP forces cross zero there)."""
    return reference_trajectory_at(traj.t[::5])


@pytest.fixture(scope="module")
def sols(mf, chew):
    return {
        (m, cp): rp.inverse_dynamics(mf, chew, method=m, counterpart=cp)
        for m in ("denoc", "lagrange")
        for cp in (False, True)
    }


def _tangential(mech, chew, hkp):
    """``T_k (S, 2, 3)`` of the model and the condyle velocities ``v_k (S, 2, 3)``.

    From the
    task-space point Jacobians of ``kinematics`` (a route of its own).
    """
    m = kinematics.ee_motion(mech, chew.q, chew.qd)
    v = np.stack(
        [
            np.einsum("nij,nj->ni", kinematics.point_jacobian(m, T), chew.qd)
            for T in mech.hkp.condyles
        ],
        1,
    )
    u = v / np.sqrt(np.sum(v * v, -1, keepdims=True) + mech.hkp.friction_velocity**2)
    return -mech.hkp.friction * np.abs(hkp)[..., None] * u, v, m


def test_frictionless_keys_and_paths_give_todays_results(mech, chew):
    today = {cp: rp.inverse_dynamics(mech, chew, counterpart=cp) for cp in (False, True)}
    zero = mech.with_friction(friction=0.0, viscous_friction=0.0, coulomb_friction=0.0)
    assert not zero.has_friction
    again = rp.inverse_dynamics(zero, chew)
    np.testing.assert_array_equal(again.tau, today[False].tau)
    np.testing.assert_array_equal(again.tau_friction, np.zeros_like(again.tau))
    # the friction path itself at mu = 0 (forced by an identity weight): Eq. (38) to rounding
    for solver in (denoc.solve_with_friction, lagrange.solve_with_friction):
        r = solver(mech, chew.q, chew.qd, chew.qdd, chew.bite_force, weights=np.eye(6))
        assert_rel(r.tau, today[False].tau, 1e-12, f"{solver.__module__} tau at mu = 0")
        assert_rel(r.hkp_force, today[False].hkp_force, 1e-12, f"{solver.__module__} HKP at mu = 0")
    # motor friction alone adds b theta_d + c tanh(theta_d / w) and changes nothing else
    motor = mech.with_friction(viscous_friction=1e-4, coulomb_friction=2e-3, coulomb_velocity=0.05)
    for cp in (False, True):
        s = rp.inverse_dynamics(motor, chew, counterpart=cp)
        expected = 1e-4 * s.theta_d + 2e-3 * np.tanh(s.theta_d / 0.05)
        assert_rel(s.tau_friction, expected, 1e-14, "motor friction")
        assert_rel(s.tau - s.tau_friction, today[cp].tau, 1e-12, "tau_dyn with motor friction only")
        if not cp:
            assert_rel(s.hkp_force, today[cp].hkp_force, 1e-12, "HKP with motor friction only")


@pytest.mark.parametrize("counterpart", [False, True])
def test_denoc_and_lagrange_agree_with_friction(sols, counterpart):
    d, g = sols["denoc", counterpart], sols["lagrange", counterpart]
    assert_rel(g.tau, d.tau, 1e-9, "tau")
    assert_rel(g.tau_friction, d.tau_friction, 1e-12, "tau_friction")
    assert np.abs(d.tau_friction).max() > 1e-3  # the motors do carry friction
    if not counterpart:
        assert_rel(g.hkp_force, d.hkp_force, 1e-9, "HKP normal forces")


def test_power_balance_with_dissipation(mf, chew, sols):
    """``tau . theta_d = dE/dt - f . v_bite - sum_k T_k . v_k + motor dissipation``."""
    lt = lagrange.lagrange_terms(mf, chew.q, chew.qd, np.zeros_like(chew.bite_force))
    qd, qdd = chew.qd, chew.qdd
    dE = (
        np.einsum("ni,nij,nj->n", qd, lt.M_q, qdd)
        + 0.5 * np.einsum("ni,nijk,nj,nk->n", qd, lt.dM_q, qd, qd)
        - np.einsum("ni,ni->n", lt.Q, qd)
    )
    for method in ("denoc", "lagrange"):
        s = sols[method, False]
        T, v, m = _tangential(mf, chew, s.hkp_force)
        v_bite = np.einsum(
            "nij,nj->ni", kinematics.point_jacobian(m, mf.end_effector.bite_point), qd
        )
        slip_power = np.einsum("nki,nki->nk", T, v)
        assert np.all(slip_power <= 0.0)  # the condyle friction only dissipates
        assert slip_power.min() < -1e-4
        motor = np.array(
            [
                friction.motor_friction_power(
                    w, mf.viscous_friction, mf.coulomb_friction, mf.coulomb_velocity
                )
                for w in s.theta_d
            ]
        )
        expected = dE - np.einsum("ni,ni->n", chew.bite_force, v_bite) - slip_power.sum(1) + motor
        power = np.einsum("ni,ni->n", s.tau, s.theta_d)
        assert np.max(np.abs(power - expected)) <= 1e-9 * np.max(np.abs(expected)), method


def test_end_effector_balance_closes_with_normal_tangential_and_loop_forces(mf, chew, sols):
    s = sols["denoc", False]
    r = denoc.solve_blocks(mf, chew.q, chew.qd, chew.qdd, chew.bite_force)  # frictionless blocks
    ck = r.chains
    f_loop = denoc.loop_forces(mf, ck, s.tau - s.tau_friction)  # the chains get tau_dyn
    I, m = denoc.body_inertias(mf, ck)
    h_ee = denoc.inertia_wrenches(I, m, r.twists, r.twist_rates)[:, denoc.EE]
    w_ee = denoc.working_wrenches(mf, ck, chew.bite_force)[:, denoc.EE]
    w_loop = np.concatenate([np.cross(ck.r_M, f_loop).sum(1), f_loop.sum(1)], -1)
    w_normal = np.einsum("nij,nj->ni", denoc.hkp_wrench_basis(mf, ck.motion), s.hkp_force)
    T, _, motion = _tangential(mf, chew, s.hkp_force)
    r_k = np.einsum("nij,kj->nki", motion.R, mf.hkp.condyles)
    w_tan = np.concatenate([np.cross(r_k, T).sum(1), T.sum(1)], -1)
    residual = h_ee - w_ee - w_loop - w_normal - w_tan
    scale = np.max(np.abs(np.concatenate([h_ee, w_ee, w_loop, w_normal], -1)))
    assert np.max(np.abs(residual)) <= 1e-9 * scale
    assert np.max(np.abs(residual + w_tan)) > 1e-3 * scale  # the tangential forces carry load


def test_no_point_of_a_brute_force_grid_beats_the_minimum(mf, chew, sols):
    """The exact minimum: no point of a brute-force grid does better.

    On reference-chew samples (a quadrant change, a face, the largest loads), the DeNOC's
    ``||tau_dyn||`` is no larger than at any point of a fine grid over ``(N_L, N_R)`` of
    Lagrange's family, and the sign pattern agrees with the returned forces.
    """
    s = sols["denoc", False]
    N = s.hkp_force
    r = denoc.solve(mf, chew.q, chew.qd, chew.qdd, chew.bite_force)
    signs = friction.QUADRANTS[r.quadrant]
    assert np.all(signs * N >= 0.0)
    assert len(set(r.quadrant.tolist())) >= 2  # the normal forces do change sign
    on_face = np.flatnonzero(np.any(N == 0.0, axis=1))
    assert on_face.size > 0  # the faces N_k = 0 are reached
    change = np.flatnonzero(np.diff(r.quadrant) != 0)
    picks = sorted(
        {
            int(on_face[0]),
            int(change[0]),
            int(change[0]) + 1,
            int(np.argmax(np.abs(N).max(1))),
            0,
            len(N) // 3,
            len(N) // 2,
        }
    )
    m = kinematics.ee_motion(mf, chew.q[picks], chew.qd[picks], chew.qdd[picks])
    fam = lagrange.friction_family(mf, m, chew.bite_force[picks])
    tau_dyn = (s.tau - s.tau_friction)[picks]
    best = np.linalg.norm(tau_dyn, axis=1)
    coarse = np.linspace(-20.0, 20.0, 201)
    for j, n in enumerate(picks):
        fine = np.linspace(-0.05, 0.05, 101)
        for grid in ((coarse, coarse), (N[n, 0] + fine, N[n, 1] + fine)):
            NL, NR = np.meshgrid(*grid, indexing="ij")
            pts = np.stack([NL.ravel(), NR.ravel()], -1)
            taus = fam.a[j] + pts @ fam.G[j].T + mf.hkp.friction * np.abs(pts) @ fam.H[j].T
            assert best[j] <= np.min(np.linalg.norm(taus, axis=1)) * (1 + 1e-12), n


def test_online_equals_batch_with_friction(mf, chew, sols):
    s = sols["denoc", False]
    online = OnlineInverseDynamics(mf, chew.q[0])
    tau, hkp = np.empty(6), np.empty(2)
    th, thd, thdd, f = (
        np.ascontiguousarray(a) for a in (s.theta, s.theta_d, s.theta_dd, chew.bite_force)
    )
    err_tau = err_hkp = 0.0
    for n in range(chew.n_samples):
        assert online.compute(th[n], thd[n], thdd[n], f[n], tau, hkp) == Status.OK
        err_tau = max(err_tau, np.max(np.abs(tau - s.tau[n])))
        err_hkp = max(err_hkp, np.max(np.abs(hkp - s.hkp_force[n])))
    assert err_tau <= 1e-10 * np.abs(s.tau).max()
    assert err_hkp <= 1e-10 * np.abs(s.hkp_force).max()
    r = online(th[7], thd[7], thdd[7], f[7])
    np.testing.assert_allclose(r.tau_friction, s.tau_friction[7], rtol=1e-10, atol=1e-15)


def test_weighted_with_friction(mf, chew):
    w = np.array([1.0, 2.0, 1.0, 3.0, 1.0, 0.5])
    opts = {"weights": w}
    d = rp.inverse_dynamics(mf, chew, distribution="weighted", distribution_options=opts)
    g = rp.inverse_dynamics(
        mf, chew, method="lagrange", distribution="weighted", distribution_options=opts
    )
    assert_rel(g.tau, d.tau, 1e-9, "weighted tau")
    assert_rel(g.hkp_force, d.hkp_force, 1e-9, "weighted HKP")
    # the weighted objective is no larger than at the minimum-norm forces
    mn = rp.inverse_dynamics(mf, chew)
    obj = lambda s: np.einsum("ni,i,ni->n", s.tau - s.tau_friction, w, s.tau - s.tau_friction)  # noqa: E731
    assert np.all(obj(d) <= obj(mn) * (1 + 1e-12))
    # the online call, the same
    online = OnlineInverseDynamics(
        mf, chew.q[0], distribution="weighted", distribution_options=opts
    )
    r = online(d.theta[0], d.theta_d[0], d.theta_dd[0], chew.bite_force[0])
    assert_rel(r.tau, d.tau[0], 1e-10, "online weighted")


def test_motor_friction_with_torque_limits_applies_to_delivered_torques(mech, chew):
    motor = mech.with_friction(viscous_friction=1e-3, coulomb_friction=5e-3, coulomb_velocity=0.05)
    mn = rp.inverse_dynamics(motor, chew)
    mm = rp.inverse_dynamics(motor, chew, distribution="min-max")
    # min-max minimises the largest delivered torque: never above the minimum-norm one's
    assert np.all(np.abs(mm.tau).max(1) <= np.abs(mn.tau).max(1) * (1 + 1e-12))
    # the chains still get torques that satisfy the dynamics (the change is in the null space)
    ck = kinematics.chain_kinematics(
        motor, kinematics.ee_motion(motor, chew.q, chew.qd, chew.qdd), check=False
    )
    d_tau = (mm.tau - mm.tau_friction) - (mn.tau - mn.tau_friction)
    JtT = np.einsum("nki,nk->ni", ck.J_theta1, d_tau)
    assert np.max(np.abs(JtT)) <= 1e-12 * np.abs(mn.tau).max()
    # online agrees
    online = OnlineInverseDynamics(motor, chew.q[0], distribution="min-max")
    r = online(mm.theta[3], mm.theta_d[3], mm.theta_dd[3], chew.bite_force[3])
    assert_rel(r.tau, mm.tau[3], 1e-9, "online min-max with motor friction")


def test_unsupported_combinations_say_so(mf, chew):
    with pytest.raises(rp.OptionError, match="solver='library': with friction"):
        rp.inverse_dynamics(
            mf, chew, distribution="min-max", distribution_options={"solver": "library"}
        )


def test_the_controller_models_friction_and_both_plants_do(mf, mech, chew, sols):
    """The controller models friction; both plants do (issue 25).

    The computed-torque controller's model is the online call (friction included); the lean
    plant models friction since issue 25 (tests/test_friction_simulation.py compares it with
    the Pinocchio plant).
    """
    controller = simulation.ComputedTorque(mf)
    s = sols["denoc", False]
    n = 40
    r = controller.online(s.theta[n], s.theta_d[n], s.theta_dd[n], chew.bite_force[n])
    assert_rel(r.tau, s.tau[n], 1e-9, "controller model with friction")
    assert simulation.LeanPlant(mf)._friction and not simulation.LeanPlant(mech)._friction
