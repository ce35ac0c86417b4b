"""One test per defect of the third reliability pass (issue 24).

The real-time call survives bad readings and bad arrays, valid physics (zero gravity) is never
refused, NaN never passes the sanity bound, and the CLI protects its inputs and its console.
"""

import os

import numpy as np
import pytest
from test_reliability_defects import rapm  # the CLI run in-process

import rapm_pin as rp
from rapm_pin.kernels import online as online_kernel
from rapm_pin.online import OnlineInverseDynamics, Status


@pytest.fixture(scope="module")
def chew(mech, traj):
    return rp.inverse_dynamics(mech, traj)


def _state(chew, traj, n):
    """The joint-space state of sample ``n`` as fresh float64 arrays."""
    return (
        chew.theta[n].copy(),
        chew.theta_d[n].copy(),
        chew.theta_dd[n].copy(),
        traj.bite_force[n].copy(),
    )


# ---- 1: a bad encoder reading does not disable the online call --------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_1_warm_start_survives_a_non_finite_crank_angle(mech, traj, chew, bad):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    tau, hkp = np.empty(6), np.empty(2)
    theta, theta_d, theta_dd, bite = _state(chew, traj, 1000)
    reading = theta.copy()
    reading[0] = bad
    assert o.compute(reading, theta_d, theta_dd, bite, tau, hkp) == Status.NON_FINITE_INPUT
    np.testing.assert_array_equal(o.q[0], traj.q[1000])  # the warm start is kept
    for n in (1000, 1001):  # the next valid sample recovers
        theta, theta_d, theta_dd, bite = _state(chew, traj, n)
        assert o.compute(theta, theta_d, theta_dd, bite, tau, hkp) == Status.OK
        np.testing.assert_allclose(tau, chew.tau[n], rtol=0, atol=1e-10 * np.abs(chew.tau).max())
    with pytest.raises(rp.OptionError, match=r"^theta must be finite"):
        o.solve(reading, theta_d, theta_dd)
    r = o.solve(*_state(chew, traj, 1002))
    np.testing.assert_allclose(r.tau, chew.tau[1002], rtol=0, atol=1e-10 * np.abs(chew.tau).max())


def test_1_non_finite_rate_or_bite_keeps_the_warm_start(mech, traj, chew):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    tau, hkp = np.empty(6), np.empty(2)
    theta, theta_d, theta_dd, bite = _state(chew, traj, 1000)
    for k, arr in enumerate((theta_d, theta_dd, bite)):
        bad = [theta_d, theta_dd, bite]
        bad[k] = arr.copy()
        bad[k][-1] = np.nan
        assert o.compute(theta, *bad, tau, hkp) == Status.NON_FINITE_INPUT
    np.testing.assert_array_equal(o.q[0], traj.q[1000])
    q = np.empty(4)
    reading = theta.copy()
    reading[3] = np.nan
    assert o.forward_kinematics(reading, q) == Status.NON_FINITE_INPUT
    assert o.compute(theta, theta_d, theta_dd, bite, tau, hkp) == Status.OK


# ---- 2 and 5: every array is checked, never read or written past its end ---------------------
def test_2_short_outputs_are_refused_and_untouched(mech, traj, chew):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    theta, theta_d, theta_dd, bite = _state(chew, traj, 1000)
    buf = np.zeros(8)
    tau, hkp = np.empty(6), np.empty(2)
    assert o.compute(theta, theta_d, theta_dd, bite, buf[:5], hkp) == Status.INVALID_OUTPUT
    assert o.compute(theta, theta_d, theta_dd, bite, tau, buf[:1]) == Status.INVALID_OUTPUT
    np.testing.assert_array_equal(buf, 0.0)
    assert o.forward_kinematics(theta, np.empty(3)) == Status.INVALID_OUTPUT


@pytest.mark.parametrize("which", [0, 1, 2, 3])
@pytest.mark.parametrize("size", [0, 5, 7])
def test_2_inputs_of_the_wrong_length_are_refused(mech, traj, chew, which, size):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    args = list(_state(chew, traj, 1000))
    args[which] = np.ones(size)
    tau, hkp = np.full(6, 7.0), np.full(2, 7.0)
    assert o.compute(*args, tau, hkp) == Status.INVALID_INPUT
    np.testing.assert_array_equal(tau, 7.0)
    np.testing.assert_array_equal(o.q[0], traj.q[1000])


def test_5_read_only_and_2d_arrays_are_statuses_not_typing_errors(mech, traj, chew):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    theta, theta_d, theta_dd, bite = _state(chew, traj, 1000)
    read_only = np.empty(6)
    read_only.flags.writeable = False
    hkp = np.empty(2)
    assert o.compute(theta, theta_d, theta_dd, bite, read_only, hkp) == Status.INVALID_OUTPUT
    assert o.compute(theta[None], theta_d, theta_dd, bite, np.empty(6), hkp) == (
        Status.INVALID_INPUT
    )
    assert o.compute(["a"] * 6, theta_d, theta_dd, bite, np.empty(6), hkp) == Status.INVALID_INPUT
    assert o.compute(theta, theta_d, theta_dd, bite, np.empty(6, np.float32), hkp) == (
        Status.INVALID_OUTPUT
    )


def test_5_solve_names_the_argument(mech, traj, chew):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    theta, theta_d, theta_dd, bite = _state(chew, traj, 1000)
    with pytest.raises(rp.OptionError, match=r"^theta must have shape \(6,\), got shape \(5,\)$"):
        o.solve(theta[:5], theta_d, theta_dd)
    with pytest.raises(rp.OptionError, match=r"^bite_force must have shape \(3,\)"):
        o.solve(theta, theta_d, theta_dd, np.zeros(2))


# ---- 6: no JIT compile after the warm-up --------------------------------------------------------
def test_6_no_compile_after_warmup_for_any_input_layout(mech, traj, chew):
    o = OnlineInverseDynamics(mech, q0=traj.q[1000])
    compiled = (
        len(online_kernel.inverse_dynamics.signatures),
        len(online_kernel.forward_kinematics.signatures),
    )
    theta, theta_d, theta_dd, _ = _state(chew, traj, 1000)
    bite = traj.bite_force[1000]  # the README's example: a read-only row
    assert not bite.flags.writeable
    read_only = theta.copy()
    read_only.flags.writeable = False
    strided = np.repeat(theta, 2)[::2]
    tau, hkp = np.empty(6), np.empty(2)
    expected = chew.tau[1000]
    scale = 1e-10 * np.abs(chew.tau).max()
    for th in (read_only, theta.astype(np.float32), list(theta), strided):
        o.q[0] = traj.q[1000]
        assert o.compute(th, theta_d, theta_dd, bite, tau, hkp) == Status.OK
        tol = (
            1e-4 * np.abs(chew.tau).max()
            if isinstance(th, np.ndarray) and (th.dtype == np.float32)
            else scale
        )
        np.testing.assert_allclose(tau, expected, rtol=0, atol=tol)
    o.q[0] = traj.q[1000]
    integer = np.zeros(3, dtype=np.int64)
    assert o.compute(theta, theta_d, theta_dd, integer, tau, hkp) == Status.OK
    strided_tau, strided_hkp = np.zeros(12)[::2], np.zeros(4)[::2]
    o.q[0] = traj.q[1000]
    assert o.compute(theta, theta_d, theta_dd, bite, strided_tau, strided_hkp) == Status.OK
    np.testing.assert_allclose(strided_tau, expected, rtol=0, atol=scale)
    q = np.zeros(8)[::2]
    assert o.forward_kinematics(read_only, q) == Status.OK
    assert (
        len(online_kernel.inverse_dynamics.signatures),
        len(online_kernel.forward_kinematics.signatures),
    ) == compiled


# ---- 8: constructor arguments -------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"sanity_factor": -1}, r"^sanity_factor must be > 0"),
        ({"sanity_factor": float("nan")}, r"^sanity_factor must be > 0"),
        ({"max_iter": 0}, r"^max_iter must be a positive integer, got 0$"),
        ({"max_iter": 2.5}, r"^max_iter must be a positive integer"),
        ({"cond_limit": 0}, r"^cond_limit must be a number > 0, got 0$"),
        ({"cond_limit": 1.0}, r"^cond_limit must be > 1"),
        ({"step_tol": -1}, r"^step_tol must be a finite number > 0, got -1$"),
        ({"residual_limit": float("nan")}, r"^residual_limit must be a finite number > 0"),
        ({"q0": [0.0, 0.0, 0.0]}, r"^q0 must have shape \(4,\), got shape \(3,\)$"),
        ({"q0": [0.0, np.nan, 0.0, 0.0]}, r"^q0 must be finite"),
    ],
)
def test_8_constructor_arguments_are_checked(mech, kwargs, message):
    with pytest.raises(rp.OptionError, match=message):
        OnlineInverseDynamics(mech, warmup=False, **kwargs)


def test_8_no_sanity_bound_is_accepted(mech, traj, chew):
    o = OnlineInverseDynamics(mech, traj.q[100], sanity_factor=None)
    tau, hkp = np.empty(6), np.empty(2)
    theta, theta_d, _, bite = _state(chew, traj, 100)
    assert o.compute(theta, theta_d, np.full(6, 1e9), bite, tau, hkp) == Status.OK


# ---- 3: NaN never passes the sanity bound; weights are scale-free -----------------------------
def test_3_tiny_weights_give_the_unit_weight_torques(mech, traj):
    sub = traj.slice(560, 660)
    unit = rp.inverse_dynamics(
        mech, sub, distribution="weighted", distribution_options={"weights": [1.0] * 6}
    )
    for solver in ("exact", "library"):
        tiny = rp.inverse_dynamics(
            mech,
            sub,
            distribution="weighted",
            distribution_options={"weights": [1e-300] * 6, "solver": solver},
        )
        assert np.all(np.isfinite(tiny.tau))
        np.testing.assert_allclose(tiny.tau, unit.tau, rtol=0, atol=1e-9 * np.abs(unit.tau).max())
    o = OnlineInverseDynamics(
        mech, sub.q[0], distribution="weighted", distribution_options={"weights": [1e-300] * 6}
    )
    r = o.solve(unit.theta[0], unit.theta_d[0], unit.theta_dd[0], sub.bite_force[0])
    np.testing.assert_allclose(r.tau, unit.tau[0], rtol=0, atol=1e-9 * np.abs(unit.tau).max())


@pytest.mark.parametrize("factor", [1e3, np.inf])
def test_3_a_nan_result_is_refused_by_the_bound(mech, traj, factor):
    from rapm_pin.solve import check_sanity

    tau = np.zeros((4, 6))
    hkp = np.zeros((4, 2))
    tau[2, 1] = np.nan
    with pytest.raises(rp.ImplausibleResultError, match=r"^sample 2: the result is not finite"):
        check_sanity(mech, tau, hkp, np.zeros((4, 3)), factor)
    tau[2, 1] = 0.0
    hkp[1, 0] = np.inf
    with pytest.raises(rp.ImplausibleResultError, match=r"^sample 1: the result is not finite"):
        check_sanity(mech, tau, hkp, np.zeros((4, 3)), factor)


# ---- 4: zero gravity and no bite force is valid physics ---------------------------------------
def _zero_gravity(mech):
    import dataclasses

    return dataclasses.replace(mech, gravity=np.zeros(3))


def _no_bite(traj):
    return rp.Trajectory(
        t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd, bite_force=np.zeros_like(traj.bite_force)
    )


def test_4_zero_gravity_through_every_method(mech, traj):
    bench = _zero_gravity(mech)
    sub = _no_bite(traj.slice(500, 900))
    sols = {m: rp.inverse_dynamics(bench, sub, m) for m in ("denoc", "lagrange", "pinocchio")}
    ref = sols["denoc"]
    scale = np.abs(ref.tau).max()
    assert scale > 0  # the inertial torques alone
    for name, sol in sols.items():
        np.testing.assert_allclose(sol.tau, ref.tau, rtol=0, atol=1e-9 * scale, err_msg=name)
        np.testing.assert_allclose(
            sol.hkp_force, ref.hkp_force, rtol=0, atol=1e-9 * np.abs(ref.hkp_force).max()
        )
    # with gravity the torques differ by the gravity load: the zero-gravity run is not a no-op
    assert np.abs(rp.inverse_dynamics(mech, sub).tau - ref.tau).max() > 10 * scale
    # the online call too, at rest (all torques zero) and in motion
    o = OnlineInverseDynamics(bench, sub.q[0])
    tau, hkp = np.empty(6), np.empty(2)
    for n in (0, 200):
        th, thd, thdd = ref.theta[n].copy(), ref.theta_d[n].copy(), ref.theta_dd[n].copy()
        assert o.compute(th, thd, thdd, np.zeros(3), tau, hkp) == Status.OK
        np.testing.assert_allclose(tau, ref.tau[n], rtol=0, atol=1e-9 * scale)
    assert o.compute(th, np.zeros(6), np.zeros(6), np.zeros(3), tau, hkp) == Status.OK
    np.testing.assert_allclose(tau, 0.0, rtol=0, atol=1e-12)


def test_4_zero_gravity_rapm_solve(tmp_path, capsys, traj):
    from rapm_pin.mechanism import reference_mechanism_path
    from rapm_pin.trajectory import trajectory_csv_text

    text = reference_mechanism_path().read_text()
    assert "gravity = [0.0, 0.0, -9.81]" in text
    mfile = tmp_path / "bench.toml"
    mfile.write_text(text.replace("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, 0.0]"))
    tfile = tmp_path / "still.csv"
    tfile.write_text(trajectory_csv_text(_no_bite(traj.slice(500, 700))))
    out = tmp_path / "out"
    code, _, err = rapm(
        capsys, "solve", "--mechanism", mfile, "--trajectory", tfile, "--out", out, "-q"
    )
    assert code == 0, err
    tau = np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1)[:, 1:]
    assert np.all(np.isfinite(tau)) and np.abs(tau).max() > 0


# ---- 9: the earliest bad sample over all checks ------------------------------------------------
def _ramped_out(traj):
    """X ramped out of the workspace from sample 1000 (a condyle leaves first, at 1261)."""
    sub = traj.slice(0, 3000)
    q, qd = sub.q.copy(), sub.qd.copy()
    q[:, 0] += np.clip(np.arange(3000) - 1000, 0, None) * 2e-5
    qd[1000:, 0] += 2e-5 / np.median(np.diff(sub.t))
    return rp.Trajectory(t=sub.t, q=q, qd=qd, qdd=sub.qdd, bite_force=sub.bite_force)


def test_9_first_bad_sample_over_all_checks(tmp_path, capsys, mech, traj):
    bad = _ramped_out(traj)
    first = next(  # sample by sample: the first pose any check refuses
        n for n in range(1000, 3000) if _fails(mech, bad.slice(n, n + 1))
    )
    assert first == 1261
    for method in ("denoc", "lagrange", "pinocchio"):
        with pytest.raises(rp.WorkspaceError, match=r"^sample 1261 \(t = 1\.261 s\): left condyle"):
            rp.inverse_dynamics(mech, bad, method)
    from rapm_pin.trajectory import trajectory_csv_text

    p = tmp_path / "ramp.csv"
    p.write_text(trajectory_csv_text(bad, derivatives=False))
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "out", "-q")
    assert code == 2 and "sample 1261 (t = 1.261 s): left condyle" in err


def _fails(mech, traj):
    try:
        rp.inverse_dynamics(mech, traj)
    except rp.WorkspaceError:
        return True
    return False


def test_9_an_absurd_result_before_a_workspace_error_in_the_same_chunk(mech, traj):
    bad = _ramped_out(traj)
    qdd = bad.qdd.copy()
    qdd[300] = [1e5, 1e5, 1e6, 1e6]  # absurd at 300; the workspace is left at 1261
    absurd = rp.Trajectory(
        t=bad.t, q=bad.q, qd=bad.qd, qdd=qdd, bite_force=bad.bite_force, check_units=False
    )
    with pytest.raises(rp.ImplausibleResultError, match=r"^sample 300 \(t = 0\.3 s\)"):
        rp.inverse_dynamics(mech, absurd)


# ---- 7: API argument errors are RapmError subclasses naming the argument ----------------------
@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(viscous_friction=[1e-4, 2e-4]), r"viscous_friction: must be a number or 6 numbers"),
        (dict(coulomb_friction="abc"), r"coulomb_friction: must be a number or 6 numbers"),
        (dict(coulomb_velocity=[[1.0]]), r"coulomb_velocity: must be a number or 6 numbers"),
    ],
)
def test_7_with_friction_errors_are_mechanism_errors(mech, kwargs, message):
    with pytest.raises(rp.MechanismError, match=message):
        mech.with_friction(**kwargs)


@pytest.mark.parametrize(
    "call,message",
    [
        (lambda m: rp.kinematics.inverse_kinematics(m, np.zeros(3)), r"^q must have shape \(4,\)"),
        (lambda m: rp.kinematics.forward_kinematics(m, np.zeros(5)), r"^theta must have shape"),
        (lambda m: rp.kinematics.parasitic(m, np.zeros((2, 3))), r"^q must have shape \(4,\)"),
        (lambda m: rp.kinematics.parasitic(m, "abc"), r"^q must be numbers of shape \(4,\)"),
    ],
)
def test_7_kinematics_shape_errors_are_option_errors(mech, call, message):
    with pytest.raises(rp.OptionError, match=message):
        call(mech)


# ---- 11: strings in TOML arrays, --weights without weighted, tiny weights ----------------------
def test_11_strings_inside_toml_arrays_are_refused(tmp_path, capsys):
    from rapm_pin.mechanism import reference_mechanism_path

    text = reference_mechanism_path().read_text()
    old = "G = [0.029107983736949443, 0.055720775535473555, 0.0320240582155769]"
    assert old in text
    p = tmp_path / "strings.toml"
    p.write_text(text.replace(old, 'G = ["0.029107983736949443", 0.0557, 0.0320]', 1))
    with pytest.raises(
        rp.MechanismError, match=r"chain\[0\]\.G: must be an array of numbers .*str"
    ):
        rp.load_mechanism(p)
    code, _, err = rapm(capsys, "solve", "--mechanism", p, "--out", tmp_path / "out", "-q")
    assert code == 2 and "G: must be an array of numbers of shape (3,), got str '0.0291" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_11_weights_need_the_weighted_distribution(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = rapm(capsys, "solve", "--weights", "1,1,1,1,1,2", "--out", out, "-q")
    assert code == 2
    assert "--weights applies to --distribution weighted only (got --distribution min-norm)" in err
    assert not out.exists()


def test_11_tiny_weights_through_rapm_solve(tmp_path, capsys, traj):
    from rapm_pin.trajectory import trajectory_csv_text

    tfile = tmp_path / "bite.csv"
    tfile.write_text(trajectory_csv_text(traj.slice(560, 700)))
    taus = []
    for w in ("1e-300", "1"):
        out = tmp_path / f"out{w}"
        args = ("solve", "--trajectory", tfile, "--distribution", "weighted", "--out", out, "-q")
        code, _, err = rapm(capsys, *args, "--weights", ",".join([w] * 6))
        assert code == 0, err
        taus.append(np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1))
    np.testing.assert_allclose(taus[0], taus[1], rtol=0, atol=1e-9 * np.abs(taus[1]).max())


# ---- 10: no command overwrites or deletes its own input ----------------------------------------
def test_10_solve_force_never_deletes_its_input(tmp_path, capsys, traj):
    from rapm_pin.trajectory import trajectory_csv_text

    out = tmp_path / "D"
    code, _, err = rapm(capsys, "solve", "--trajectory", _csv(tmp_path, traj), "--out", out, "-q")
    assert code == 0, err
    # the user keeps the trajectory beside the results of the previous run
    p = out / "trajectory.csv"
    text = trajectory_csv_text(traj.slice(0, 100))
    p.write_text(text)
    for force in ("--force", "--force-all"):
        code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", out, force, "-q")
        assert code == 2
        assert f"{out}: output directory holds the input file {p} of this command" in err
        assert p.read_text() == text
    nested = out / "sub" / "bench.toml"  # also deeper inside, and for the mechanism file
    nested.parent.mkdir()
    from rapm_pin.mechanism import reference_mechanism_path

    nested.write_text(reference_mechanism_path().read_text())
    code, _, err = rapm(capsys, "solve", "--mechanism", nested, "--out", out, "--force-all", "-q")
    assert code == 2 and f"holds the input file {nested}" in err and nested.exists()


def _csv(tmp_path, traj):
    from rapm_pin.trajectory import trajectory_csv_text

    p = tmp_path / "in.csv"
    p.write_text(trajectory_csv_text(traj.slice(0, 100)))
    return p


@pytest.mark.parametrize(
    "command",
    [
        ["simulate", "--trajectory", "{input}", "--duration", "0.05"],
        ["identify", "--joints", "{input}", "--torques", "{input}"],
        ["excite", "--mechanism", "{input}", "--duration", "1"],
        ["compare", "--trajectory", "{input}"],
    ],
)
def test_10_every_command_with_out_refuses_its_input_inside(tmp_path, capsys, command):
    from rapm_pin.mechanism import reference_mechanism_path

    out = tmp_path / "D"
    out.mkdir()
    p = out / "input.toml"
    p.write_text(reference_mechanism_path().read_text())
    args = [a.replace("{input}", str(p)) for a in command]
    code, _, err = rapm(capsys, *args, "--out", out, "--force-all", "-q")
    assert code == 2
    assert f"{out}: output directory holds the input file {p}" in err
    assert p.exists() and sorted(os.listdir(out)) == ["input.toml"]


def test_10_single_file_outputs_refuse_their_input(tmp_path, capsys):
    from rapm_pin.mechanism import reference_mechanism_path

    p = tmp_path / "m.toml"
    text = reference_mechanism_path().read_text()
    p.write_text(text)
    code, _, err = rapm(capsys, "urdf", p, "-o", p, "--force")
    assert code == 2 and f"{p}: is the input file {p} of this command" in err
    assert p.read_text() == text


# ---- 12: long inputs: bounded memory, streamed outputs, progress, a quiet console -------------
def test_12_the_solve_keeps_only_its_results(mech):
    """The chunks' intermediates (~1.6 kB a sample of chain kinematics) are not kept."""
    import tracemalloc

    long = rp.reference_trajectory(duration=40.0)  # 40001 samples
    rp.inverse_dynamics(mech, rp.reference_trajectory(duration=0.1))  # kernels loaded first
    tracemalloc.start()
    sol = rp.inverse_dynamics(mech, long)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    kept = sum(
        a.nbytes
        for a in (sol.tau, sol.hkp_force, sol.theta, sol.theta_d, sol.theta_dd, sol.tau_friction)
    )
    chunk = 2000 * 4000  # one chunk's intermediates: 2000 samples, a few kB each
    assert peak < kept + 3 * chunk, (peak / 1e6, kept / 1e6)


def test_12_streamed_csv_is_the_same_text(tmp_path, monkeypatch):
    from rapm_pin import io as rio

    rng = np.random.default_rng(3)
    t = np.arange(1001) * 1e-3
    columns = [t, rng.standard_normal((1001, 6)) * 1e-7, np.arange(1001)]
    header = ["t"] + [f"c{k}" for k in range(6)] + ["n"]
    monkeypatch.setattr(rio, "CSV_CHUNK_ROWS", 64)  # many chunks, a partial last one
    seen = []
    rio.write_csv(tmp_path / "a.csv", header, columns, lambda done, total: seen.append(done))
    assert (tmp_path / "a.csv").read_text() == rio.csv_text(header, columns)
    assert seen[-1] == 1001 and len(seen) == 16


def test_12_progress_through_writing_and_plotting(tmp_path, capsys, traj):
    from rapm_pin.trajectory import trajectory_csv_text

    p = tmp_path / "in.csv"
    p.write_text(trajectory_csv_text(traj.slice(0, 300)))
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "out")
    assert code == 0, err
    for line in (
        "writing torques.csv: 300/300 samples",
        "writing joints.csv: 300/300 samples",
        "writing results.npz: 12/12 arrays",
        "plotting: 5/5 plots",  # torques, torque norm, HKP forces, pose, bite force
    ):
        assert line in err


def test_12_plots_of_long_runs_are_thinned_to_the_same_envelope():
    from rapm_pin import plots

    t = np.linspace(0.0, 1000.0, 1_000_001)
    y = np.column_stack([np.sin(t), np.where(np.arange(t.size) == 777_777, 5.0, 0.0)])
    tt, yy = plots._thin(t, y)
    assert tt.shape[0] <= plots.MAX_PLOT_POINTS and yy.shape == (tt.shape[0], 2)
    assert np.all(np.diff(tt) >= 0) and tt[0] == t[0] and tt[-1] == t[-1]
    np.testing.assert_array_equal(yy.max(axis=0), y.max(axis=0))  # a one-sample spike survives
    np.testing.assert_array_equal(yy.min(axis=0), y.min(axis=0))
    short_t, short_y = plots._thin(t[:100], y[:100])
    assert short_t is not None and short_y.shape == (100, 2)


def test_12_matplotlib_user_warnings_stay_off_the_console(tmp_path):
    import warnings
    from types import SimpleNamespace

    from rapm_pin import plots

    t = np.linspace(0.0, 1.0, 50)
    perfect = SimpleNamespace(  # a controller without error: nothing to draw on a log axis
        t=t,
        x=np.zeros((50, 4)),
        x_ref=np.zeros((50, 4)),
        incisor=np.zeros((50, 3)),
        incisor_ref=np.zeros((50, 3)),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plots.plot_tracking(tmp_path / "tracking.png", {"computed-torque": perfect})
    assert [str(w.message) for w in caught] == []
    assert (tmp_path / "tracking.png").stat().st_size > 0


def test_12_the_benchmark_measures_a_long_solve():
    from rapm_pin import benchmark

    r = benchmark.long_run(1001)
    assert r["samples"] == 1001 and r["csv_MB"] > 0.2
    assert r["peak_rss_MB"] > 50 and r["cpu_s"] > 0 and r["wall_s"] > 0
