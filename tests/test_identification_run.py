"""The identification job through files: round trip, validation, one-line errors."""

import json

import numpy as np
import pytest
from test_identification import (
    ENCODER_BITS,
    TRUE_COULOMB,
    TRUE_VISCOUS,
    fourier_trajectory,
    measured_torques,
    perturbed_mechanism,
)

import rapm_pin as rp
from rapm_pin import kinematics, simulation
from rapm_pin.errors import IdentificationError, RapmError, TrajectoryError
from rapm_pin.identification import (
    base_parameters,
    denoc_regressor,
    mechanism_parameters,
    motor_friction,
)
from rapm_pin.identification.parameters import friction_speeds
from rapm_pin.identification.run import identify_files
from rapm_pin.io import write_csv
from rapm_pin.outputs import joints_table


def _write_measurements(folder, mech, traj, theta, tau, sol=None, bite=True):
    """joints.csv (angles only, or with rates when ``sol``), torques.csv, bite.csv."""
    folder.mkdir(parents=True, exist_ok=True)
    names = mech.chain_names
    if sol is None:
        write_csv(folder / "joints.csv", ["t", *[f"theta_{n}" for n in names]], [traj.t, theta])
    else:
        write_csv(
            folder / "joints.csv", *joints_table(names, traj.t, theta, sol.theta_d, sol.theta_dd)
        )
    write_csv(folder / "torques.csv", ["t", *names], [traj.t, tau])
    if bite:
        write_csv(folder / "bite.csv", ["t", "Fx", "Fy", "Fz"], [traj.t, traj.bite_force])
    return folder


@pytest.fixture(scope="module")
def files(mech, tmp_path_factory):
    """A "true" robot 30 % off the nominal, 17-bit encoders, 1 % torque noise; a held-out motion."""
    root = tmp_path_factory.mktemp("identify")
    true_mech = perturbed_mechanism(mech, seed=11)
    traj = fourier_trajectory(3.0, 1000.0, seed=2, base_frequency=1.2)
    tau, sol = measured_torques(true_mech, traj)
    _write_measurements(root / "exact", mech, traj, sol.theta, tau, sol=sol)
    step = 2 * np.pi / 2**ENCODER_BITS
    theta = np.round(sol.theta / step) * step
    noisy = tau + np.random.default_rng(22).normal(size=tau.shape) * 0.01 * np.abs(tau).max()
    fit = _write_measurements(root / "fit", mech, traj, theta, noisy)
    held = fourier_trajectory(2.0, 500.0, seed=0, base_frequency=0.8, harmonics=4)
    tau_h, sol_h = measured_torques(true_mech, held)
    val = _write_measurements(root / "val", mech, held, sol_h.theta, tau_h, sol=sol_h)
    return root, true_mech, traj, held, tau_h, fit, val


@pytest.fixture(scope="module")
def job(files):
    root, *_, fit, val = files
    out = root / "out"
    lines = []
    report = identify_files(
        rp.mechanism.reference_mechanism_path(),
        fit / "joints.csv",
        fit / "torques.csv",
        out,
        bite=fit / "bite.csv",
        validate=(val / "joints.csv", val / "torques.csv", val / "bite.csv"),
        progress=lines.append,
    )
    return out, report, lines


def test_identify_round_trip(mech, files, job):
    """identified.toml loads; its torques on the held-out motion within the issue's bounds.

    Projected torques within 2 % of their scale, their motion-dependent part within 5 % of its
    own (by the file's inverse dynamics plus the identified motor friction, independently of
    the job's own prediction); the nominal model is far off.
    """
    _, true_mech, _, held, tau_h, _, _ = files
    out, report, lines = job
    assert {p.name for p in out.iterdir()} == {
        "identified.toml",
        "identification.json",
        "projected_torques.png",
        "base_parameters.png",
        "validation.png",
        "timing.json",
        "manifest.json",
    }
    assert json.loads((out / "identification.json").read_text()) == report
    assert report["n_base_parameters"] == 42 and len(report["base_parameters"]) == 42
    assert report["measurements"]["rates"] == "spline"
    assert report["consistent_fit"]["success"]
    assert set(report["residual_rms"]) == set(mech.chain_names)
    identified = rp.load_mechanism(out / "identified.toml")
    names = mech.chain_names
    b = np.array([report["motor_friction"]["viscous"][n] for n in names])
    c = np.array([report["motor_friction"]["coulomb"][n] for n in names])
    w = friction_speeds(mech)

    def projected(m, traj, friction):
        sol = rp.inverse_dynamics(m, traj, "lagrange")
        tau = sol.tau + (motor_friction(sol.theta_d, *friction, w) if friction else 0.0)
        J = denoc_regressor(mech, traj.q, traj.qd, traj.qdd).J_theta1
        return np.einsum("nki,nk->ni", J, tau)

    still = rp.Trajectory(held.t, held.q, 0 * held.qd, 0 * held.qdd, held.bite_force)
    J = denoc_regressor(mech, held.q, held.qd, held.qdd).J_theta1
    measured = np.einsum("nki,nk->ni", J, tau_h)
    moving = measured - projected(true_mech, still, None)
    # the file holds the identified motor friction: its inverse dynamics delivers it
    np.testing.assert_allclose(identified.viscous_friction, np.maximum(b, 0.0), rtol=1e-12)
    np.testing.assert_allclose(identified.coulomb_friction, np.maximum(c, 0.0), rtol=1e-12)
    np.testing.assert_allclose(identified.coulomb_velocity, w, rtol=1e-12)
    pred = projected(identified, held, None)
    pred_moving = pred - projected(identified, still, None)
    err = np.abs(pred - measured).max() / np.abs(measured).max()
    err_moving = np.abs(pred_moving - moving).max() / np.abs(moving).max()
    nominal = projected(mech, held, None)
    err_nominal = np.abs(nominal - measured).max() / np.abs(measured).max()
    assert err < 0.02 and err_moving < 0.05, (err, err_moving)
    assert err_nominal > 5 * err, (err_nominal, err)
    # the job's validation says the same of its base parameters and of the file's
    v = report["validation"]["errors"]
    assert v["identified"]["max_relative"] < 0.02 and v["consistent"]["max_relative"] < 0.02
    assert v["nominal"]["max_relative"] > 5 * v["identified"]["max_relative"]
    assert v["consistent"]["max_relative"] == pytest.approx(err, rel=0.05, abs=1e-3)
    assert report["validation"]["hint"] is None  # the bite file given, the models fit
    np.testing.assert_allclose(b, TRUE_VISCOUS, rtol=0.5)
    assert any("validating" in line for line in lines)


def _expect(tmp_path, mech, joints, torques, exc, match, **kw):
    out = tmp_path / "out"
    with pytest.raises(exc, match=match) as info:
        identify_files(rp.mechanism.reference_mechanism_path(), joints, torques, out, **kw)
    assert "\n" not in str(info.value) and isinstance(info.value, RapmError)
    assert not out.exists()  # rolled back: no half-written directory


@pytest.mark.filterwarnings("ignore::rapm_pin.errors.IrregularSamplingWarning")
def test_bad_measurement_files(mech, files, tmp_path):
    *_, fit, val = files
    j, tq = fit / "joints.csv", fit / "torques.csv"
    lines = tq.read_text().splitlines()
    names = mech.chain_names

    def variant(name, text):
        p = tmp_path / name
        p.write_text(text)
        return p

    # a sample time that differs from the joints file's
    row = lines[41].split(",")
    row[0] = repr(float(row[0]) + 3e-4)
    shifted = variant("shifted.csv", "\n".join(lines[:41] + [",".join(row)] + lines[42:]) + "\n")
    _expect(
        tmp_path,
        mech,
        j,
        shifted,
        IdentificationError,
        r"shifted.csv: line 42: column 't': t = .* differs from .*joints.csv's",
    )
    short = variant("short.csv", "\n".join(lines[:-5]) + "\n")
    _expect(
        tmp_path,
        mech,
        j,
        short,
        IdentificationError,
        r"short.csv: 2996 samples, but .*joints.csv has 3001",
    )
    row = lines[10].split(",")
    row[3] = "nan"
    bad = variant("nan.csv", "\n".join(lines[:10] + [",".join(row)] + lines[11:]) + "\n")
    _expect(
        tmp_path,
        mech,
        j,
        bad,
        TrajectoryError,
        rf"nan.csv: line 11: column '{names[2]}': value nan is not finite",
    )
    missing = variant(
        "missing.csv",
        "\n".join(
            [",".join(h for h in lines[0].split(",") if h != names[4])]
            + [",".join(r.split(",")[:5] + r.split(",")[6:]) for r in lines[1:]]
        )
        + "\n",
    )
    _expect(
        tmp_path,
        mech,
        j,
        missing,
        TrajectoryError,
        rf"missing.csv: line 1: missing column '{names[4]}'",
    )
    jl = (val / "joints.csv").read_text().splitlines()
    head = jl[0].split(",")
    keep = [k for k, h in enumerate(head) if not h.startswith("theta_dd_")]
    half = variant("half.csv", "\n".join(",".join(r.split(",")[k] for k in keep) for r in jl))
    _expect(
        tmp_path,
        mech,
        half,
        val / "torques.csv",
        TrajectoryError,
        "give both the theta_d_<chain> and the theta_dd_<chain> columns, or neither",
    )
    _expect(
        tmp_path,
        mech,
        j,
        tq,
        IdentificationError,
        "validate takes joints.csv, torques.csv",
        validate=(val / "joints.csv",),
    )
    # a motion that does not excite the parameters: the robot standing still (the angles of
    # the first sample, zero rates and accelerations); without the nominal prior
    angles = jl[1].split(",")[1:7]
    still = variant(
        "still.csv",
        "\n".join([jl[0]] + [",".join([r.split(",")[0], *angles, *["0"] * 12]) for r in jl[1:]])
        + "\n",
    )
    _expect(
        tmp_path,
        mech,
        still,
        val / "torques.csv",
        IdentificationError,
        "the motion does not excite the base parameters",
        prior_width=None,
    )


def test_exact_files_give_the_true_base_parameters(mech, files):
    """Exact crank angles, rates, accelerations and torques through the files: the truth."""
    root, true_mech, *_ = files
    exact = root / "exact"
    report = identify_files(
        rp.mechanism.reference_mechanism_path(),
        exact / "joints.csv",
        exact / "torques.csv",
        root / "out_exact",
        bite=exact / "bite.csv",
    )
    assert report["measurements"]["rates"] == "measured"
    assert report["measurements"]["samples_used"] == 3001
    base = base_parameters(mech)
    truth = base.values(mechanism_parameters(true_mech, TRUE_VISCOUS, TRUE_COULOMB))
    values = np.array([row["value"] for row in report["base_parameters"]])
    rel = np.abs(values - truth) / np.maximum(np.abs(truth), base.scale)
    assert rel.max() < 1e-8, rel.max()
    assert [row["name"] for row in report["base_parameters"]] == list(base.names)


def test_a_nominal_with_hkp_friction_is_refused(mech, files, tmp_path):
    """HKP friction makes the projected dynamics nonlinear in the parameters: refused, why said."""
    root, *_, fit, _ = files
    nominal = tmp_path / "mu.toml"
    text = rp.mechanism.reference_mechanism_path().read_text()
    nominal.write_text(
        text.replace("[hkp]\n", "[hkp]\nfriction = 0.1\nfriction_velocity = 1e-3\n", 1)
    )
    out = tmp_path / "out"
    with pytest.raises(rp.IdentificationError) as info:
        identify_files(nominal, fit / "joints.csv", fit / "torques.csv", out)
    assert str(info.value) == (
        f"{nominal}: hkp.friction = 0.1: cannot be identified linearly (the HKP friction forces "
        "scale with the unmeasured normal forces, which depend on the parameters); identify with "
        "hkp.friction = 0"
    )
    assert not out.exists()


def test_identify_from_a_closed_loop_simulation(mech, files, tmp_path):
    """Identify from a closed-loop simulation of the true robot.

    The true robot (with motor friction) in the Pinocchio plant tracks a multi-sine under
    computed torque from 17-bit encoders; its applied torques with 1 % noise and the quantised
    crank angles of the simulated motion, identified from the nominal file, predict the
    held-out motion of the true robot within 2 % of its scale.
    """
    root, true_mech, traj, held, tau_h, fit, val = files
    robot = true_mech.with_friction(
        viscous_friction=TRUE_VISCOUS,
        coulomb_friction=TRUE_COULOMB,
        coulomb_velocity=friction_speeds(mech),
    )
    run = simulation.run_chew(
        robot,
        traj.slice(0, 2001),
        controllers=("computed-torque",),
        plant="pinocchio",
        encoders=simulation.Encoders(bits=ENCODER_BITS, sigma=0.0, seed=0),
    )["computed-torque"]
    step = 2 * np.pi / 2**ENCODER_BITS
    theta = np.round(kinematics.inverse_kinematics(robot, run.x) / step) * step
    noise = np.random.default_rng(5).normal(size=run.tau.shape) * 0.01 * np.abs(run.tau).max()
    sim = traj.slice(0, 2001)
    folder = _write_measurements(tmp_path / "sim", mech, sim, theta, run.tau + noise)
    report = identify_files(
        rp.mechanism.reference_mechanism_path(),
        folder / "joints.csv",
        folder / "torques.csv",
        tmp_path / "out",
        bite=folder / "bite.csv",
        validate=(val / "joints.csv", val / "torques.csv", val / "bite.csv"),
    )
    errors = report["validation"]["errors"]
    assert errors["identified"]["max_relative"] < 0.02, errors
    assert errors["nominal"]["max_relative"] > 5 * errors["identified"]["max_relative"]


def test_likely_cause_of_a_fit_no_better_than_a_nominal_that_already_fits():
    """A missing bite force leaves the nominal model far off; one that fits to 1e-4 is no bite case.

    (Measured: noise-free data of the nominal robot, angles only, were refused as "a bite force
    was present but not given?" although the nominal file fits them to 0.007 %.)
    """
    from rapm_pin.identification.run import _likely_cause

    rng = np.random.default_rng(4)
    measured = rng.standard_normal((500, 4))
    worse = ["the identified model fits alpha worse than the nominal file (a fit no better ...)"]
    cause = _likely_cause(measured, measured * (1 + 1e-4), None, worse)
    assert cause.startswith("the nominal file already explains these data (residual at most 0.01 %")
    assert "theta_d_*" in cause
    far = measured + 0.3 * rng.standard_normal((500, 4))  # a bite force's torques left out
    assert (
        _likely_cause(measured, far, None, worse)
        == "a bite force was present but not given? (--bite)"
    )
    assert _likely_cause(measured, -measured, None, worse).startswith("torques look negated")
