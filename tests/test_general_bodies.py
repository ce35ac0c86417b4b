"""General bodies: unbalanced cranks (full inertia tensor) and off-centre couplers (issue 17).

DeNOC (compiled kernels and the dense matrices), Lagrange and Pinocchio (through the URDF) are
independent constructions; they must agree on a mechanism the uniform-body file cannot hold, and
the identification regressor must reproduce all of them with the parameters read from the file.
"""

import numpy as np
import pinocchio as pin
import pytest
from conftest import assert_rel

import rapm_pin as rp
from rapm_pin import denoc
from rapm_pin.errors import MechanismError
from rapm_pin.identification import denoc_regressor
from rapm_pin.identification.mechanism_toml import mechanism_table, mechanism_toml
from rapm_pin.identification.parameters import mechanism_parameters
from rapm_pin.mechanism import mechanism_from_dict
from rapm_pin.online import OnlineInverseDynamics, Status


def _random_inertia(rng, size):
    R = pin.exp3(rng.normal(size=3))
    d = rng.uniform(0.3, 1.0, 3) * size
    d[2] = min(d[2], d[0] + d[1])
    return R @ np.diag(d) @ R.T


def general_table(mech, seed=3):
    """The reference file's tables with unbalanced cranks and off-centre couplers."""
    rng = np.random.default_rng(seed)
    t = mechanism_table(mech)
    for c, row in zip(mech.chains, t["chain"]):
        row["crank_com"] = (rng.normal(size=3) * 0.4 * c.crank_radius).tolist()
        row["crank_inertia"] = _random_inertia(rng, 2.0 * c.crank_inertia[2]).tolist()
        row["coupler_com"] = float(rng.uniform(0.15, 0.85) * c.coupler_length)
    return t


@pytest.fixture(scope="module")
def general(mech):
    return mechanism_from_dict(general_table(mech), source="general.toml")


@pytest.fixture(scope="module")
def sub(traj):
    idx = np.arange(0, traj.n_samples, 25)
    return rp.Trajectory(
        traj.t[idx], traj.q[idx], traj.qd[idx], traj.qdd[idx], traj.bite_force[idx]
    )


@pytest.fixture(scope="module")
def solutions(general, sub):
    return {m: rp.inverse_dynamics(general, sub, m) for m in rp.solve.METHODS}


def test_reference_file_is_unchanged(mech, golden, traj):
    """Today's file: no general bodies, the reference URDF unchanged, golden torques."""
    assert not mech.general_bodies
    ref = rp.urdf.reference_urdf_path().read_text()
    assert rp.urdf.urdf_string(mech) == ref
    tau = rp.inverse_dynamics(mech, traj, "denoc").tau
    assert_rel(tau, golden["tau_rapm"], 1e-9, "golden")


def test_general_bodies_change_the_torques(mech, general, sub):
    a = rp.inverse_dynamics(mech, sub, "denoc").tau
    b = rp.inverse_dynamics(general, sub, "denoc").tau
    assert np.abs(a - b).max() > 1e-3 * np.abs(a).max()


@pytest.mark.parametrize("method", ["lagrange", "pinocchio"])
def test_three_methods_agree(solutions, method):
    d, o = solutions["denoc"], solutions[method]
    assert_rel(o.tau, d.tau, 1e-11, f"tau {method}")
    assert_rel(o.hkp_force, d.hkp_force, 1e-11, f"hkp {method}")


def test_dense_denoc_agrees_with_the_kernels(general, sub, solutions):
    r = denoc.solve_blocks(general, sub.q, sub.qd, sub.qdd, sub.bite_force)
    assert_rel(r.tau, solutions["denoc"].tau, 1e-11, "dense tau")
    assert_rel(r.hkp_force, solutions["denoc"].hkp_force, 1e-11, "dense hkp")


def test_counterpart_agrees(general, sub):
    d = rp.inverse_dynamics(general, sub, "denoc", counterpart=True).tau
    p = rp.inverse_dynamics(general, sub, "pinocchio", counterpart=True).tau
    assert_rel(p, d, 1e-11, "6RSS tau")


def test_kernels_single_equals_batch(general, traj):
    """The online kernels (one sample at a time) give the batch kernels' torques."""
    part = rp.Trajectory(
        traj.t[:80], traj.q[:80], traj.qd[:80], traj.qdd[:80], traj.bite_force[:80]
    )
    chew = rp.inverse_dynamics(general, part, "denoc")
    online = OnlineInverseDynamics(general, part.q[0])
    tau, hkp = np.empty(6), np.empty(2)
    th, thd, thdd, f = (
        np.ascontiguousarray(a) for a in (chew.theta, chew.theta_d, chew.theta_dd, part.bite_force)
    )
    for n in range(part.n_samples):
        assert online.compute(th[n], thd[n], thdd[n], f[n], tau, hkp) == Status.OK
        assert_rel(tau, chew.tau[n], 1e-10, f"tau {n}")
        assert_rel(hkp, chew.hkp_force[n], 1e-10, f"hkp {n}")


def test_loop_forces_agree_with_pinocchio(general, sub, solutions):
    r = denoc.solve(general, sub.q, sub.qd, sub.qdd, sub.bite_force)
    assert_rel(
        solutions["pinocchio"].loop_forces,
        denoc.loop_forces(general, r.chains, r.tau),
        1e-11,
        "loop",
    )


@pytest.mark.parametrize("method", rp.solve.METHODS)
def test_regressor_reproduces_every_method(general, sub, solutions, method):
    reg = denoc_regressor(general, sub.q, sub.qd, sub.qdd, sub.bite_force)
    pred = reg.predict(mechanism_parameters(general))
    lhs = reg.project(solutions[method].tau)
    err = np.abs(pred - lhs).max() / np.abs(lhs).max()
    assert err < 1e-10, err


def test_mechanism_toml_round_trip(general, tmp_path):
    path = tmp_path / "general.toml"
    path.write_text(mechanism_toml(general))
    back = rp.load_mechanism(path)
    assert back.general_bodies
    for a, b in zip(general.chains, back.chains):
        np.testing.assert_array_equal(a.crank_com, b.crank_com)
        np.testing.assert_array_equal(a.crank_inertia, b.crank_inertia)
        assert a.coupler_com == b.coupler_com
    np.testing.assert_array_equal(mechanism_parameters(back), mechanism_parameters(general))


def test_parameters_are_the_trees(general):
    """``mechanism_parameters`` equals Pinocchio's dynamic parameters of the URDF's bodies."""
    from rapm_pin.identification import parameter_layout
    from rapm_pin.pinocchio_model import PinocchioRAPM

    model = PinocchioRAPM.from_mechanism(general).model
    lay = parameter_layout(general)
    pi = mechanism_parameters(general)
    for k, c in enumerate(general.chains):
        crank = model.inertias[model.getJointId(f"{c.name}_crank")].toDynamicParameters()
        np.testing.assert_allclose(pi[lay.crank[k]], crank, rtol=0, atol=1e-14)
        coupler = model.inertias[model.getJointId(f"{c.name}_u2")].toDynamicParameters()
        np.testing.assert_allclose(pi[lay.coupler[k]], coupler[[0, 1, 6]], rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("crank_com", [0.0, 0.0], "chain[0].crank_com: must have shape (3,)"),
        ("crank_inertia", [[1e-6, 2e-6, 0], [0, 1e-6, 0], [0, 0, 1e-6]], "must be symmetric"),
        (
            "crank_inertia",
            [[1e-6, 0, 0], [0, 1e-6, 0], [0, 0, 5e-6]],
            "violate the triangle inequality",
        ),
        ("crank_inertia", [[-1e-6, 0, 0], [0, 1e-6, 0], [0, 0, 1e-6]], "positive semi-definite"),
        ("coupler_com", -0.01, "chain[0].coupler_com: the mass centre's distance from S0"),
        ("coupler_com", 1.0, "must lie on the rod"),
        ("coupler_com", "half", "chain[0].coupler_com: must be a number"),
    ],
)
def test_bad_general_bodies_are_refused(mech, key, value, message):
    t = mechanism_table(mech)
    t["chain"][0][key] = value
    with pytest.raises(MechanismError) as err:
        mechanism_from_dict(t, source="bad.toml")
    assert message in str(err.value)


def test_balanced_keys_give_todays_results(mech, sub):
    """Explicit defaults (com at G, at L/2) give the same torques as the file without them."""
    t = mechanism_table(mech)
    for c, row in zip(mech.chains, t["chain"]):
        row["crank_com"] = [0.0, 0.0, 0.0]
        row["coupler_com"] = 0.5 * c.coupler_length
        row["crank_inertia"] = np.diag(c.crank_inertia).tolist()
    explicit = mechanism_from_dict(t, source="explicit.toml")
    assert explicit.general_bodies
    for m in ("denoc", "lagrange"):
        a = rp.inverse_dynamics(mech, sub, m).tau
        b = rp.inverse_dynamics(explicit, sub, m).tau
        assert_rel(b, a, 1e-13, m)


def test_parameters_back_to_a_file(mech, general, tmp_path):
    """``pi`` of a general mechanism, written onto the nominal file, reads back to the same."""
    from rapm_pin.identification import mechanism_with_parameters

    pi = mechanism_parameters(general)
    path = tmp_path / "identified.toml"
    path.write_text(mechanism_toml(mechanism_with_parameters(mech, pi)))
    back = rp.load_mechanism(path)
    np.testing.assert_allclose(mechanism_parameters(back), pi, rtol=1e-13, atol=1e-18)
    for a, b in zip(general.chains, back.chains):
        np.testing.assert_allclose(b.crank_com, a.crank_com, rtol=1e-13, atol=1e-18)
        assert b.coupler_com == pytest.approx(a.coupler_com, rel=1e-13)


def test_unphysical_parameters_are_refused(mech):
    from rapm_pin.identification import mechanism_with_parameters, parameter_layout

    lay = parameter_layout(mech)
    pi = mechanism_parameters(mech)
    m, L = pi[lay.coupler[0][0]], mech.coupler_length[0]
    pi[lay.coupler[0][1:]] = [2.0 * m * L, m * (2.0 * L) ** 2 + 1e-5]  # d = 2 L, I = 1e-5
    with pytest.raises(MechanismError, match="chain.0..coupler_com: the mass centre's distance"):
        mechanism_with_parameters(mech, pi)
    pi = mechanism_parameters(mech)
    pi[lay.mandible[1]] = 1e-3
    with pytest.raises(MechanismError, match="end_effector: the mass centre must be O_M"):
        mechanism_with_parameters(mech, pi)


def test_consistent_mechanism_keeps_general_bodies(mech, general, tmp_path):
    """Noise-free data of a heavier general robot, fitted from the general nominal.

    ``consistent_mechanism`` keeps the nominal's mass-centre offsets and reproduces the true
    base parameters; the written file loads with the fitted parameters.
    """
    from test_identification import fourier_trajectory

    from rapm_pin.identification import base_parameters, estimate
    from rapm_pin.identification.consistent import _parameters, _unknowns, consistent_mechanism

    t = general_table(mech)
    for row in t["chain"]:
        row["crank_mass"] *= 1.2
        row["coupler_mass"] *= 0.8
        row["crank_inertia"] = (1.1 * np.array(row["crank_inertia"])).tolist()
        row["coupler_inertia"] = (1.3 * np.array(row["coupler_inertia"])).tolist()
    true = mechanism_from_dict(t, source="true.toml")
    traj = fourier_trajectory(2.0, 500.0, seed=2, base_frequency=1.2)
    base = base_parameters(general)
    reg = denoc_regressor(general, traj.q, traj.qd, traj.qdd, traj.bite_force)
    fit = consistent_mechanism(general, estimate(base, reg, rp.inverse_dynamics(true, traj).tau))
    truth = base.values(mechanism_parameters(true))
    # 1e-9: the log-normal pull to the nominal (weight 1) against the exact-data misfit, whose
    # standard deviations are floored at STD_FLOOR, leaves ~1e-10 (measured 1.2e-10)
    assert np.abs(base.values(fit.pi) - truth).max() < 1e-9 * np.abs(truth).max()
    path = tmp_path / "identified.toml"
    path.write_text(mechanism_toml(fit.mechanism))
    loaded = rp.load_mechanism(path)
    for a, b in zip(general.chains, loaded.chains):
        np.testing.assert_array_equal(b.crank_com, a.crank_com)
        assert b.coupler_com == a.coupler_com
    np.testing.assert_allclose(
        mechanism_parameters(loaded, fit.viscous, fit.coulomb), fit.pi, rtol=1e-14, atol=1e-20
    )
    # the analytic d pi / d x with the offsets (central differences)
    x = _unknowns(general, np.full(6, 0.01), np.full(6, 0.02))
    x = x + np.random.default_rng(0).normal(size=x.size) * 0.1
    D_x = _parameters(general, x, base.layout)[1]
    h = 1e-6
    D_n = np.stack(
        [
            (
                _parameters(general, x + h * e, base.layout)[0]
                - _parameters(general, x - h * e, base.layout)[0]
            )
            / (2 * h)
            for e in np.eye(x.size)
        ],
        1,
    )
    assert np.abs(D_x - D_n).max() < 1e-8 * np.abs(D_x).max()
