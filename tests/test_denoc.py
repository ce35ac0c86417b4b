import numpy as np
import pytest
from conftest import assert_rel, central_difference, random_feasible_poses, time_derivative

import rapm_pin as rp
from rapm_pin import denoc, kinematics, lagrange
from rapm_pin.trajectory import reference_trajectory_at

T_CHECK = np.array([0.13, 0.41, 0.9, 1.37, 2.2, 3.71, 4.6])


@pytest.fixture(scope="module")
def sols(mech, traj):
    return {
        (m, cp): rp.inverse_dynamics(mech, traj, method=m, counterpart=cp)
        for m in ("denoc", "lagrange")
        for cp in (False, True)
    }


def _result(mech, t, counterpart=False, solver=denoc.solve_blocks):
    tr = reference_trajectory_at(np.atleast_1d(t))
    if counterpart:
        m = kinematics.ee_motion(mech, tr.q, tr.qd, tr.qdd)
        return solver(mech, m.x6, m.x6_d, m.x6_dd, tr.bite_force, counterpart=True)
    return solver(mech, tr.q, tr.qd, tr.qdd, tr.bite_force)


@pytest.mark.parametrize("counterpart", [False, True])
def test_fast_path_equals_the_paper_matrices(mech, traj, counterpart):
    """The body-by-body projection gives the torques of the explicit T_h, T_d blocks to 1e-12."""
    t = traj.t[::7]
    fast, ref = (
        _result(mech, t, counterpart, denoc.solve),
        _result(mech, t, counterpart, denoc.solve_blocks),
    )
    assert_rel(fast.tau, ref.tau, 1e-12, "tau")
    if not counterpart:
        assert_rel(fast.hkp_force, ref.hkp_force, 1e-12, "hkp")
        assert_rel(fast.R, ref.R, 1e-12, "R")


@pytest.mark.parametrize("counterpart", [False, True])
def test_denoc_and_lagrange_agree(sols, counterpart):
    a, b = sols[("denoc", counterpart)].tau, sols[("lagrange", counterpart)].tau
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a))


def test_hkp_forces_agree_between_methods(sols):
    a, b = sols[("denoc", False)].hkp_force, sols[("lagrange", False)].hkp_force
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a))
    assert sols[("denoc", True)].hkp_force is None


@pytest.mark.parametrize("counterpart", [False, True])
def test_against_golden(sols, golden, counterpart):
    key = "tau_6rss" if counterpart else "tau_rapm"
    assert_rel(sols[("denoc", counterpart)].tau, golden[key], 1e-10, key)
    if not counterpart:
        assert_rel(sols[("denoc", False)].hkp_force, golden["hkp_normal"], 1e-10, "hkp")
        assert sols[("denoc", False)].F == pytest.approx(float(golden["F_rapm"]), rel=1e-10)
    else:
        assert sols[("denoc", True)].F == pytest.approx(float(golden["F_6rss"]), rel=1e-10)


def test_solution_fields(sols, traj):
    s = sols[("denoc", False)]
    assert s.tau.shape == (traj.n_samples, 6) and s.hkp_force.shape == (traj.n_samples, 2)
    for name in ("theta", "theta_d", "theta_dd"):
        assert getattr(s, name).shape == (traj.n_samples, 6)
        np.testing.assert_allclose(
            getattr(s, name), getattr(sols[("lagrange", False)], name), atol=1e-12
        )
    assert s.F == pytest.approx(np.mean(np.linalg.norm(s.tau, axis=1)))
    assert s.elapsed > 0
    with pytest.raises(ValueError, match="unknown method 'newton'"):
        rp.inverse_dynamics(rp.load_mechanism(), traj, method="newton")


def test_rapm_needs_no_more_torque_than_6rss(sols, mech, traj):
    t_rapm, t_6rss = sols[("denoc", False)].tau, sols[("denoc", True)].tau
    assert np.all(np.linalg.norm(t_rapm, axis=1) <= np.linalg.norm(t_6rss, axis=1) * (1 + 1e-12))
    # the 6RSS torques also satisfy the RAPM's four equations J_theta1^T tau = R
    r = denoc.solve_blocks(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    lhs = np.einsum("nki,nk->ni", r.chains.J_theta1, t_6rss)
    assert_rel(lhs, r.R, 1e-12, "J_theta1^T tau_6RSS = R")
    assert_rel(np.einsum("nki,nk->ni", r.chains.J_theta1, r.tau), r.R, 1e-12, "J_theta1^T tau = R")


def test_power_balance(mech, traj, sols):
    """Tau . theta_d = dE/dt - f . v_bite, dE/dt from the Lagrangian model's M_q and dM_q/dq."""
    lt = lagrange.lagrange_terms(mech, traj.q, traj.qd, np.zeros_like(traj.bite_force))
    qd, qdd = traj.qd, traj.qdd
    dT = np.einsum("ni,nij,nj->n", qd, lt.M_q, qdd) + 0.5 * np.einsum(
        "ni,nijk,nj,nk->n", qd, lt.dM_q, qd, qd
    )
    dV = -np.einsum("ni,ni->n", lt.Q, qd)  # lt.Q is gravity only here
    m = kinematics.ee_motion(mech, traj.q, traj.qd)
    v_bite = np.einsum("nij,nj->ni", kinematics.point_jacobian(m, mech.end_effector.bite_point), qd)
    expected = dT + dV - np.einsum("ni,ni->n", traj.bite_force, v_bite)
    for key in (("denoc", False), ("lagrange", False), ("denoc", True)):
        s = sols[key]
        power = np.einsum("ni,ni->n", s.tau, s.theta_d)
        assert np.max(np.abs(power - expected)) <= 1e-9 * np.max(np.abs(expected)), key


def test_energy_derivative_matches_finite_difference_in_time(mech):
    """The model's dE/dt against a time difference of E = 1/2 qd^T M_q qd + V (sanity of dM_q)."""

    def energy(t):
        tr = reference_trajectory_at(t)
        lt = lagrange.lagrange_terms(mech, tr.q, tr.qd, np.zeros((len(t), 3)))
        kin = 0.5 * np.einsum("ni,nij,nj->n", tr.qd, lt.M_q, tr.qd)
        return kin, None

    kin_fd = time_derivative(lambda t: energy(t)[0], T_CHECK)
    tr = reference_trajectory_at(T_CHECK)
    lt = lagrange.lagrange_terms(mech, tr.q, tr.qd, np.zeros((len(T_CHECK), 3)))
    dT = np.einsum("ni,nij,nj->n", tr.qd, lt.M_q, tr.qdd) + 0.5 * np.einsum(
        "ni,nijk,nj,nk->n", tr.qd, lt.dM_q, tr.qd, tr.qd
    )
    assert_rel(dT, kin_fd, 1e-7, "dT/dt")


def test_mass_matrix_is_symmetric_positive_definite(mech, traj):
    lt = lagrange.lagrange_terms(mech, traj.q[::100], traj.qd[::100], traj.bite_force[::100])
    np.testing.assert_allclose(lt.M_q, np.swapaxes(lt.M_q, 1, 2), rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(lt.M_q) > 0)
    q = traj.q[[300, 1700, 4200]]
    fd = central_difference(
        lambda x: lagrange.lagrange_terms(mech, x, np.zeros_like(x), np.zeros((len(x), 3))).M_q,
        q,
        1e-5,
    )
    lt = lagrange.lagrange_terms(mech, q, np.zeros_like(q), np.zeros((3, 3)))
    assert_rel(lt.dM_q, fd, 1e-7, "dM_q/dq")


def test_dense_matrices_match_the_block_forms(mech):
    r = _result(mech, T_CHECK)
    ck = r.chains
    Th, Td = denoc.T_h(ck), ck.T_d
    t_dense = (Th @ Td @ ck.theta_d[..., None])[..., 0].reshape(-1, 13, 6)
    assert_rel(t_dense, r.twists, 1e-12, "t = T_h T_d theta_d (Eq. 23)")
    Thd = denoc.T_h_dot(mech, ck)
    td_dense = (Thd @ Td @ ck.theta_d[..., None] + Th @ Td @ ck.theta_dd[..., None])[
        ..., 0
    ].reshape(-1, 13, 6)
    assert_rel(td_dense, r.twist_rates, 1e-12, "t_dot (Eq. 24)")
    assert_rel(
        Thd, time_derivative(lambda t: denoc.T_h(_result(mech, t).chains), T_CHECK), 1e-7, "T_h_dot"
    )
    # the EE rows of Eq. (24) equal the task-space t_EE_dot used by the solver
    b = r.blocks
    t_ee_24 = np.einsum("nij,nj->ni", b.K, ck.theta_dd) + np.einsum(
        "nij,nj->ni", b.K_dot, ck.theta_d
    )
    assert_rel(t_ee_24, ck.motion.t_EE_dot, 1e-12, "EE rows of Eq. 24")
    # the NOC T = T_h T_d J_theta1 (Eq. 26) and the dense solve of Eq. (36)
    T = Th @ Td @ ck.J_theta1
    I, m = denoc.body_inertias(mech, ck)
    Mbig = denoc.block_diag_13(denoc.mass_blocks(I, m))
    Wbig = denoc.block_diag_13(denoc.angular_velocity_blocks(r.twists))
    tr = reference_trajectory_at(T_CHECK)
    wW = denoc.working_wrenches(mech, ck, tr.bite_force).reshape(-1, 78)
    t, td = r.twists.reshape(-1, 78), r.twist_rates.reshape(-1, 78)
    R_dense = np.einsum(
        "nji,nj->ni", T, (Mbig @ td[..., None] + Wbig @ Mbig @ t[..., None])[..., 0] - wW
    )
    assert_rel(R_dense, r.R, 1e-12, "R of Eq. (37)")
    tau_dense = np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(ck.J_theta1, 1, 2)), R_dense)
    assert_rel(tau_dense, r.tau, 1e-12, "Eq. (38)")


def test_end_effector_newton_euler_closes_with_hkp_and_loop_forces(mech, traj):
    r = denoc.solve_blocks(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    f_loop = denoc.loop_forces(mech, r.chains, r.tau)  # on the end effector at M_i
    ck = r.chains
    I, m = denoc.body_inertias(mech, ck)
    h_ee = denoc.inertia_wrenches(I, m, r.twists, r.twist_rates)[:, denoc.EE]
    w_ee = denoc.working_wrenches(mech, ck, traj.bite_force)[:, denoc.EE]
    w_loop = np.concatenate([np.cross(ck.r_M, f_loop).sum(1), f_loop.sum(1)], -1)
    w_hkp = np.einsum("nij,nj->ni", denoc.hkp_wrench_basis(mech, ck.motion), r.hkp_force)
    residual = h_ee - w_ee - w_loop - w_hkp
    scale = np.max(np.abs(np.concatenate([h_ee, w_ee, w_loop, w_hkp], -1)))
    assert np.max(np.abs(residual)) <= 1e-9 * scale
    # without the HKP forces it does not close: they carry real load
    assert np.max(np.abs(residual + w_hkp)) > 1e-3 * scale


def _potential_and_bite(mech, q):
    """Independent statics: potential energy and bite-point position from positions only."""
    x6 = kinematics.full_pose(mech, q)
    R = kinematics.rotation_xyz(x6[:, 3], x6[:, 4], x6[:, 5])
    p = x6[:, :3]
    theta = kinematics.inverse_kinematics(mech, q)
    g = mech.gravity
    V = -mech.end_effector.mass * p @ g
    for k, c in enumerate(mech.chains):
        Xc, Yc = c.R_C0[:, 0], c.R_C0[:, 1]
        S = c.G + c.crank_radius * (np.cos(theta[:, k, None]) * Xc + np.sin(theta[:, k, None]) * Yc)
        Mk = p + R @ c.M
        V = V - c.coupler_mass * (0.5 * (S + Mk)) @ g - c.crank_mass * (c.G @ g)
    return V, p + R @ mech.end_effector.bite_point


def test_statics_by_virtual_work(mech):
    q = random_feasible_poses(mech, 6, seed=7)
    f = np.array([[-3.0, 1.0, -18.0]]).repeat(len(q), 0) * np.linspace(0, 1, len(q))[:, None]
    h = 1e-5  # fourth-order differences: truncation and rounding both near 1e-11 here
    dV = central_difference(lambda x: _potential_and_bite(mech, x)[0], q, h)  # (N, 4)
    dP = central_difference(lambda x: _potential_and_bite(mech, x)[1], q, h)  # (N, 3, 4)
    J = central_difference(lambda x: kinematics.inverse_kinematics(mech, x), q, h)  # (N, 6, 4)
    # virtual work: tau . dtheta = dV - f . dp_bite  for every virtual dq
    rhs = dV - np.einsum("ni,nij->nj", f, dP)
    tau_vw = np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(J, 1, 2)), rhs)
    z = np.zeros_like(q)
    for method in ("denoc", "lagrange"):
        sol = rp.inverse_dynamics(
            mech,
            rp.Trajectory(t=np.arange(len(q)) * 1.0, q=q, qd=z, qdd=z, bite_force=f),
            method=method,
        )
        assert_rel(sol.tau, tau_vw, 1e-9, method)
