"""Closed-loop chewing: constrained forward dynamics, energy, open-loop replay, controllers."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import simulation as S
from rapm_pin.trajectory import reference_trajectory_at

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def plant(mech):
    return S.Plant(mech)


def test_open_loop_replay_reproduces_the_motion(plant):
    """Inverse-dynamics torques fed open loop (at every RK4 stage) over 1 s.

    The simulated task motion stays on the commanded one; documented tolerance 1e-8 (m, rad),
    measured ~1e-10.
    """
    ref = rp.reference_trajectory(duration=1.0)
    r = S.simulate(plant, None, ref, reference_at=reference_trajectory_at)
    assert np.max(np.abs(r.x - r.x_ref)) < 1e-8
    assert r.max_constraint_residual < 1e-12


def test_energy_is_conserved_without_gravity_bite_and_torques(mech):
    free = S.Plant(replace(mech, gravity=np.zeros(3)))
    x, xd = np.array([0.001, 0.0, 0.005, 0.04]), np.array([0.002, -0.001, 0.01, 0.03])
    E0 = free.energy(x, xd)
    assert E0[1] == 0.0 and E0[0] > 0

    def held(y, yd, _t):  # no torque, no bite
        return free.acceleration(y, yd, np.zeros(6), np.zeros(3))[0]

    for k in range(1000):  # 1 s at 1 kHz
        x, xd = S.rk4_step(held, x, xd, k * 1e-3, 1e-3)
    assert abs(free.energy(x, xd)[0] - E0[0]) <= 1e-6 * E0[0]
    assert free.max_residual < 1e-12


def test_rk4_step_is_fourth_order_and_passes_stage_times():
    """RK4 is fourth order on ``xdd = -x + cos(t)``, which needs the stage times.

    The error over 1 s falls by 2^4 when the step halves (the forcing is resonant, so stage times
    matter); a given first-stage acceleration is used as is.
    """

    def acceleration(x, xd, t):
        return -x + np.cos(t)

    def error(n):  # x(0) = 0, xd(0) = 0: x = t sin(t) / 2
        x, xd, h = np.zeros(1), np.zeros(1), 1.0 / n
        for k in range(n):
            x, xd = S.rk4_step(acceleration, x, xd, k * h, h)
        return abs(x[0] - 0.5 * np.sin(1.0))

    ratio = error(20) / error(40)
    assert 15.0 < ratio < 17.5, ratio
    x0, xd0 = np.array([0.3]), np.array([0.1])
    same = S.rk4_step(acceleration, x0, xd0, 0.2, 0.01, xdd0=acceleration(x0, xd0, 0.2))
    assert np.array_equal(same[0], S.rk4_step(acceleration, x0, xd0, 0.2, 0.01)[0])


def test_forward_dynamics_inverts_the_inverse_dynamics(plant, mech, traj):
    for n in (333, 1500, 4100):
        sol = rp.inverse_dynamics(mech, traj.slice(n, n + 1))
        xdd, lam = plant.acceleration(traj.q[n], traj.qd[n], sol.tau[0], traj.bite_force[n])
        np.testing.assert_allclose(xdd, traj.qdd[n], rtol=1e-8, atol=1e-8 * np.abs(traj.qdd).max())
        np.testing.assert_allclose(
            lam[-2:], sol.hkp_force[0], atol=1e-8 * np.abs(sol.hkp_force).max()
        )


def test_computed_torque_with_a_perfect_model_tracks_below_a_microradian(plant, mech):
    r = S.simulate(plant, S.ComputedTorque(mech), rp.reference_trajectory(duration=1.0))
    assert np.max(np.abs(r.x - r.x_ref)) < 1e-6


def test_computed_torque_beats_pd_with_model_error_and_noise(plant, mech):
    """+10 % mandible mass in the controller's model, 17-bit encoders with 2e-5 rad noise, 0.8 s.

    The incisor RMS error of PD only is about 11x that of computed torque (asserted > 3x).
    """
    ref = rp.reference_trajectory(duration=0.8)
    enc = S.Encoders(bits=17, sigma=2e-5, seed=1)
    ct = S.simulate(plant, S.ComputedTorque(S.with_model_error(mech, 0.10)), ref, encoders=enc)
    pd = S.simulate(plant, S.PDOnly(), ref, encoders=enc)
    ratio = pd.tracking()["incisor_rms_m"] / ct.tracking()["incisor_rms_m"]
    assert ratio > 3.0, ratio
    assert ct.tracking()["incisor_max_m"] < 5e-4


def test_rapm_simulate_end_to_end(tmp_path):
    rapm = str(Path(sys.executable).parent / "rapm")
    out = tmp_path / "sim"
    r = subprocess.run(
        [
            rapm,
            "simulate",
            "--duration",
            "0.25",
            "--model-error",
            "mass=+10%",
            "--noise",
            "2e-5",
            "--out",
            out,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "simulation.json").read_text())
    assert set(s["tracking"]) == {"computed-torque", "pd"} and s[
        "model_error_mass"
    ] == pytest.approx(0.10)
    assert s["pd_over_computed_torque_incisor_rms"] > 1.0
    data = np.loadtxt(out / "simulation_computed-torque.csv", delimiter=",", skiprows=1)
    assert data.shape == (251, 1 + 8 + 6 + 2)
    for f in ("tracking.png", "torques.png", "hkp_forces.png", "simulation.html"):
        assert (out / f).stat().st_size > 1000
    from rapm_pin import viz

    paths = {c.get("path", "") for c in viz.scene_commands((out / "simulation.html").read_text())}
    assert any(p.startswith("/meshcat/reference/visuals/") for p in paths)
    assert "PD-only / computed torque" in r.stdout
    bad = subprocess.run(
        [rapm, "simulate", "--model-error", "stiffness=2", "--out", tmp_path / "x"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "expected mass=+10%" in bad.stderr


def test_6rss_forward_dynamics_inverts_its_inverse_dynamics(mech, traj):
    from rapm_pin import kinematics

    six = S.Plant(mech, counterpart=True)
    m = kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd)
    for n in (700, 2600):
        sol = rp.inverse_dynamics(mech, traj.slice(n, n + 1), counterpart=True)
        xdd, _ = six.acceleration(m.x6[n], m.x6_d[n], sol.tau[0], traj.bite_force[n])
        np.testing.assert_allclose(xdd, m.x6_dd[n], rtol=1e-8, atol=1e-8 * np.abs(m.x6_dd).max())


# ---------------------------------------------------------------------------------------
# the lean plant (compiled DeNOC in task coordinates) against the Pinocchio plant
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lean(mech):
    return S.LeanPlant(mech)


def test_lean_plant_equals_the_pinocchio_plant(plant, lean, mech, traj):
    """Off the reference torques (so the accelerations differ from the chew's), at three states."""
    rng = np.random.default_rng(3)
    for n in (333, 1500, 4100):
        tau = rp.inverse_dynamics(mech, traj.slice(n, n + 1)).tau[0] + 0.02 * rng.standard_normal(6)
        a_pin, lam_pin = plant.acceleration(traj.q[n], traj.qd[n], tau, traj.bite_force[n])
        a_lean, lam_lean = lean.acceleration(traj.q[n], traj.qd[n], tau, traj.bite_force[n])
        np.testing.assert_allclose(a_lean, a_pin, rtol=0, atol=1e-12 * np.abs(a_pin).max())
        np.testing.assert_allclose(
            lam_lean, lam_pin[-2:], rtol=0, atol=1e-12 * np.abs(lam_pin[-2:]).max()
        )
        for got, want in zip(
            lean.crank_state(traj.q[n], traj.qd[n]), plant.crank_state(traj.q[n], traj.qd[n])
        ):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    assert lean.max_residual < 1e-14


def test_lean_plant_leaving_the_workspace_names_the_chain(lean):
    with pytest.raises(rp.WorkspaceError, match=r"^sample 0: chain \w+: no real crank solution"):
        lean.acceleration(np.array([0.05, 0.0, 0.0, 0.0]), np.zeros(4), np.zeros(6), np.zeros(3))


def test_simulation_unchanged_from_before_the_compiled_path(lean, mech):
    """The simulation is unchanged from the one recorded before the compiled kernels.

    ``tests/data/simulation_before.npz`` was recorded at commit fc77082, before the compiled
    kernels (Pinocchio plant, Python online controller), by ``tests/data/simulation_before.py``.
    Noise and quantisation off: motion, torques and HKP forces unchanged to 1e-9 with the lean
    plant and the compiled controller; on: the tracking figures within 1 %.
    """
    before = np.load(DATA / "simulation_before.npz")
    ref = rp.reference_trajectory(duration=0.3)
    r = S.simulate(lean, S.ComputedTorque(mech), ref)
    assert np.max(np.abs(r.x - before["x"])) <= 1e-9 * np.abs(before["x"]).max()
    assert np.max(np.abs(r.tau - before["tau"])) <= 1e-9 * np.abs(before["tau"]).max()
    assert (
        np.max(np.abs(r.hkp_force - before["hkp_force"]))
        <= 1e-9 * np.abs(before["hkp_force"]).max()
    )
    enc = S.Encoders(bits=17, sigma=2e-5, seed=1)
    tr = S.simulate(
        lean, S.ComputedTorque(S.with_model_error(mech, 0.10)), ref, encoders=enc
    ).tracking()
    assert tr["incisor_rms_m"] == pytest.approx(float(before["noisy_incisor_rms_m"]), rel=0.01)
    assert tr["incisor_max_m"] == pytest.approx(float(before["noisy_incisor_max_m"]), rel=0.01)
    np.testing.assert_allclose(tr["q_rms"], before["noisy_q_rms"], rtol=0.01)
