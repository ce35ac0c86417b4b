"""Excitation trajectories: rest at both ends, workspace margins, conditioning, the job's files."""

import json

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin.errors import OptionError
from rapm_pin.identification import base_parameters, denoc_regressor, estimate
from rapm_pin.identification.estimation import condition_number
from rapm_pin.identification.excitation import (
    FourierExcitation,
    excitation_margins,
    min_norm_torques,
    optimise_excitation,
)
from rapm_pin.identification.parameters import mechanism_parameters
from rapm_pin.identification.run import excite, read_joints_csv


@pytest.fixture(scope="module")
def base(mech):
    return base_parameters(mech)


@pytest.fixture(scope="module")
def job(mech, tmp_path_factory):
    """One short optimisation through the job (2 s, three harmonics, a few iterations)."""
    out = tmp_path_factory.mktemp("excite") / "run"
    lines = []
    report = excite(
        rp.mechanism.reference_mechanism_path(),
        out,
        duration=2.0,
        base_frequency=0.5,
        harmonics=3,
        rate=250.0,
        max_iter=8,
        progress=lines.append,
    )
    return out, report, lines


def test_series_is_at_rest_at_every_whole_period():
    """At home, ``q_d = q_dd = 0`` at 0 and whole periods for any coefficients; ``qd = dq/dt``."""
    rng = np.random.default_rng(3)
    exc = FourierExcitation.from_free(0.7, rng.normal(size=8 * (4 - 1)), 4)
    ends = np.array([0.0, 1 / 0.7, 3 / 0.7])
    q_end, qd, qdd = exc.evaluate(ends)
    np.testing.assert_allclose(q_end, 0.0, rtol=0, atol=1e-15)  # home
    scale_d = np.abs(exc.sin).sum(1) * 2 * np.pi * 0.7 * 4
    assert np.abs(qd).max() < 1e-12 * scale_d.max()
    assert np.abs(qdd).max() < 1e-12 * scale_d.max() * 2 * np.pi * 0.7 * 4
    t = np.linspace(0.1, 1.0, 7)
    h = 1e-5
    q_p, qd_p, _ = exc.evaluate(t + h)
    q_m, qd_m, _ = exc.evaluate(t - h)
    q, qd, qdd = exc.evaluate(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), qd, rtol=0, atol=1e-6 * np.abs(qd).max())
    np.testing.assert_allclose((qd_p - qd_m) / (2 * h), qdd, rtol=0, atol=1e-6 * np.abs(qdd).max())


def test_min_norm_torques_are_the_inverse_dynamics(mech, traj):
    """The torques the torque-limit margin bounds are ``rapm solve``'s (Eq. 38, every method)."""
    sub = traj.slice(0, 400)
    reg = denoc_regressor(mech, sub.q, sub.qd, sub.qdd, sub.bite_force)
    tau = min_norm_torques(reg, mechanism_parameters(mech))
    ref = rp.inverse_dynamics(mech, sub, "pinocchio").tau
    np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_excitation_job(mech, base, job, traj):
    """At rest at both ends, inside the workspace and its margins, better conditioned.

    The files read back with the project's readers; the crank motion is the inverse kinematics
    of the task motion; the reported condition number is the one ``estimate`` finds on
    torques measured along the excitation; it improves on its start (a 2 s run from home under
    the incisor does not beat the reference chew's; the 10 s default does, see the docs).
    """
    out, report, lines = job
    assert {p.name for p in out.iterdir()} == {
        "trajectory.csv",
        "joints.csv",
        "excitation.png",
        "excitation.json",
        "timing.json",
        "manifest.json",
    }
    assert json.loads((out / "excitation.json").read_text()) == report
    exc_traj = rp.read_trajectory_csv(out / "trajectory.csv")
    assert exc_traj.t[0] == 0.0 and exc_traj.t[-1] == pytest.approx(2.0)
    for k in (0, -1):
        assert np.abs(exc_traj.q[k]).max() < 1e-15  # at home
        assert np.abs(exc_traj.qd[k]).max() < 1e-12 and np.abs(exc_traj.qdd[k]).max() < 1e-10
    # the incisor never rises above its closed (home) height: the upper teeth
    incisor = mech.end_effector.incisor
    z = rp.kinematics.point_position(rp.kinematics.ee_motion(mech, exc_traj.q), incisor)[:, 2]
    assert z.max() <= z[0] + 1e-5, z.max() - z[0]  # INCISOR_TOLERANCE
    assert np.abs(exc_traj.qd).max() > 1e-3  # and it moves
    rp.trajectory.check_workspace(mech, exc_traj.q, exc_traj.t, "excitation")
    margins = excitation_margins(mech, exc_traj.q)
    assert all(np.max(v) <= 0 for v in margins.values()), {k: v.max() for k, v in margins.items()}
    t, theta, theta_d, theta_dd, _ = read_joints_csv(out / "joints.csv", mech.chain_names)
    sol = rp.inverse_dynamics(mech, exc_traj)
    np.testing.assert_allclose(theta, sol.theta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(theta_d, sol.theta_d, rtol=0, atol=1e-10)
    np.testing.assert_allclose(theta_dd, sol.theta_dd, rtol=0, atol=1e-8)
    reg = denoc_regressor(mech, exc_traj.q, exc_traj.qd, exc_traj.qdd)
    est = estimate(base, reg, sol.tau)
    assert est.condition_number == pytest.approx(report["condition_number"], rel=0.05)
    ref = rp.reference_trajectory(5.0, 200.0)
    cond_ref = condition_number(base, denoc_regressor(mech, ref.q, ref.qd, ref.qdd, ref.bite_force))
    assert report["reference_chew_condition_number"] == pytest.approx(cond_ref, rel=1e-9)
    assert report["condition_number"] < report["initial_condition_number"]
    assert any("iteration" in line for line in lines)


def test_excitation_is_deterministic(mech, base):
    """The same seed gives the same series, another seed another one (one iteration each)."""
    runs = [
        optimise_excitation(
            mech, base, duration=2.0, base_frequency=0.5, harmonics=2, max_iter=1, seed=s
        ).series.as_dict()
        for s in (4, 4, 5)
    ]
    assert runs[0] == runs[1] and runs[0] != runs[2]


def test_excitation_options_are_checked(mech, base, tmp_path):
    with pytest.raises(OptionError, match="harmonics must be an integer from 2 .* to 20"):
        optimise_excitation(mech, base, duration=2.0, harmonics=1)
    with pytest.raises(OptionError, match="harmonics must be an integer from 2 .* to 20"):
        optimise_excitation(mech, base, duration=2.0, harmonics=21)
    with pytest.raises(OptionError, match=r"duration must be a number of seconds in \(0, 3600\]"):
        optimise_excitation(mech, base, duration=-1.0)
    # before any work and any file: no optimisation, then a 1.46 TiB allocation
    with pytest.raises(OptionError, match=r"duration must be a number of seconds in \(0, 3600\]"):
        excite(rp.mechanism.reference_mechanism_path(), tmp_path / "o", duration=1e9)
    with pytest.raises(OptionError, match="more than 1e\\+07: shorten the duration"):
        excite(rp.mechanism.reference_mechanism_path(), tmp_path / "o", duration=3000, rate=1e4)
    assert not (tmp_path / "o").exists()
    with pytest.raises(OptionError, match="base frequency must be positive"):
        optimise_excitation(mech, base, duration=2.0, base_frequency=0.0)


def test_excitation_respects_torque_limits(mech, base, job):
    """Torque limits of the file bind: the inverse dynamics stays within 80 % of each limit."""
    import dataclasses

    from rapm_pin.identification.excitation import TORQUE_MARGIN

    out, _, _ = job
    exc_traj = rp.read_trajectory_csv(out / "trajectory.csv")
    free = np.abs(rp.inverse_dynamics(mech, exc_traj).tau).max()
    still = rp.Trajectory(exc_traj.t, exc_traj.q, 0 * exc_traj.qd, 0 * exc_traj.qdd)
    static = np.abs(rp.inverse_dynamics(mech, still).tau).max()
    # gravity alone takes most of this small robot's torque: 80 % of the limit halfway
    # between the static peak and the unlimited excitation's peak binds the motion
    limit = 0.5 * (free + static) / TORQUE_MARGIN
    limited = dataclasses.replace(
        mech, chains=tuple(dataclasses.replace(c, torque_limit=limit) for c in mech.chains)
    )
    exc = optimise_excitation(
        limited, base, duration=2.0, base_frequency=0.5, harmonics=3, max_iter=8
    )
    tau = rp.inverse_dynamics(limited, exc.trajectory(1000.0)).tau
    assert np.abs(tau).max() <= TORQUE_MARGIN * limit, (np.abs(tau).max(), limit)
    assert -0.1 < exc.worst_margin["torque"] <= 0  # the limit binds (the start exceeds it)
    assert np.isfinite(exc.condition_number)
