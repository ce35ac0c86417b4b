"""Identification: regressors (two constructions), base parameters, estimation round trips."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import rapm_pin as rp
from rapm_pin.identification import (
    IdentificationError,
    base_parameters,
    denoc_regressor,
    estimate,
    identify,
    mechanism_parameters,
    motor_friction,
    parameter_layout,
    pinocchio_regressor,
    random_states,
    task_states_from_joints,
)
from rapm_pin.identification.consistent import (
    _general_model,
    _parameters,
    _unknowns,
    consistent_mechanism,
    consistent_parameters,
    pseudo_inertia,
)
from rapm_pin.identification.mechanism_toml import mechanism_table, mechanism_toml
from rapm_pin.identification.parameters import friction_speeds
from rapm_pin.identification.regressor_pinocchio import complete_tree_states
from rapm_pin.pinocchio_model import PinocchioRAPM, build_model

ENCODER_BITS = 17
#: Smoothing penalty of the spline through the poses from quantised encoders (1 kHz data;
#: the GCV choice over-smooths the quantised X, see ``task_states_from_encoders``).
SMOOTHING = 1e-6


# ---------------------------------------------------------------------------------------
# data generators
# ---------------------------------------------------------------------------------------
def fourier_trajectory(duration, rate, seed, base_frequency=1.0, harmonics=5):
    """A multi-sine motion of the task coordinates inside the reference workspace.

    With the reference bite force; a test excitation (the optimised one is ``rapm excite``'s).
    """
    rng = np.random.default_rng(seed)
    centre = np.array([0.0017, 0.0, 0.0, 0.09])
    amplitude = np.array([0.0019, 0.0026, 0.026, 0.095])
    t = np.linspace(0.0, duration, int(round(duration * rate)) + 1)
    w = 2 * np.pi * base_frequency * np.arange(1, harmonics + 1)
    a = rng.dirichlet(np.ones(harmonics), size=4) * amplitude[:, None]
    arg = t[:, None, None] * w + rng.uniform(0, 2 * np.pi, size=(4, harmonics))
    q = centre + np.einsum("jk,njk->nj", a, np.sin(arg))
    qd = np.einsum("jk,njk->nj", a * w, np.cos(arg))
    qdd = -np.einsum("jk,njk->nj", a * w**2, np.sin(arg))
    return rp.Trajectory(t, q, qd, qdd, rp.trajectory.reference_bite_force(t))


def perturbed_mechanism(mech, seed, spread=0.3):
    """The "true" robot: every inertial value of ``mech`` scaled by ``1 +- spread``.

    Balanced cranks and uniform rods stay so: the file format holds only those.
    """
    rng = np.random.default_rng(seed)

    def f(n=None):
        return 1.0 + rng.uniform(-spread, spread, n)

    chains = []
    for c in mech.chains:
        Ic = np.sort(np.asarray(c.crank_inertia) * f(3))
        Ic[2] = min(Ic[2], 0.95 * (Ic[0] + Ic[1]))  # strictly inside the triangle inequality
        It = c.coupler_inertia[1] * f()
        chains.append(
            dataclasses.replace(
                c,
                crank_mass=c.crank_mass * f(),
                crank_inertia=Ic,
                coupler_mass=c.coupler_mass * f(),
                coupler_inertia=np.array([0.0, It, It]),
            )
        )
    ee = mech.end_effector
    # scale the second moment of the mass Sigma = tr(I)/2 E - I by congruence: it stays
    # positive definite, so I = tr(Sigma) E - Sigma satisfies the triangle inequality
    I0 = np.asarray(ee.com_inertia)
    D = np.diag(f(3))
    Sigma = D @ (0.5 * np.trace(I0) * np.eye(3) - I0) @ D
    I = np.trace(Sigma) * np.eye(3) - Sigma
    ee = dataclasses.replace(ee, mass=ee.mass * f(), com_inertia=I)
    return dataclasses.replace(mech, chains=tuple(chains), end_effector=ee)


TRUE_VISCOUS = np.array([3e-3, 4e-3, 2e-3, 5e-3, 3.5e-3, 2.5e-3])  # N*m*s/rad
TRUE_COULOMB = np.array([4e-3, 3e-3, 5e-3, 2e-3, 2.5e-3, 4.5e-3])  # N*m


def measured_torques(true_mech, traj):
    """Torques of the true robot on ``traj``: rigid-body inverse dynamics plus motor friction."""
    sol = rp.inverse_dynamics(true_mech, traj)
    w = friction_speeds(true_mech)
    return sol.tau + motor_friction(sol.theta_d, TRUE_VISCOUS, TRUE_COULOMB, w), sol


@pytest.fixture(scope="module")
def base(mech):
    return base_parameters(mech)


@pytest.fixture(scope="module")
def truth(mech, base):
    true_mech = perturbed_mechanism(mech, seed=11)
    pi = mechanism_parameters(true_mech, TRUE_VISCOUS, TRUE_COULOMB)
    return true_mech, pi, base.values(pi)


@pytest.fixture(scope="module")
def fit_data(mech, truth):
    traj = fourier_trajectory(3.0, 1000.0, seed=2, base_frequency=1.2)
    tau, sol = measured_torques(truth[0], traj)
    return traj, tau, sol


# ---------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------
def test_parameters_are_pinocchios_dynamic_parameters(mech):
    """The nominal ``pi`` is ``toDynamicParameters`` of the URDF tree's bodies.

    Body frames: crank at G_i, coupler at S_i, mandible at O_M.
    """
    lay = parameter_layout(mech)
    pi = mechanism_parameters(mech, 0.1, 0.2)
    model = build_model(mech)
    dyn = lambda joint: model.inertias[model.getJointId(joint)].toDynamicParameters()  # noqa: E731
    for k, c in enumerate(mech.chains):
        np.testing.assert_allclose(pi[lay.crank[k]], dyn(f"{c.name}_crank"), rtol=1e-14, atol=1e-20)
        p = dyn(f"{c.name}_u2")
        np.testing.assert_allclose(pi[lay.coupler[k]], p[[0, 1, 6]], rtol=1e-14)
        assert p[9] == pytest.approx(p[6], rel=1e-14)  # I_yy = I_zz: the one transverse moment
        np.testing.assert_array_equal(p[[2, 3, 4, 5, 7, 8]], 0.0)  # the fixed ones
    np.testing.assert_allclose(pi[lay.mandible], dyn("RZ"), rtol=1e-14)
    np.testing.assert_array_equal(pi[lay.viscous], 0.1)
    np.testing.assert_array_equal(pi[lay.coulomb], 0.2)
    assert lay.names[lay.crank[0, 9]] == f"{mech.chains[0].name}.crank.I_zz"
    assert lay.index("mandible.mc_x") == lay.mandible[1]
    assert lay.size == 100


# ---------------------------------------------------------------------------------------
# regressors
# ---------------------------------------------------------------------------------------
def _states_with_bite(mech, traj):
    """Random consistent states and samples of the reference chew, with bite forces."""
    q, qd, qdd = random_states(mech, 30, seed=3)
    f = np.random.default_rng(4).normal(size=(30, 3)) * 10.0
    sl = slice(0, traj.n_samples, 250)
    return (
        np.vstack([q, traj.q[sl]]),
        np.vstack([qd, traj.qd[sl]]),
        np.vstack([qdd, traj.qdd[sl]]),
        np.vstack([f, traj.bite_force[sl]]),
    )


def test_two_regressors_agree(mech, traj):
    """DeNOC and Pinocchio regressors agree on every parameter column.

    DeNOC: Newton-Euler per body, kinematics of this package. Pinocchio: the joint-torque
    regressor of the tree through the constraint null space.
    """
    lay = parameter_layout(mech)
    q, qd, qdd, f = _states_with_bite(mech, traj)
    a = denoc_regressor(mech, q, qd, qdd, f)
    b = pinocchio_regressor(mech, q, qd, qdd, f)
    Ya, Yb = a.Y * lay.scale, b.Y * lay.scale  # columns compared at their parameters' sizes
    err = np.abs(Ya - Yb).max() / np.abs(Ya).max()
    assert err < 1e-10, err
    np.testing.assert_allclose(b.known, a.known, rtol=0, atol=1e-10 * np.abs(a.known).max())
    np.testing.assert_allclose(
        b.J_theta1, a.J_theta1, rtol=0, atol=1e-10 * np.abs(a.J_theta1).max()
    )


@pytest.mark.parametrize("method", rp.solve.METHODS)
def test_regressor_reproduces_every_method(mech, traj, golden, method):
    """``Y pi_nominal + known = J_theta1^T tau`` of each method on the reference chew.

    And of the golden data (an independent implementation).
    """
    idx = np.arange(0, traj.n_samples, 10)
    sub = rp.Trajectory(traj.t[idx], traj.q[idx], traj.qd[idx], traj.qdd[idx], traj.bite_force[idx])
    reg = denoc_regressor(mech, sub.q, sub.qd, sub.qdd, sub.bite_force)
    pred = reg.predict(mechanism_parameters(mech))
    lhs = reg.project(rp.inverse_dynamics(mech, sub, method).tau)
    err = np.abs(pred - lhs).max() / np.abs(lhs).max()
    assert err < 1e-10, err
    gold = reg.project(golden["tau_rapm"][idx])
    assert np.abs(pred - gold).max() / np.abs(gold).max() < 1e-9


def test_regressor_holds_general_bodies(mech, traj):
    """Bodies the mechanism file cannot hold: DeNOC ``Y pi`` equals the tree's ``rnea``.

    Unbalanced cranks with a full inertia tensor, couplers with the mass centre anywhere on
    the axis, a general mandible: Pinocchio's ``rnea`` on the tree, projected.
    """
    rng = np.random.default_rng(7)
    lay = parameter_layout(mech)
    q, qd, qdd, f = _states_with_bite(mech, traj)
    st = complete_tree_states(PinocchioRAPM.from_mechanism(mech), q, qd, qdd)
    model = pin.Model(st.model)
    pi = np.zeros(lay.size)
    for k, c in enumerate(mech.chains):
        crank = pin.Inertia(0.02, rng.normal(size=3) * 0.01, _random_inertia(rng, 1e-5))
        model.inertias[model.getJointId(f"{c.name}_crank")] = crank
        pi[lay.crank[k]] = crank.toDynamicParameters()
        m, x = 0.015, rng.uniform(0.1, 0.9) * c.coupler_length
        I_t = m * x**2 + rng.uniform(1e-6, 5e-6)  # a rod about S: transverse moment only
        model.inertias[model.getJointId(f"{c.name}_u2")] = pin.Inertia.FromDynamicParameters(
            np.array([m, m * x, 0, 0, 0, 0, I_t, 0, 0, I_t])
        )
        pi[lay.coupler[k]] = [m, m * x, I_t]
    ee = pin.Inertia(0.3, rng.normal(size=3) * 0.01, _random_inertia(rng, 5e-4))
    model.inertias[model.getJointId("RZ")] = ee
    pi[lay.mandible] = ee.toDynamicParameters()
    reg = denoc_regressor(mech, q, qd, qdd, f)
    data = model.createData()
    ref = np.empty((q.shape[0], 4))
    for n in range(q.shape[0]):
        pin.computeJointJacobians(model, data, st.q[n])
        pin.updateFramePlacements(model, data)
        J_bite = pin.getFrameJacobian(model, data, st.bite_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        b = pin.rnea(model, data, st.q[n], st.v[n], st.a[n]) - J_bite.T @ f[n]
        ref[n] = st.null_space[n].T @ b
    err = np.abs(reg.predict(pi) - ref).max() / np.abs(ref).max()
    assert err < 1e-10, err


def _random_inertia(rng, size):
    """A random physically consistent rotational inertia about the mass centre."""
    R = pin.exp3(rng.normal(size=3))
    d = rng.uniform(0.3, 1.0, 3) * size
    d[2] = min(d[2], d[0] + d[1])
    return R @ np.diag(d) @ R.T


def test_friction_columns(mech, fit_data):
    """With motor friction added to the torques, ``Y pi`` with ``b, c`` still balances them."""
    traj, tau, sol = fit_data
    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    tau_rigid = tau - motor_friction(sol.theta_d, TRUE_VISCOUS, TRUE_COULOMB, friction_speeds(mech))
    nominal = mechanism_parameters(mech)
    with_friction = mechanism_parameters(mech, TRUE_VISCOUS, TRUE_COULOMB)
    rigid = rp.inverse_dynamics(mech, traj).tau
    lhs = reg.project(rigid + (tau - tau_rigid))
    np.testing.assert_allclose(
        reg.predict(with_friction), lhs, rtol=0, atol=1e-10 * np.abs(lhs).max()
    )
    assert np.abs(reg.predict(nominal) - lhs).max() > 1e-3 * np.abs(lhs).max()  # friction is seen


# ---------------------------------------------------------------------------------------
# base parameters
# ---------------------------------------------------------------------------------------
def test_base_parameters(mech, base):
    """42 base parameters on the reference mechanism, with the groupings of the physics."""
    lay = base.layout
    assert base.size == 42
    # a wide gap in the pivoted QR's diagonal: the rank does not depend on the tolerance
    assert base.rank_ratios[base.size - 1] > 1e-4 and base.rank_ratios[base.size] < 1e-12
    g = mech.gravity / np.linalg.norm(mech.gravity)
    P = base.matrix
    row = {name: P[k] for k, name in enumerate(base.names)}
    for c in mech.chains:
        n, r, L = c.name, c.crank_radius, c.coupler_length
        # the coupler is two point masses m_S = m - mc_x/L at S_i, m_M = mc_x/L at M_i and a
        # transverse moment I_t - L mc_x: m_S joins the crank, m_M the mandible
        expected = {
            f"{n}.crank.I_zz": 1.0,
            f"{n}.coupler.m": r**2,
            f"{n}.coupler.mc_x": -(r**2) / L,
        }
        _assert_row(lay, row[f"{n}.crank.I_zz"], expected)
        _assert_row(
            lay, row[f"{n}.coupler.I_t"], {f"{n}.coupler.I_t": 1.0, f"{n}.coupler.mc_x": -L}
        )
        for k in ("m", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz"):  # the shaft is fixed
            assert lay.index(f"{n}.crank.{k}") in base.unused
        vertical = np.linalg.norm(np.cross(c.axis, g)) < 1e-12
        for k in ("mc_x", "mc_y"):  # felt through gravity only, unless the shaft is vertical
            assert (lay.index(f"{n}.crank.{k}") in base.unused) == vertical
        assert f"{n}.b" in base.names and f"{n}.c" in base.names
    _assert_row(
        lay,
        row["mandible.m"],
        {"mandible.m": 1.0}
        | {f"{c.name}.coupler.mc_x": 1.0 / c.coupler_length for c in mech.chains},
    )
    assert "masseter_L.crank.I_zz + 0.000625 masseter_L.coupler.m" in base.expressions()[2]
    assert base.describe().startswith("42 base parameters (of 100):")


def _assert_row(lay, row, expected):
    want = np.zeros(lay.size)
    for name, v in expected.items():
        want[lay.index(name)] = v
    np.testing.assert_allclose(row, want, rtol=1e-9, atol=1e-12)


def test_base_regressor_reproduces_the_full_one(mech, base):
    """``Y pi = Y_b beta`` on states not used to find the base, for any ``pi``."""
    q, qd, qdd = random_states(mech, 40, seed=99)
    reg = denoc_regressor(mech, q, qd, qdd)
    pi = base.layout.scale * np.random.default_rng(5).normal(size=base.layout.size)
    full = reg.Y @ pi
    assert np.abs(full - base.regressor(reg.Y) @ base.values(pi)).max() < 1e-12 * np.abs(full).max()


# ---------------------------------------------------------------------------------------
# estimation
# ---------------------------------------------------------------------------------------
def test_noise_free_recovery(mech, base, truth, fit_data):
    """Exact states and torques of a robot 30 % off the nominal: the true base parameters."""
    traj, tau, _ = fit_data
    for build in (denoc_regressor, pinocchio_regressor):
        n = traj.n_samples if build is denoc_regressor else 400
        reg = build(mech, traj.q[:n], traj.qd[:n], traj.qdd[:n], traj.bite_force[:n])
        est = estimate(base, reg, tau[:n])
        err = est.relative_errors(truth[2]).max()
        assert err < 1e-8, (build.__name__, err)
        assert est.residual_rms.max() < 1e-10 * np.abs(tau).max()


def test_torque_noise_within_three_standard_deviations(mech, base, truth, fit_data):
    """Torque noise of 1 % of the torque scale, exact states: within 3 standard deviations.

    Every base parameter within 3 standard deviations, the normalised errors of unit variance
    (the deviations are honest), the noise level and the per-motor residual recovered.
    """
    traj, tau, _ = fit_data
    sigma = 0.01 * np.abs(tau).max()
    noisy = tau + np.random.default_rng(21).normal(size=tau.shape) * sigma
    est_reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    est = estimate(base, est_reg, noisy)
    z = (est.values - truth[2]) / est.std
    assert np.abs(z).max() < 3.0, np.abs(z).max()
    assert 0.3 < np.mean(z**2) < 2.5, np.mean(z**2)  # 0.65..1.9 over ten noise draws
    assert est.sigma == pytest.approx(sigma, rel=0.05)
    # four of six torque directions reach the model: per motor, the residual RMS is sigma times
    # the root of the mean diagonal of the projector J_theta1 (J_theta1^T J_theta1)^-1 J_theta1^T
    J = est_reg.J_theta1
    proj = np.einsum("nki,nij,nkj->nk", J, np.linalg.inv(np.swapaxes(J, 1, 2) @ J), J)
    np.testing.assert_allclose(est.residual_rms, sigma * np.sqrt(proj.mean(0)), rtol=0.05)


def test_quantised_encoders_predict_a_held_out_motion(mech, base, truth, fit_data):
    """17-bit encoders and 1 % torque noise: a held-out motion predicted.

    States by forward kinematics and a smoothing spline. The projected torques of another
    motion within 2 % of their scale, their motion-dependent part within 5 % of its own; the
    nominal model is far off.
    """
    traj, tau, sol = fit_data
    step = 2 * np.pi / 2**ENCODER_BITS
    theta = np.round(sol.theta / step) * step
    noisy = tau + np.random.default_rng(22).normal(size=tau.shape) * 0.01 * np.abs(tau).max()
    # the spline's first and last 0.1 s (natural end conditions) are biased: trimmed
    est, _ = identify(
        mech, base, traj.t, theta, noisy, bite_force=traj.bite_force, smoothing=SMOOTHING, trim=100
    )

    held = fourier_trajectory(2.0, 500.0, seed=0, base_frequency=0.8, harmonics=4)
    tau_h, _ = measured_torques(truth[0], held)
    rh = denoc_regressor(mech, held.q, held.qd, held.qdd, held.bite_force)
    static = denoc_regressor(mech, held.q, 0 * held.qd, 0 * held.qdd, held.bite_force)
    measured = rh.project(tau_h)
    moving = measured - static.predict(truth[1])
    pred, pred_moving = est.predict(rh), est.predict(rh) - est.predict(static)
    err = np.abs(pred - measured).max() / np.abs(measured).max()
    err_moving = np.abs(pred_moving - moving).max() / np.abs(moving).max()
    nominal = rh.predict(mechanism_parameters(mech))
    nominal_moving = nominal - static.predict(mechanism_parameters(mech))
    err_nominal = np.abs(nominal - measured).max() / np.abs(measured).max()
    err_nominal_moving = np.abs(nominal_moving - moving).max() / np.abs(moving).max()
    assert err < 0.02, err
    assert err_moving < 0.05, err_moving
    assert err_nominal > 5 * err and err_nominal_moving > 5 * err_moving, (
        err_nominal,
        err_nominal_moving,
    )


def test_identify_from_measured_joint_rates(mech, base, truth, fit_data):
    """Exact crank angles, rates and accelerations (no task states given): the truth."""
    traj, tau, sol = fit_data
    est, reg = identify(
        mech,
        base,
        traj.t,
        sol.theta,
        tau,
        bite_force=traj.bite_force,
        theta_d=sol.theta_d,
        theta_dd=sol.theta_dd,
    )
    assert est.relative_errors(truth[2]).max() < 1e-8
    assert reg.n_samples == traj.n_samples


def test_task_states_from_joints(mech, fit_data):
    """Crank angles, rates and accelerations back to the task motion (FK + least squares)."""
    traj, _, sol = fit_data
    q, qd, qdd = task_states_from_joints(
        mech, sol.theta[::20], sol.theta_d[::20], sol.theta_dd[::20]
    )
    np.testing.assert_allclose(q, traj.q[::20], rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, traj.qd[::20], rtol=0, atol=1e-10 * np.abs(traj.qd).max())
    np.testing.assert_allclose(qdd, traj.qdd[::20], rtol=0, atol=1e-9 * np.abs(traj.qdd).max())


def test_bad_measurements_are_refused(mech, base, fit_data):
    traj, tau, _ = fit_data
    reg = denoc_regressor(mech, traj.q[:200], traj.qd[:200], traj.qdd[:200], traj.bite_force[:200])
    with pytest.raises(
        IdentificationError,
        match=r"torques must have shape \(200, 6\) to match the motion, got \(199, 6\)",
    ):
        estimate(base, reg, tau[:199])
    bad = tau[:200].copy()
    bad[17, 2] = np.nan
    with pytest.raises(IdentificationError, match="torques: sample 17 is not finite"):
        estimate(base, reg, bad)
    few = denoc_regressor(mech, traj.q[:10], traj.qd[:10], traj.qdd[:10])
    with pytest.raises(
        IdentificationError, match="10 samples give 40 equations for 42 base parameters"
    ):
        estimate(base, few, tau[:10])
    t, th = traj.t[:100], np.zeros((100, 6))
    with pytest.raises(
        IdentificationError, match=r"theta must have shape \(100, 6\), got \(99, 6\)"
    ):
        identify(mech, base, t, th[:99], tau[:100])
    with pytest.raises(IdentificationError, match="give both theta_d and theta_dd, or neither"):
        identify(mech, base, t, th, tau[:100], theta_d=th)
    with pytest.raises(IdentificationError, match="trim = 50 leaves no samples of 100"):
        identify(mech, base, t, th, tau[:100], smoothing=0.0, trim=50)
    # standing still: nothing but gravity is excited
    still = denoc_regressor(mech, traj.q[:200], 0 * traj.qd[:200], 0 * traj.qdd[:200])
    with pytest.raises(IdentificationError, match="the motion does not excite the base parameters"):
        estimate(base, still, tau[:200])


# ---------------------------------------------------------------------------------------
# a physically consistent mechanism from the base parameters
# ---------------------------------------------------------------------------------------
def test_consistent_parametrisation_jacobian(mech, base):
    """The analytic ``d pi / d x`` of the physical parametrisation (central differences)."""
    x = _unknowns(mech, np.full(6, 0.01), np.full(6, 0.02))
    x = x + np.random.default_rng(0).normal(size=x.size) * 0.1
    D = _parameters(mech, x, base.layout)[1]
    h = 1e-6
    Dn = np.stack(
        [
            (
                _parameters(mech, x + h * e, base.layout)[0]
                - _parameters(mech, x - h * e, base.layout)[0]
            )
            / (2 * h)
            for e in np.eye(x.size)
        ],
        1,
    )
    assert np.abs(D - Dn).max() < 1e-8 * np.abs(D).max()


def test_consistent_mechanism_from_exact_data(mech, base, truth, fit_data, tmp_path):
    """Noise-free data of a physical robot: a mechanism file with its base parameters.

    The parameters the dynamics never sees are kept at the nominal; the file loads and
    gives the robot's projected torques.
    """
    traj, tau, _ = fit_data
    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    fit = consistent_mechanism(mech, estimate(base, reg, tau))
    assert fit.success
    rel = np.abs(base.values(fit.pi) - truth[2]) / np.maximum(np.abs(truth[2]), base.scale)
    assert rel.max() < 1e-9, rel.max()
    np.testing.assert_allclose(fit.viscous, TRUE_VISCOUS, rtol=1e-9)
    np.testing.assert_allclose(fit.coulomb, TRUE_COULOMB, rtol=1e-9)
    # a crank's mass does not enter the dynamics (its shaft is fixed): it stays at the nominal
    np.testing.assert_allclose(
        [c.crank_mass for c in fit.mechanism.chains], mech.crank_mass, rtol=1e-6
    )
    path = tmp_path / "identified.toml"
    path.write_text(mechanism_toml(fit.mechanism, header="identified"))
    loaded = rp.load_mechanism(path)  # the file validation accepts it
    np.testing.assert_array_equal(mechanism_parameters(loaded, fit.viscous, fit.coulomb), fit.pi)
    # and every method on it gives the robot's torques (projected)
    sub = traj.slice(0, 300)
    tau_fit = rp.inverse_dynamics(loaded, sub, "pinocchio").tau
    tau_fit = tau_fit + motor_friction(
        reg.theta_d[:300], fit.viscous, fit.coulomb, friction_speeds(mech)
    )
    P = reg.project(tau)[:300]
    np.testing.assert_allclose(
        np.einsum("nki,nk->ni", reg.J_theta1[:300], tau_fit), P, rtol=0, atol=1e-8 * np.abs(P).max()
    )


def test_consistent_mechanism_from_noisy_data(mech, base, truth, fit_data):
    """1 % torque noise: the base parameters matched within their deviations, physical bodies."""
    traj, tau, _ = fit_data
    noisy = tau + np.random.default_rng(23).normal(size=tau.shape) * 0.01 * np.abs(tau).max()
    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    est = estimate(base, reg, noisy)
    fit = consistent_mechanism(mech, est)
    assert fit.success
    assert np.abs(fit.base_residual).max() < 3.0
    rp.mechanism.mechanism_from_dict(mechanism_table(fit.mechanism))  # validation passes
    assert np.all(fit.viscous >= 0) and np.all(fit.coulomb >= 0)
    held = fourier_trajectory(2.0, 500.0, seed=0, base_frequency=0.8, harmonics=4)
    tau_h, _ = measured_torques(truth[0], held)
    rh = denoc_regressor(mech, held.q, held.qd, held.qdd, held.bite_force)
    measured = rh.project(tau_h)
    assert np.abs(rh.predict(fit.pi) - measured).max() < 0.02 * np.abs(measured).max()


def test_mechanism_toml_round_trip(mech, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(mechanism_toml(mech))
    back = rp.load_mechanism(path)
    assert mechanism_table(back) == mechanism_table(mech)  # every value, bit for bit
    assert back.torque_limits is None or np.array_equal(back.torque_limits, mech.torque_limits)
    bad = dataclasses.replace(mech, gravity=np.array([0.0, 0.0, np.nan]))
    with pytest.raises(ValueError, match="cannot write the non-finite number nan to TOML"):
        mechanism_toml(bad)


def test_plots(mech, base, truth, fit_data, tmp_path):
    from rapm_pin.identification.plots import plot_base_parameters, plot_projected_torques

    traj, tau, _ = fit_data
    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    est = estimate(base, reg, tau + 1e-3 * np.random.default_rng(0).normal(size=tau.shape))
    p1 = plot_projected_torques(
        tmp_path / "torques.png",
        traj.t,
        reg.project(tau),
        est.predict(reg),
        reg.predict(mechanism_parameters(mech)),
    )
    p2 = plot_base_parameters(tmp_path / "base.png", est, truth[2])
    for p in (p1, p2):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_regressors_refuse_poses_outside_the_workspace(mech):
    q = np.array([[0.001, 0.0, 0.0, 0.05], [0.03, 0.0, 0.0, 0.0]])  # the second: out of reach
    z = np.zeros_like(q)
    msgs = []
    for build in (denoc_regressor, pinocchio_regressor):
        with pytest.raises(
            rp.WorkspaceError, match="sample 1: chain temporalis_L: no real crank"
        ) as info:
            build(mech, q, z, z)
        msgs.append(str(info.value))
    assert msgs[0] == msgs[1]


def _general_truth(mech, rng):
    """Parameters of physical bodies the mechanism file cannot hold (as a robot would have)."""
    lay = parameter_layout(mech)
    pi = mechanism_parameters(mech, TRUE_VISCOUS, TRUE_COULOMB)
    for k, c in enumerate(mech.chains):
        crank = pin.Inertia(
            0.02 * rng.uniform(0.7, 1.3), rng.normal(size=3) * 0.005, _random_inertia(rng, 1e-5)
        )
        pi[lay.crank[k]] = crank.toDynamicParameters()
        m, x = 0.015 * rng.uniform(0.7, 1.3), rng.uniform(0.3, 0.7) * c.coupler_length
        pi[lay.coupler[k]] = [m, m * x, m * x**2 + rng.uniform(1e-6, 5e-6)]
    ee = pin.Inertia(
        0.3 * rng.uniform(0.7, 1.3), rng.normal(size=3) * 0.003, _random_inertia(rng, 5e-4)
    )
    pi[lay.mandible] = ee.toDynamicParameters()
    return pi


def test_general_parametrisation_jacobian(mech):
    lay = parameter_layout(mech)
    x0, _, _, params = _general_model(lay, mechanism_parameters(mech, 0.01, 0.02))
    x = x0 + np.random.default_rng(1).normal(size=x0.size) * 0.1
    D = params(x)[1]
    h = 1e-6
    Dn = np.stack(
        [(params(x + h * e)[0] - params(x - h * e)[0]) / (2 * h) for e in np.eye(x.size)], 1
    )
    assert np.abs(D - Dn).max() < 1e-8 * np.abs(D).max()


def test_consistent_general_parameters(mech, base, fit_data):
    """General bodies, exact data: a physical full parameter set with the base parameters.

    The robot has unbalanced cranks, off-centre couplers and an offset mandible mass centre
    (torques: the minimum-norm ones of its projected dynamics); every pseudo-inertia of the
    fit is positive definite.
    """
    traj = fit_data[0]
    lay = base.layout
    pi_true = _general_truth(mech, np.random.default_rng(8))
    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    J = reg.J_theta1
    rhs = reg.predict(pi_true)[..., None]
    tau = np.einsum("nkj,nj->nk", J, np.linalg.solve(np.swapaxes(J, 1, 2) @ J, rhs)[..., 0])
    fit = consistent_parameters(estimate(base, reg, tau), mechanism_parameters(mech))
    truth = base.values(pi_true)
    rel = np.abs(base.values(fit.pi) - truth) / np.maximum(np.abs(truth), base.scale)
    assert rel.max() < 1e-8, rel.max()
    for idx in [*lay.crank, lay.mandible]:
        assert np.linalg.eigvalsh(pseudo_inertia(fit.pi[idx]))[0] > 0
    for idx in lay.coupler:  # [[I_t, mc_x], [mc_x, m]]
        m, h, I_t = fit.pi[idx]
        assert m > 0 and m * I_t - h * h > 0
    assert np.all(fit.pi[lay.viscous] >= 0) and np.all(fit.pi[lay.coulomb] >= 0)
