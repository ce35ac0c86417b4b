import numpy as np
import pytest
from conftest import assert_rel, time_derivative

import rapm_pin as rp
from rapm_pin.trajectory import reference_trajectory_at, spline_derivatives, trajectory_csv_text


def test_reference_matches_its_formula(traj):
    t = traj.t
    assert t.shape == (5001,) and t[-1] == 5.0
    u = np.clip(t / 0.4, 0, 1)
    s = 6 * u**5 - 15 * u**4 + 10 * u**3
    ph = 2 * np.pi * 1.25 * t
    op = s * (1 - np.cos(ph)) / 2
    np.testing.assert_allclose(traj.q[:, 0], 0.002 * op, atol=1e-18)
    np.testing.assert_allclose(traj.q[:, 1], 0.0015 * s * np.sin(ph - 0.6), atol=1e-18)
    np.testing.assert_allclose(traj.q[:, 2], 0.015 * s * np.sin(ph - 0.3), atol=1e-18)
    np.testing.assert_allclose(traj.q[:, 3], 0.10 * op, atol=1e-18)
    d = np.array([-0.15, 0.05, -1.0]) / np.linalg.norm([-0.15, 0.05, -1.0])
    k = np.floor(1.25 * t)
    phi = np.mod(ph, 2 * np.pi)
    mag = np.where(
        phi >= 1.4 * np.pi,
        20 * 0.75**k * np.sin(np.pi * (phi - 1.4 * np.pi) / (0.6 * np.pi)) ** 2,
        0,
    )
    np.testing.assert_allclose(traj.bite_force, mag[:, None] * d, atol=1e-15)
    assert traj.bite_force[:, 2].min() < -10.0  # the food pushes the jaw open (down)


def test_reference_derivatives_against_finite_differences():
    t = np.array([0.05, 0.2, 0.39, 0.7, 1.9, 3.3, 4.95])
    tr = reference_trajectory_at(t)
    assert_rel(tr.qd, time_derivative(lambda s: reference_trajectory_at(s).q, t), 1e-8, "qd")
    assert_rel(tr.qdd, time_derivative(lambda s: reference_trajectory_at(s).qd, t), 1e-8, "qdd")


def test_csv_round_trip_with_derivatives(tmp_path, traj):
    p = tmp_path / "chew.csv"
    rp.write_trajectory_csv(traj, p)
    assert (
        p.read_text().splitlines()[0]
        == "t,X,Y,alpha,beta,X_d,Y_d,alpha_d,beta_d,X_dd,Y_dd,alpha_dd,beta_dd,Fx,Fy,Fz"
    )
    back = rp.read_trajectory_csv(p)
    for name in ("t", "q", "qd", "qdd", "bite_force"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))


def test_csv_columns_found_by_name(tmp_path, traj):
    p = tmp_path / "shuffled.csv"
    sub = traj.slice(0, 50)
    lines = ["beta,t,Fz,Fx,Fy,alpha,X,Y"]
    for k in range(50):
        lines.append(
            ",".join(
                repr(float(v))
                for v in (
                    sub.q[k, 3],
                    sub.t[k],
                    *sub.bite_force[k, [2, 0, 1]],
                    sub.q[k, 2],
                    sub.q[k, 0],
                    sub.q[k, 1],
                )
            )
        )
    p.write_text("\n".join(lines) + "\n")
    back = rp.read_trajectory_csv(p)
    np.testing.assert_array_equal(back.q, sub.q)
    np.testing.assert_array_equal(back.bite_force, sub.bite_force)


def test_spline_derivative_estimate_accuracy(traj):
    """Interpolating quintic spline on exact 1 kHz data: derivatives to ~1e-9 relative.

    That holds where the data are smooth; near t = 0.4 s, where the ramp's jerk jumps (the chew
    is only C2), 1e-6/1e-3.
    """
    q, qd, qdd = spline_derivatives(traj.t, traj.q, 0.0)
    smooth = slice(600, -20)
    assert_rel(qd[smooth], traj.qd[smooth], 1e-9, "qd")
    assert_rel(qdd[smooth], traj.qdd[smooth], 1e-7, "qdd")
    assert_rel(qd[20:-20], traj.qd[20:-20], 2e-6, "qd near the ramp end")
    assert_rel(qdd[20:-20], traj.qdd[20:-20], 2e-3, "qdd near the ramp end")


def test_csv_without_derivatives_uses_the_spline(tmp_path, traj):
    p = tmp_path / "poses.csv"
    p.write_text(trajectory_csv_text(traj, derivatives=False, force=False))
    back = rp.read_trajectory_csv(p)
    np.testing.assert_array_equal(back.q, traj.q)
    assert_rel(back.qd[600:-20], traj.qd[600:-20], 1e-9, "qd")
    assert np.all(back.bite_force == 0.0)


@pytest.mark.parametrize(
    "text,message",
    [
        ("t,X,Y,alpha\n0,0,0,0\n", r"line 1: missing column 'beta'"),
        ("t,X,Y,alpha,beta,gamma_d\n0,0,0,0,0,0\n", r"line 1: unknown column 'gamma_d'"),
        (
            "t,X,Y,alpha,beta,Fx,Fy\n0,0,0,0,0,0,0\n",
            r"line 1: column 'Fz' missing \(the bite force columns Fx,Fy,Fz come together\)",
        ),
        (
            "t,X,Y,alpha,beta\n0,0,0,0,0\n0.001,0,zero,0,0\n",
            r"line 3: column 'Y': 'zero' is not a number",
        ),
        (
            "t,X,Y,alpha,beta\n0,0,0,0,0\n0.001,0,nan,0,0\n",
            r"line 3: column 'Y': value nan is not finite",
        ),
        (
            "t,X,Y,alpha,beta\n0,0,0,0,0\n0,0,0,0,0\n",
            r"line 3: column 't': times must be strictly increasing",
        ),
        ("t,X,Y,alpha,beta\n0,0,0,0\n", r"line 2: 4 values for 5 columns"),
        (
            "t,X,Y,alpha,beta\n0,0,0,0,0\n0.001,0,0,0,0\n",
            r"2 samples are too few to estimate derivatives \(need at least 6\)",
        ),
        ("", r"empty file"),
        (
            "t,X,Y,alpha,beta\n" + "".join(f"{k * 0.01},0,0,0,{5.7 * k / 9}\n" for k in range(10)),
            r"sample 2 \(t = 0\.02 s\): beta = 1\.26667 rad is beyond \+-1 rad: "
            r"angles look like degrees; give radians",
        ),
        (
            "t,X,Y,alpha,beta\n" + "".join(f"{k * 0.01},{k * 0.3},0,0,0\n" for k in range(10)),
            r"sample 1 \(t = 0\.01 s\): X = 0\.3 m is beyond \+-0\.1 m: "
            r"positions look like millimetres; give metres",
        ),
        (
            "t,X,Y,alpha,beta,Fx,Fy,Fz\n"
            + "".join(f"{k * 0.01},0,0,0,0,0,0,{float(k)}\n" for k in range(10)),
            r"bite force points up \(Fz > 0\) at 9 of 9 loaded samples: "
            r"Fx,Fy,Fz must be the force of the food ON THE MANDIBLE",
        ),
    ],
)
def test_csv_errors(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(rp.TrajectoryError, match=message) as exc:
        rp.read_trajectory_csv(p)
    assert str(exc.value).startswith(str(p))


def test_trajectory_validation():
    t = np.linspace(0, 1, 5)
    z = np.zeros((5, 4))
    with pytest.raises(rp.TrajectoryError, match=r"qd must have shape \(5, 4\), got \(5, 3\)"):
        rp.Trajectory(t=t, q=z, qd=z[:, :3], qdd=z)
    bad = z.copy()
    bad[3, 1] = np.nan
    with pytest.raises(rp.TrajectoryError, match=r"sample 3 \(t = 0\.75 s\): qdd is not finite"):
        rp.Trajectory(t=t, q=z, qd=z, qdd=bad)


def test_incisor_path_to_task(mech, traj):
    """Minimum-norm differential IK reproduces the incisor path exactly, without drift."""
    from rapm_pin.kinematics import incisor_position

    sub = traj.slice(0, 1001)
    path = incisor_position(mech, sub.q)
    back = rp.incisor_to_task(mech, sub.t, path, sub.bite_force)
    np.testing.assert_allclose(incisor_position(mech, back.q), path, atol=1e-12)
    # the 4th DOF is fixed by the minimum-norm rule, so q differs from the chew but stays smooth
    assert np.max(np.abs(np.diff(back.qdd[50:-50], axis=0))) < 1.0
    # velocity consistent with the path: J_I qd = incisor velocity
    from rapm_pin.kinematics import ee_motion, point_jacobian

    J = point_jacobian(ee_motion(mech, back.q), mech.end_effector.incisor)
    v = np.einsum("nij,nj->ni", J, back.qd)
    v_ref = np.einsum(
        "nij,nj->ni", point_jacobian(ee_motion(mech, sub.q), mech.end_effector.incisor), sub.qd
    )
    assert_rel(v[600:-20], v_ref[600:-20], 1e-8, "incisor velocity")
