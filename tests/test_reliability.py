"""Bad input, workspace limits, singularities, noisy data, long runs and property-based checks."""

import copy
import tomllib
import warnings

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import rapm_pin as rp
from rapm_pin import cli, kinematics
from rapm_pin.kernels import checks
from rapm_pin.kernels.params import pack
from rapm_pin.mechanism import mechanism_from_dict, reference_mechanism_path
from rapm_pin.trajectory import reference_trajectory_at, trajectory_csv_text

REFERENCE = tomllib.loads(reference_mechanism_path().read_text())


# ---------------------------------------------------------------------------------------
# workspace and singularity guard
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["denoc", "lagrange", "pinocchio"])
def test_workspace_error_names_sample_time_and_chain(mech, traj, method):
    sub = traj.slice(0, 10)
    q = sub.q.copy()
    q[6, 0] = 0.05
    bad = rp.Trajectory(t=sub.t, q=q, qd=sub.qd, qdd=sub.qdd, bite_force=sub.bite_force)
    with pytest.raises(
        rp.WorkspaceError, match=r"^sample 6 \(t = 0\.006 s\): chain \w+: no real crank solution"
    ) as e:
        rp.inverse_dynamics(mech, bad, method=method)
    assert e.value.sample == 6
    q = sub.q.copy()
    q[4, 0] = -0.003
    bad = rp.Trajectory(t=sub.t, q=q, qd=sub.qd, qdd=sub.qdd, bite_force=sub.bite_force)
    with pytest.raises(
        rp.WorkspaceError, match=r"^sample 4 \(t = 0\.004 s\): left condyle at X = "
    ):
        rp.inverse_dynamics(mech, bad, method=method, counterpart=False)


def test_near_singular_is_an_error_or_a_listed_warning(mech, traj, monkeypatch):
    """Lower the documented limit below the chew's cond(J_theta1) (~51) to exercise both paths."""
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", 45.0)
    sub = traj.slice(0, 2000)
    with pytest.raises(
        rp.WorkspaceError,
        match=r"J_theta1 is near-singular \(cond = .* >= 4e\+01\) \(allow_near_singular",
    ):
        rp.inverse_dynamics(mech, sub)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = rp.inverse_dynamics(mech, sub, allow_near_singular=True)
    msgs = [str(w.message) for w in caught if issubclass(w.category, rp.errors.NearSingularWarning)]
    assert msgs and "J_theta1 near-singular (cond >= 4e+01" in msgs[0] and "samples: " in msgs[0]
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", 1e4)
    np.testing.assert_array_equal(
        sol.tau, rp.inverse_dynamics(mech, sub).tau
    )  # the warning changes no torque


def test_singular_is_always_an_error(mech):
    J = np.tile(np.eye(6)[:, :4], (3, 1, 1))
    J[1, :, 3] = J[1, :, 2]
    with pytest.raises(rp.WorkspaceError, match=r"^sample 1: all chains: J_theta1 is singular"):
        kinematics.check_conditioning(mech, None, J, allow_near_singular=True)


def test_universal_joint_gimbal_lock_is_detected(mech):
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, np.zeros((2, 4))))
    SM = ck.SM.copy()
    # point chain 2's coupler along its universal-joint axis (Y_N at home, crank at theta = 0)
    SM[1, 2] = mech.chains[2].R_N0[:, 1] * mech.coupler_length[2]
    # the production flags: the compiled per-sample check the batch and online paths run
    C = pack(mech).C
    flags, sin = np.zeros((2, 6), dtype=np.int64), np.empty((2, 6))
    for n in range(2):
        checks.chain_flags(C, ck.theta[n], ck.crank_ratio[n], ck.GS[n], SM[n], ck.q_GS[n],
                           flags[n], sin[n])  # fmt: skip
    assert flags[0].max() == 0 and flags[1, 2] == checks.UJOINT_LOCK
    with pytest.raises(
        rp.WorkspaceError,
        match=r"^sample 1: chain temporalis_L: coupler aligned with the universal-joint axis",
    ):
        kinematics.raise_workspace_flags(
            mech, flags, sin, np.zeros(2, dtype=np.int64), None, ck.crank_ratio, ck.q_GS
        )


def test_cli_allow_near_singular(tmp_path, traj, monkeypatch):
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", 45.0)
    p = tmp_path / "chew.csv"
    p.write_text(trajectory_csv_text(traj.slice(600, 800)))
    assert cli.main(["solve", "--trajectory", str(p), "--out", str(tmp_path / "a"), "-q"]) == 2
    assert not (tmp_path / "a").exists()
    assert (
        cli.main(
            [
                "solve",
                "--trajectory",
                str(p),
                "--out",
                str(tmp_path / "b"),
                "-q",
                "--allow-near-singular",
            ]
        )
        == 0
    )
    import json

    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s["settings"]["allow_near_singular"] is True and s["settings"]["near_singular_warnings"]


# ---------------------------------------------------------------------------------------
# noisy measured data and long runs
# ---------------------------------------------------------------------------------------
def test_noisy_encoders_give_bounded_torque_errors(mech):
    """17-bit encoders (quantum 4.8e-5 rad) plus 2e-5 rad Gaussian noise on a 2 s chew at 1 kHz.

    Forward kinematics (least squares), GCV smoothing spline, DeNOC. Measured here: torque RMS
    error 0.028 % of the RMS torque (documented bound: 2 %), max 0.033 % (bound 5 %).
    """
    tr = rp.reference_trajectory(duration=2.0)
    exact = rp.inverse_dynamics(mech, tr)
    theta = kinematics.inverse_kinematics(mech, tr.q)
    rng = np.random.default_rng(42)
    quantum = 2 * np.pi / 2**17
    measured = np.round((theta + 2e-5 * rng.standard_normal(theta.shape)) / quantum) * quantum
    q, info = kinematics.forward_kinematics(mech, measured, return_info=True)
    assert info["residual"].max() < 1e-5
    est = rp.trajectory_from_samples(tr.t, q, tr.bite_force, smoothing=None)
    sol = rp.inverse_dynamics(mech, est)
    inner = slice(50, -50)  # spline end effects
    err = sol.tau[inner] - exact.tau[inner]
    rms_rel = np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(exact.tau**2))
    max_rel = np.max(np.abs(err)) / np.max(np.abs(exact.tau))
    assert rms_rel < 0.02 and max_rel < 0.05, (rms_rel, max_rel)
    assert abs(sol.F - exact.F) / exact.F < 0.01


def test_ten_minutes_of_forward_kinematics_without_drift(mech):
    """600001 samples of encoder angles, solved chunk by chunk, each warm-started from the last.

    Each chunk starts from the end of the previous one: the error stays at rounding level from
    the first to the last minute.
    """
    t = np.linspace(0.0, 600.0, 600_001)
    worst = []
    q_prev = np.zeros(4)
    for a in range(0, t.size, 20_000):
        tr = reference_trajectory_at(t[a : a + 20_000])
        theta = kinematics.inverse_kinematics(mech, tr.q)
        q = kinematics.forward_kinematics(mech, theta, q0=q_prev)
        q_prev = q[-1]
        worst.append(np.max(np.abs(q - tr.q)))
    assert max(worst) < 1e-11
    assert worst[-1] < 1e-11 and worst[0] < 1e-11


# ---------------------------------------------------------------------------------------
# property-based: random valid mechanisms and smooth trajectories
# ---------------------------------------------------------------------------------------
def _rotate(v, axis, angle):
    axis = axis / np.linalg.norm(axis)
    return (
        v * np.cos(angle)
        + np.cross(axis, v) * np.sin(angle)
        + axis * np.dot(axis, v) * (1 - np.cos(angle))
    )


@st.composite
def mechanisms(draw):
    d = copy.deepcopy(REFERENCE)
    u = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False))  # noqa: E731
    hk = d["hkp"]
    T = np.array(hk["condyle_left"])
    T[0] += u(-1e-3, 1e-3)
    T[2] += u(-1e-3, 1e-3)
    hk["condyle_left"] = T.tolist()
    hk["p2"] = float(T[2] - hk["p1"] * T[0])
    ee = d["end_effector"]
    s = u(0.7, 1.4)
    ee["mass"] *= s
    ee["com_inertia"] = (np.array(ee["com_inertia"]) * s * u(0.8, 1.2)).tolist()
    for c in d["chain"]:
        G = np.array(c["G"]) + [u(-1e-3, 1e-3) for _ in range(3)]
        axis = _rotate(np.array(c["axis"]), np.array([u(-1, 1), u(-1, 1), 1.0]), u(-0.05, 0.05))
        axis /= np.linalg.norm(axis)
        r = np.array(c["S0"]) - np.array(c["G"])
        r = r - axis * np.dot(axis, r)
        r *= u(0.9, 1.1)
        c["G"], c["axis"], c["S0"] = G.tolist(), axis.tolist(), (G + r).tolist()
        c["M"] = (np.array(c["M"]) + [u(-1e-3, 1e-3) for _ in range(3)]).tolist()
        c["crank_mass"] *= u(0.7, 1.4)
        c["crank_inertia"] = (np.array(c["crank_inertia"]) * u(0.5, 2.0)).tolist()
        c["coupler_mass"] *= u(0.7, 1.4)
        I = c["coupler_inertia"][1] * u(0.5, 2.0)
        c["coupler_inertia"] = [0.0, I, I]
    return mechanism_from_dict(d, source="<hypothesis>")


@st.composite
def smooth_trajectories(draw):
    u = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False))  # noqa: E731
    amp = np.array([u(0, 1e-3), u(0, 1e-3), u(0, 0.015), u(0, 0.04)])
    off = np.array([u(0, 1e-3), u(-5e-4, 5e-4), u(-0.005, 0.005), u(0.0, 0.04)])
    w = np.array([u(3, 12) for _ in range(4)])
    ph = np.array([u(0, 6.3) for _ in range(4)])
    t = np.linspace(0.0, u(0.2, 1.0), 40)
    arg = w * t[:, None] + ph
    q = off + amp * np.sin(arg)
    qd = amp * w * np.cos(arg)
    qdd = -amp * w**2 * np.sin(arg)
    fmag = u(0, 20) * (1 + np.sin(u(2, 9) * t)) / 2
    direction = np.array([u(-0.3, 0.3), u(-0.3, 0.3), -1.0])
    f = fmag[:, None] * direction / np.linalg.norm(direction)
    return rp.Trajectory(t=t, q=q, qd=qd, qdd=qdd, bite_force=f)


@given(mechanisms(), smooth_trajectories())
def test_methods_agree_on_random_mechanisms(mech, traj):
    try:
        sols = {
            m: rp.inverse_dynamics(mech, traj, method=m) for m in ("denoc", "lagrange", "pinocchio")
        }
        six = rp.inverse_dynamics(mech, traj, counterpart=True)
    except rp.WorkspaceError:
        assume(False)
    ref = sols["denoc"]
    scale = np.max(np.abs(ref.tau))
    for m in ("lagrange", "pinocchio"):
        assert np.max(np.abs(sols[m].tau - ref.tau)) <= 1e-9 * scale, m
        assert (
            np.max(np.abs(sols[m].hkp_force - ref.hkp_force))
            <= 1e-9 * np.max(np.abs(ref.hkp_force)) + 1e-12
        ), m
    assert np.all(np.linalg.norm(ref.tau, axis=1) <= np.linalg.norm(six.tau, axis=1) * (1 + 1e-12))
    # power balance against the Lagrangian energy rate
    from rapm_pin import lagrange

    lt = lagrange.lagrange_terms(mech, traj.q, traj.qd, np.zeros_like(traj.bite_force))
    dT = np.einsum("ni,nij,nj->n", traj.qd, lt.M_q, traj.qdd) + 0.5 * np.einsum(
        "ni,nijk,nj,nk->n", traj.qd, lt.dM_q, traj.qd, traj.qd
    )
    m = kinematics.ee_motion(mech, traj.q, traj.qd)
    v_bite = np.einsum(
        "nij,nj->ni", kinematics.point_jacobian(m, mech.end_effector.bite_point), traj.qd
    )
    expected = (
        dT - np.einsum("ni,ni->n", lt.Q, traj.qd) - np.einsum("ni,ni->n", traj.bite_force, v_bite)
    )
    power = np.einsum("ni,ni->n", ref.tau, ref.theta_d)
    assert np.max(np.abs(power - expected)) <= 1e-9 * max(np.max(np.abs(expected)), 1e-12)


# ---------------------------------------------------------------------------------------
# property-based: corrupted files give only our errors and never an output file
# ---------------------------------------------------------------------------------------
def _corrupt(draw, text: str) -> str:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(
            st.sampled_from(
                [
                    "delete",
                    "number",
                    "truncate",
                    "duplicate",
                    "garbage",
                    "swap",
                    "rename",
                    "bom",
                    "time",
                ]
            )
        )
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "delete":
            del lines[i]
        elif kind == "number":
            tok = draw(
                st.sampled_from(
                    ["nan", "inf", "-1e9", "0", "1e308", '"x"', "[]", "[1, 2]", "true", "-0.0"]
                )
            )
            import re

            lines[i] = re.sub(r"-?\d+\.?\d*(e-?\d+)?", tok, lines[i], count=1)
        elif kind == "truncate":
            lines = lines[:i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "garbage":
            lines[i] = draw(st.text(max_size=20))
        elif kind == "rename":  # a mistyped key or column name
            import re

            lines[i] = re.sub(r"[A-Za-z_]+", lambda m: m.group(0)[:-1] + "q", lines[i], count=1)
        elif kind == "bom":
            lines[0] = "\ufeff" + lines[0]
        elif kind == "time":  # a near-duplicate or shifted first field (time stamp in a CSV)
            head, sep, rest = lines[i].partition(",")
            try:
                lines[i] = (
                    repr(float(head) * draw(st.sampled_from([1.0 + 1e-12, 1e3, 0.5, -1.0])))
                    + sep
                    + rest
                )
            except ValueError:
                pass
        else:
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        if not lines:
            break
    return "\n".join(lines) + "\n"


@given(st.data())
def test_corrupted_mechanism_files(tmp_path_factory, traj, data):
    d = tmp_path_factory.mktemp("m")
    f = d / "m.toml"
    f.write_text(_corrupt(data.draw, reference_mechanism_path().read_text()))
    try:
        m = rp.load_mechanism(f)
    except rp.MechanismError as exc:
        assert str(exc).startswith(str(f))
        csv = d / "c.csv"
        csv.write_text(trajectory_csv_text(traj.slice(0, 20)))
        assert (
            cli.main(
                [
                    "solve",
                    "--mechanism",
                    str(f),
                    "--trajectory",
                    str(csv),
                    "--out",
                    str(d / "out"),
                    "-q",
                ]
            )
            == 2
        )
        assert not (d / "out").exists()
    else:  # a file that still loads gives a result or one of our errors, never another exception
        try:
            sol = rp.inverse_dynamics(m, traj.slice(0, 20))
        except rp.RapmError:
            return
        assert np.isfinite(sol.tau).all()


@given(st.data())
def test_corrupted_trajectory_files(tmp_path_factory, traj, data):
    d = tmp_path_factory.mktemp("c")
    f = d / "c.csv"
    f.write_text(_corrupt(data.draw, trajectory_csv_text(traj.slice(0, 30))))
    try:
        tr = rp.read_trajectory_csv(f)
    except rp.TrajectoryError as exc:
        assert str(exc).startswith(str(f))
        assert cli.main(["solve", "--trajectory", str(f), "--out", str(d / "out"), "-q"]) == 2
        assert not (d / "out").exists()
    else:  # a file that still reads gives a result or one of our errors, never another exception
        try:
            sol = rp.inverse_dynamics(rp.load_mechanism(), tr)
        except rp.RapmError:
            return
        assert np.isfinite(sol.tau).all()


# ---------------------------------------------------------------------------------------
# reproducible, traceable outputs
# ---------------------------------------------------------------------------------------
def test_outputs_are_bit_for_bit_reproducible(tmp_path, traj, mech):
    p = tmp_path / "chew.csv"
    p.write_text(trajectory_csv_text(traj.slice(700, 900)))
    for name in ("a", "b"):
        assert cli.main(["solve", "--trajectory", str(p), "--out", str(tmp_path / name), "-q"]) == 0
    files = sorted(x.name for x in (tmp_path / "a").iterdir())
    assert "timing.json" in files and "results.npz" in files
    import json

    for name in files:
        if name not in ("timing.json", "manifest.json"):
            assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), (
                name
            )
    # the manifests differ only in the hash of timing.json (the elapsed time)
    m_a, m_b = (json.loads((tmp_path / n / "manifest.json").read_text()) for n in ("a", "b"))
    m_a["files"].pop("timing.json"), m_b["files"].pop("timing.json")
    assert m_a == m_b and sorted(m_a["files"]) == [
        f for f in files if f not in ("timing.json", "manifest.json")
    ]

    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["rapm_pin_version"] == rp.__version__
    assert s["mechanism"]["sha256"] == mech.sha256
    assert s["settings"]["method"] == "denoc" and s["settings"]["smoothing"] == 0.0
