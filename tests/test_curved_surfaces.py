"""Second-order HKP surfaces (issue 26): parsing, parasitic motion, forces, agreement."""

import dataclasses
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_rel, central_difference
from hypothesis import given
from hypothesis import strategies as st

import rapm_pin as rp
from rapm_pin import kinematics, lagrange, mechanism, reports, surfaces
from rapm_pin import simulation as S
from rapm_pin.online import OnlineInverseDynamics, Status
from rapm_pin.trajectory import reference_trajectory_at

RAPM = str(Path(sys.executable).parent / "rapm")
EXAMPLE = Path(__file__).parents[1] / "examples" / "data" / "rapm_curved_eminence.toml"
#: Eq. (1)'s plane bent with Z'' = 16 /m (the issue's example), and the home condyle (m).
BENT = [0.018623, -0.684, 0.0, 8.0, 0.0, 0.0]
HOME = np.array([-0.026, 0.072, 0.041815])


def reference_data():
    return tomllib.loads(mechanism.reference_mechanism_path().read_text())


def with_surfaces(left, right=None, **extra):
    """The reference mechanism file with quadric HKPs ``left`` / ``right`` (6 each)."""
    data = reference_data()
    hkp = {k: v for k, v in data["hkp"].items() if k not in ("p1", "p2")}
    hkp.update(surface="quadric", quadric_left=list(left), quadric_right=list(right or left))
    hkp.update(extra)
    return {**data, "hkp": hkp}


def through_home(c3, c4, c5, c2=0.0, slope=-1.1):
    """Coefficients through the home condyle with X slope ``slope`` there (left: Y = +0.072)."""
    x0, y0, z0 = HOME
    c1 = slope - 2 * c3 * x0 - c4 * y0
    c0 = z0 - (c1 * x0 + c2 * y0 + c3 * x0 * x0 + c4 * x0 * y0 + c5 * y0 * y0)
    return [c0, c1, c2, c3, c4, c5]


def mirrored(c):
    """The right surface of a left one, mirrored in Y (``c2, c4`` change sign)."""
    return [c[0], c[1], -c[2], c[3], -c[4], c[5]]


@pytest.fixture(scope="module")
def curved():
    return rp.load_mechanism(EXAMPLE)


@pytest.fixture(scope="module")
def plane_as_quadric():
    c = surfaces.plane_coefficients(-1.1, 0.013215)
    return mechanism.mechanism_from_dict(with_surfaces(c), "plane-as-quadric")


@pytest.fixture(scope="module")
def chew_curved(curved):
    traj = rp.reference_trajectory(duration=1.0)
    return traj, {m: rp.inverse_dynamics(curved, traj, method=m) for m in ("denoc", "lagrange")}


# ---------------------------------------------------------------------------------------
# the mechanism file
# ---------------------------------------------------------------------------------------
def test_example_file_is_the_issues_bent_plane(curved):
    np.testing.assert_array_equal(curved.hkp.coefficients, [BENT, BENT])
    assert curved.hkp.curved and curved.hkp.surface == "quadric"
    # the same tangent plane as Eq. (1) at the home contact
    assert curved.hkp.p1 == pytest.approx(-1.1, abs=1e-12)
    assert curved.hkp.p2 == pytest.approx(0.013215, abs=1e-9)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(surface="cone"), r"hkp\.surface: must be one of plane, quadric, got 'cone'"),
        (dict(p1=-1.1), r"hkp\.p1: describes a plane; with surface = \"quadric\""),
        (
            dict(quadric_left=[0.02, -0.684, 0.0, 8.0, 0.0, 0.0]),
            r"left condyle at home \(X = -0.026, Y = 0.072\) is not on its surface",
        ),
        (
            dict(quadric_right=through_home(3000.0, 0.0, 0.0)),
            r"right condyle surface: normal not well defined at X = -0.0\d+, Y = -0.0\d+ m",
        ),
        (
            dict(quadric_left=through_home(0.0, 0.0, 0.0, slope=0.0)),
            r"the parasitic equations are singular .* left condyle at X = -0.026, Y = 0.072",
        ),
        (dict(quadric_left=[0.0] * 5), r"hkp\.quadric_left: must have shape \(6,\)"),
    ],
)
def test_bad_surfaces_are_refused_naming_the_condyle_and_point(change, message):
    data = with_surfaces(BENT)
    data["hkp"].update(change)
    if change.get("quadric_left") == through_home(0.0, 0.0, 0.0, slope=0.0):
        data["hkp"]["quadric_right"] = change["quadric_left"]
    with pytest.raises(rp.MechanismError, match=message):
        mechanism.mechanism_from_dict(data, "m.toml")


def test_plane_needs_no_quadric_and_refuses_one():
    data = reference_data()
    data["hkp"]["quadric_left"] = BENT
    with pytest.raises(rp.MechanismError, match=r'hkp\.quadric_left: needs surface = "quadric"'):
        mechanism.mechanism_from_dict(data, "m.toml")


# ---------------------------------------------------------------------------------------
# the parasitic motion
# ---------------------------------------------------------------------------------------
def test_plane_written_as_a_quadric_reproduces_the_plane(mech, plane_as_quadric, traj):
    """The Newton solve + implicit-function derivatives equal Eq. (5)'s closed form (1e-14)."""
    a = kinematics.parasitic_derivatives(mech, traj.q)
    b = kinematics.parasitic_derivatives(plane_as_quadric, traj.q)
    for name in ("Z", "gamma", "Z_q", "gamma_q", "Z_qq", "gamma_qq"):
        # 1e-14 of the quantity's scale, or of 1 m / 1 rad for the small parasitic motions
        want = getattr(a, name)
        err = np.max(np.abs(getattr(b, name) - want)) / max(1.0, np.max(np.abs(want)))
        assert err <= 1e-14, (name, err)
    part = traj.slice(0, 800)
    s_plane = rp.inverse_dynamics(mech, part)
    s_quad = rp.inverse_dynamics(plane_as_quadric, part)
    assert_rel(s_quad.tau, s_plane.tau, 1e-14, "tau")
    # the HKP forces' 2x2 least squares amplifies the round-off (DeNOC vs Lagrange: 3e-14)
    assert_rel(s_quad.hkp_force, s_plane.hkp_force, 5e-14, "HKP forces")


def _check_surface_kinematics(mech, q):
    par = kinematics.parasitic_derivatives(mech, q)
    x6 = kinematics.full_pose(mech, q)
    P = lagrange.condyle_positions(mech, x6)
    for s in range(2):  # both condyle centres on their surfaces
        f = surfaces.height(mech.hkp.coefficients[s], P[:, s, 0], P[:, s, 1])
        assert np.max(np.abs(P[:, s, 2] - f)) < 1e-14
    h = 1e-5
    for name, first, second in (("Z", par.Z_q, par.Z_qq), ("gamma", par.gamma_q, par.gamma_qq)):
        fd1 = central_difference(
            lambda x: getattr(kinematics.parasitic_derivatives(mech, x), name), q, h
        )
        assert_rel(first, fd1, 1e-8, f"{name}_q")
        fd2 = central_difference(
            lambda x: getattr(kinematics.parasitic_derivatives(mech, x), f"{name}_q"), q, h
        )
        assert_rel(second, fd2, 1e-6, f"{name}_qq")


def test_parasitic_derivatives_on_the_example(curved, traj):
    _check_surface_kinematics(curved, traj.q[::250])


@given(
    c3=st.floats(-20.0, 20.0),
    c4=st.floats(-5.0, 5.0),
    c5=st.floats(-5.0, 5.0),
    c2=st.floats(-0.1, 0.1),
    slope=st.floats(-1.5, -0.6),
)
def test_parasitic_derivatives_on_random_surfaces(c3, c4, c5, c2, slope):
    left = through_home(c3, c4, c5, c2, slope)
    mech = mechanism.mechanism_from_dict(with_surfaces(left, mirrored(left)), "random")
    q = np.array([[0.001, 0.0005, 0.01, 0.05], [0.003, -0.001, -0.02, 0.15], [0.0, 0.0, 0.0, 0.0]])
    # the file's validation covers condyles inside x_range / y_abs_range: keep the poses whose
    # condyles (and the difference stencil, 2e-5 around them) stay inside by 1e-4 m; outside,
    # a steep surface can reach its vertex, where the solve is singular and refused
    inside = []
    for row in q:
        try:
            P = lagrange.condyle_positions(mech, kinematics.full_pose(mech, row[None]))
        except rp.WorkspaceError:
            inside.append(False)
            continue
        (x_lo, x_hi), y_max = mech.hkp.x_range, mech.hkp.y_abs_range[1]
        x, y = P[0, :, 0], np.abs(P[0, :, 1])
        inside.append(bool(np.all((x > x_lo + 1e-4) & (x < x_hi - 1e-4) & (y < y_max - 1e-4))))
    assert inside[-1]  # home is always inside
    _check_surface_kinematics(mech, q[[k for k, ok in enumerate(inside) if ok]])


def test_a_singular_parasitic_solve_is_a_workspace_error(curved):
    # at the parabola's vertex (f_x = 0 under both condyles) gamma is undetermined
    vertex = [0.026 + 0.684 / 16, 0.0, 0.0, 0.0]
    q = np.array([[0.0, 0.0, 0.0, 0.0], vertex])
    with pytest.raises(rp.WorkspaceError, match=r"^sample 1: no regular solution Z, gamma"):
        kinematics.parasitic(curved, q)
    traj = rp.reference_trajectory(duration=0.01)
    q = traj.q.copy()
    q[4] = vertex
    bad = dataclasses.replace(traj, q=q)
    with pytest.raises(
        rp.WorkspaceError,
        match=r"^sample 4 \(t = 0.004 s\): no regular solution Z, gamma of the HKP surface "
        r"equations at X = 0.06875 m, Y = 0 m, alpha = 0, beta = 0 rad",
    ):
        rp.inverse_dynamics(curved, bad)


# ---------------------------------------------------------------------------------------
# dynamics: DeNOC vs Lagrange, normals, power, the online call, a forward simulation
# ---------------------------------------------------------------------------------------
def test_denoc_and_lagrange_agree_on_the_curved_chew(chew_curved):
    _, sols = chew_curved
    d, g = sols["denoc"], sols["lagrange"]
    assert_rel(g.tau, d.tau, 1e-9, "tau")
    assert_rel(g.hkp_force, d.hkp_force, 1e-9, "HKP forces")


def test_curvature_changes_the_forces(mech, chew_curved):
    traj, sols = chew_curved
    plane = rp.inverse_dynamics(mech, traj)
    # same tangent plane at home: the motion starts equal and parts as the condyles move
    assert abs(sols["denoc"].hkp_force[0] - plane.hkp_force[0]).max() < 1e-2
    assert np.abs(sols["denoc"].hkp_force - plane.hkp_force).max() > 1e-2


def test_condyles_slide_in_the_tangent_planes(curved, traj):
    """``n_k . v_k = 0``: the normal forces do no work (normals against the exact Jacobian)."""
    m = kinematics.ee_motion(curved, traj.q, traj.qd)
    Jc = lagrange.condyle_jacobians(curved, m.x6)
    v = np.einsum("nkij,nj->nki", Jc, m.x6_d)
    n = curved.hkp.normals_at(lagrange.condyle_positions(curved, m.x6))
    assert np.max(np.abs(np.einsum("nki,nki->nk", n, v))) <= 1e-12 * np.abs(v).max()
    # the normal tilts along the chew (the surface is curved)
    assert np.ptp(n[:, 0, 0]) > 1e-2


def test_power_balance_on_curved_surfaces(curved, chew_curved):
    traj, sols = chew_curved
    lt = lagrange.lagrange_terms(curved, traj.q, traj.qd, np.zeros_like(traj.bite_force))
    qd, qdd = traj.qd, traj.qdd
    dT = np.einsum("ni,nij,nj->n", qd, lt.M_q, qdd) + 0.5 * np.einsum(
        "ni,nijk,nj,nk->n", qd, lt.dM_q, qd, qd
    )
    m = kinematics.ee_motion(curved, traj.q, traj.qd)
    v_bite = np.einsum(
        "nij,nj->ni", kinematics.point_jacobian(m, curved.end_effector.bite_point), qd
    )
    expected = dT - np.einsum("ni,ni->n", lt.Q, qd) - np.einsum("ni,ni->n", traj.bite_force, v_bite)
    for key, s in sols.items():
        power = np.einsum("ni,ni->n", s.tau, s.theta_d)
        assert np.max(np.abs(power - expected)) <= 1e-9 * np.max(np.abs(expected)), key


def test_online_call_equals_the_batch_on_curved_surfaces(curved, chew_curved):
    traj, sols = chew_curved
    chew = sols["denoc"]
    online = OnlineInverseDynamics(curved, traj.q[0])
    tau, hkp = np.empty(6), np.empty(2)
    for n in range(0, traj.n_samples, 50):
        status = online.compute(
            chew.theta[n], chew.theta_d[n], chew.theta_dd[n], traj.bite_force[n], tau, hkp
        )
        assert status == Status.OK
        np.testing.assert_allclose(tau, chew.tau[n], rtol=0, atol=1e-10 * np.abs(chew.tau).max())
        np.testing.assert_allclose(
            hkp, chew.hkp_force[n], rtol=0, atol=1e-10 * np.abs(chew.hkp_force).max()
        )


@pytest.mark.parametrize("plant", ["lean", "pinocchio"])
def test_open_loop_replay_follows_the_motion_on_curved_surfaces(curved, plant):
    """The computed torques fed open loop to either plant: drift <= 1e-8 over 1 s (~9e-11)."""
    ref = rp.reference_trajectory(duration=1.0)
    model = S.LeanPlant(curved) if plant == "lean" else S.Plant(curved)
    r = S.simulate(model, None, ref, reference_at=reference_trajectory_at)
    assert np.max(np.abs(r.x - r.x_ref)) < 1e-8
    if plant == "pinocchio":  # the point-on-surface rows stay closed
        assert r.max_constraint_residual < 1e-12


def test_three_methods_agree_on_the_curved_chew(chew_curved, curved):
    """Pinocchio's point-on-surface rows (its own velocities and accelerations) vs the IFT."""
    traj, sols = chew_curved
    pin_sol = rp.inverse_dynamics(curved, traj, method="pinocchio")
    assert_rel(pin_sol.tau, sols["denoc"].tau, 1e-9, "tau")
    assert_rel(pin_sol.hkp_force, sols["denoc"].hkp_force, 1e-9, "HKP forces")


@given(
    c3=st.floats(-20.0, 20.0),
    c4=st.floats(-5.0, 5.0),
    c5=st.floats(-5.0, 5.0),
    c2=st.floats(-0.1, 0.1),
)
def test_three_methods_agree_on_random_surfaces(c3, c4, c5, c2):
    left = through_home(c3, c4, c5, c2)
    mech = mechanism.mechanism_from_dict(with_surfaces(left, mirrored(left)), "random")
    part = rp.reference_trajectory(duration=0.4)
    sols = {
        m: rp.inverse_dynamics(mech, part, method=m) for m in ("denoc", "lagrange", "pinocchio")
    }
    for m in ("lagrange", "pinocchio"):
        assert_rel(sols[m].tau, sols["denoc"].tau, 1e-9, f"{m} tau")
        assert_rel(sols[m].hkp_force, sols["denoc"].hkp_force, 1e-9, f"{m} HKP forces")


def test_three_methods_agree_with_friction_on_curved_surfaces(curved):
    from conftest import FRICTION

    mf = curved.with_friction(**FRICTION)
    part = rp.reference_trajectory(duration=0.1)
    sols = {m: rp.inverse_dynamics(mf, part, method=m) for m in ("denoc", "lagrange", "pinocchio")}
    for m in ("lagrange", "pinocchio"):
        assert_rel(sols[m].tau, sols["denoc"].tau, 1e-9, f"{m} tau")
        assert_rel(sols[m].hkp_force, sols["denoc"].hkp_force, 1e-9, f"{m} HKP forces")


def test_lean_plant_equals_the_pinocchio_plant_on_curved_surfaces(curved):
    traj = rp.reference_trajectory(duration=1.0)
    plant, lean = S.Plant(curved), S.LeanPlant(curved)
    rng = np.random.default_rng(3)
    for n in (150, 500, 900):
        tau = rp.inverse_dynamics(curved, traj.slice(n, n + 1)).tau[0]
        tau = tau + 0.02 * rng.standard_normal(6)
        a_pin, lam_pin = plant.acceleration(traj.q[n], traj.qd[n], tau, traj.bite_force[n])
        a_lean, lam_lean = lean.acceleration(traj.q[n], traj.qd[n], tau, traj.bite_force[n])
        np.testing.assert_allclose(a_lean, a_pin, rtol=0, atol=1e-10 * np.abs(a_pin).max())
        np.testing.assert_allclose(
            lam_lean, lam_pin[-2:], rtol=0, atol=1e-10 * np.abs(lam_pin[-2:]).max()
        )


# ---------------------------------------------------------------------------------------
# rapm compare --surfaces
# ---------------------------------------------------------------------------------------
def test_surface_pair_of_the_reference_is_the_example(mech, curved):
    pair = reports.surface_pair(mech)
    assert pair["plane"] is mech
    np.testing.assert_allclose(pair["quadric"].hkp.coefficients, [BENT, BENT], rtol=0, atol=1e-12)
    back = reports.surface_pair(curved)["plane"]
    assert not back.hkp.curved
    assert back.hkp.p1 == pytest.approx(mech.hkp.p1, abs=1e-12)
    assert back.hkp.p2 == pytest.approx(mech.hkp.p2, abs=1e-9)


def test_compare_surfaces_cli(tmp_path, mech, curved):
    out = tmp_path / "surf"
    r = subprocess.run(
        [RAPM, "compare", "--surfaces", "--out", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    rows = json.loads((out / "surfaces.json").read_text())["surfaces"]
    assert set(rows) == {"plane", "quadric"} and (out / "surfaces.png").exists()
    traj = rp.reference_trajectory()
    for surface, m in (("plane", mech), ("quadric", curved)):
        sol = rp.inverse_dynamics(m, traj)
        assert rows[surface]["F"] == pytest.approx(sol.F, rel=1e-12)
        assert rows[surface]["hkp_left_range"][0] == pytest.approx(sol.hkp_force[:, 0].min())
    assert "time per sample (us)" in r.stdout and "HKP left min (N)" in r.stdout


def test_identification_writes_the_surfaces_back(curved):
    """A mechanism written by identification keeps its quadrics (geometry, not parameters)."""
    from rapm_pin.identification.mechanism_toml import mechanism_toml

    back = mechanism.mechanism_from_dict(tomllib.loads(mechanism_toml(curved)), "back.toml")
    assert back.hkp.curved
    np.testing.assert_array_equal(back.hkp.coefficients, curved.hkp.coefficients)
