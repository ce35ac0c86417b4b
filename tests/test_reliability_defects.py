"""One test per defect of the second reliability pass (issue 14).

Each starts from a generated input and asserts the exact exit status, a one-line message naming
the problem, and the files left behind.
"""

import json
import os
import stat
import tomllib

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import cli, kinematics
from rapm_pin.kinematics import incisor_position
from rapm_pin.mechanism import reference_mechanism_path
from rapm_pin.trajectory import trajectory_csv_text

REFERENCE_TEXT = reference_mechanism_path().read_text()


def rapm(capsys, *args):
    """Run the CLI in-process: (exit status, stdout, stderr); argparse errors give status 2 too."""
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rapm {command}: error: "), err
    assert "Traceback" not in err
    return lines[0]


def write_csv(path, traj, **kw):
    path.write_text(trajectory_csv_text(traj, **kw))
    return path


# ---------------------------------------------------------------------------------------
# 1. near-duplicate time stamps, jumps: spacing, rate bounds and the sanity bound
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("gap", [1e-13, 1e-6, 1e-4])
def test_1_near_duplicate_time_stamp_is_refused(tmp_path, capsys, traj, gap):
    sub = traj.slice(0, 200)
    t = sub.t.copy()
    t[100] = t[99] + gap
    bad = rp.Trajectory(
        t=t, q=sub.q, qd=sub.qd, qdd=sub.qdd, bite_force=sub.bite_force, check_units=False
    )
    p = write_csv(tmp_path / "dup.csv", bad, derivatives=False)
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "out", "-q")
    assert code == 2
    line = one_line_error(err, "solve")
    assert (
        f"{p}: line 102: column 't': time step {gap:.3g} s after t = 0.099 s"
        f" is shorter than 0.25 of the median" in line
    )
    assert not (tmp_path / "out").exists()


def test_1_jump_in_the_incisor_path_is_refused(tmp_path, capsys, mech, traj):
    sub = traj.slice(600, 800)
    path = incisor_position(mech, sub.q)
    path[100:, 2] -= 0.03  # a 3 cm jump between two samples
    p = tmp_path / "jump.csv"
    np.savetxt(p, np.column_stack([sub.t, path]), delimiter=",", header="t,x,y,z", comments="")
    code, _, err = rapm(capsys, "solve", "--incisor", p, "--out", tmp_path / "out", "-q")
    assert code == 2
    line = one_line_error(err, "solve")
    assert (
        "a jump in the path, near-duplicate times or wrong units" in line
        or "no real crank solution" in line
    )
    assert not (tmp_path / "out").exists()


def test_1_sanity_bound_names_the_sample(mech, traj):
    """Accelerations far beyond any chew (unit checks off): the sanity bound of rapm_pin.sanity."""
    sub = traj.slice(0, 50)
    qdd = sub.qdd.copy()
    qdd[30] = [1e5, 1e5, 1e6, 1e6]  # m/s^2, rad/s^2
    bad = rp.Trajectory(
        t=sub.t, q=sub.q, qd=sub.qd, qdd=qdd, bite_force=sub.bite_force, check_units=False
    )
    with pytest.raises(
        rp.ImplausibleResultError,
        match=r"^sample 30 \(t = 0\.03 s\): \|tau\| = .* N\*m is .* times "
        r"the static scale \(bound 1000",
    ) as e:
        rp.inverse_dynamics(mech, bad)
    assert e.value.sample == 30 and isinstance(e.value, rp.WorkspaceError)
    sol = rp.inverse_dynamics(mech, bad, sanity_factor=None)  # overridable
    from rapm_pin.sanity import static_scales

    tau_s, _ = static_scales(mech, bad.bite_force)
    assert np.max(np.abs(sol.tau[30])) > 1e3 * tau_s[30]
    assert (
        np.max(np.abs(sol.tau[:30]) / tau_s[:30, None]) < 1.0
    )  # the unchanged samples are ordinary


# ---------------------------------------------------------------------------------------
# 2. --force leaves no stale file
# ---------------------------------------------------------------------------------------
def test_2_force_replaces_exactly_the_previous_run(tmp_path, capsys, traj):
    p = write_csv(tmp_path / "chew.csv", traj.slice(500, 560))
    out = tmp_path / "out"
    assert rapm(capsys, "solve", "--trajectory", p, "--out", out, "-q")[0] == 0
    first = json.loads((out / "manifest.json").read_text())
    assert "hkp_forces.csv" in first["files"]
    p2 = write_csv(tmp_path / "short.csv", traj.slice(500, 506))
    assert (
        rapm(
            capsys,
            "solve",
            "--trajectory",
            p2,
            "--counterpart",
            "--format",
            "csv",
            "--out",
            out,
            "--force",
            "-q",
        )[0]
        == 0
    )
    manifest = json.loads((out / "manifest.json").read_text())
    present = sorted(f.name for f in out.iterdir())
    assert present == sorted([*manifest["files"], "manifest.json"])
    assert (
        "hkp_forces.csv" not in present and "results.npz" not in present
    )  # the RAPM run's files are gone
    assert json.loads((out / "summary.json").read_text())["kind"] == "6RSS"
    assert np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1).shape == (6, 7)
    for name, entry in manifest["files"].items():
        import hashlib

        data = (out / name).read_bytes()
        assert entry == {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


# ---------------------------------------------------------------------------------------
# 3. bad options: status 2 and one line, never a traceback
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, message",
    [
        (
            ("solve", "--weights", "1,2,3"),
            "weights must be 6 positive numbers (one per chain), got [1.0, 2.0, 3.0]",
        ),
        (("solve", "--weights", "1,-1,1,1,1,1"), "weights must be 6 positive numbers"),
        (("solve", "--distribution", "bounded"), "bounded needs torque limits: --torque-limit"),
        (
            ("solve", "--torque-limit", "1,1,1"),
            "torque_limit must be one value or 6 (one per chain, N*m), got [1.0, 1.0, 1.0]",
        ),
        (("solve", "--torque-limit", "0"), "torque_limit must be positive (N*m), got [0.0]"),
        (
            ("solve", "--counterpart", "--distribution", "min-max"),
            "the 6RSS counterpart has no redundancy",
        ),
        (
            ("compare", "--distributions", "--torque-limit", "1,1"),
            "torque_limit must be one value or 6",
        ),
        (("compare", "--distributions", "--weights", "1,2"), "weights must be 6 positive numbers"),
    ],
)
def test_3_bad_options_are_one_line_errors(tmp_path, capsys, mech, args, message):
    assert mech.torque_limits is None  # the packaged model has none: bounded needs --torque-limit
    code, _, err = rapm(capsys, *args, "--out", tmp_path / "out", "-q")
    assert code == 2
    assert message in one_line_error(err, args[0])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args",
    [
        ("--smoothing", "inf"),
        ("--smoothing", "-1"),
        ("--margin", "nan"),
        ("--torque-limit", "1,nan"),
    ],
)
def test_3_14_non_finite_option_values_are_refused_by_the_parser(tmp_path, capsys, args):
    code, _, err = rapm(capsys, "solve", *args, "--out", tmp_path / "out")
    assert code == 2
    assert f"argument {args[0]}: expected" in err.strip().splitlines()[-1]
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------
# 5. interrupted runs leave nothing that looks finished
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("signal_exc, status", [(KeyboardInterrupt, 130), (cli.Terminated, 143)])
def test_5_interrupt_while_writing_rolls_back(
    tmp_path, capsys, traj, monkeypatch, signal_exc, status
):
    from rapm_pin import plots

    p = write_csv(tmp_path / "chew.csv", traj.slice(500, 540))
    out = tmp_path / "out"
    assert rapm(capsys, "solve", "--trajectory", p, "--out", out, "-q")[0] == 0
    old = {f.name: f.read_bytes() for f in out.iterdir()}

    def interrupted(*a, **k):
        raise signal_exc()

    monkeypatch.setattr(
        plots, "plot_pose", interrupted
    )  # after the tables and summary.json are written
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", out, "--force", "-q")
    assert code == status and err.strip() in ("rapm: interrupted", "rapm: terminated")
    assert (
        sorted(os.listdir(out)) == []
    )  # neither the old run nor a partial new one, no temporary file
    monkeypatch.undo()
    assert (
        rapm(capsys, "solve", "--trajectory", p, "--out", out, "-q")[0] == 0
    )  # the directory is usable again
    assert sorted(f.name for f in out.iterdir()) == sorted(old)
    monkeypatch.setattr(plots, "plot_pose", interrupted)
    assert rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "fresh", "-q")[0] == status
    assert not (tmp_path / "fresh").exists()  # created by the run, removed with it


# ---------------------------------------------------------------------------------------
# 6, 9, 10. mechanism files: safe names, unknown keys, BOM
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["masseter,L", 'masseter"L', "masseter<L", "1st", "a b"])
def test_6_unsafe_chain_names_are_refused(tmp_path, capsys, name):
    f = tmp_path / "m.toml"
    f.write_text(REFERENCE_TEXT.replace('name = "masseter_L"', f"name = {json.dumps(name)}", 1))
    code, _, err = rapm(capsys, "check", f)
    assert code == 2
    assert one_line_error(err, "check").startswith(
        f"rapm check: error: {f}: chain[0].name: {name!r}"
        f" is not a safe name (a letter, then letters, digits"
    )


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            ("crank_mass = 0.020", "crank_mass = 0.020\ntorque_limt = 0.5"),
            "chain[0].torque_limt: unknown key (did you mean 'torque_limit'?)",
        ),
        (
            ("mass = 0.30", "mass = 0.30\nmas = 3.0"),
            "end_effector.mas: unknown key (did you mean 'mass'?)",
        ),
        (
            ("gravity =", 'units = "mm"\ngravity ='),
            "units: unknown key; accepted: gravity, hkp, end_effector, chain",
        ),
        (("p1 = -1.1", "p1 = -1.1\np_2 = 0"), "hkp.p_2: unknown key (did you mean 'p2'?)"),
    ],
)
def test_9_unknown_keys_are_errors_with_a_hint(tmp_path, capsys, edit, message):
    f = tmp_path / "m.toml"
    f.write_text(REFERENCE_TEXT.replace(*edit, 1))
    code, _, err = rapm(capsys, "check", f)
    assert code == 2
    assert one_line_error(err, "check").startswith(f"rapm check: error: {f}: {message}")


def test_10_utf8_bom_is_accepted(tmp_path, mech, traj):
    f = tmp_path / "m.toml"
    f.write_bytes(b"\xef\xbb\xbf" + REFERENCE_TEXT.encode())
    loaded = rp.load_mechanism(f)
    assert loaded.chain_names == mech.chain_names
    np.testing.assert_array_equal(loaded.G, mech.G)
    c = tmp_path / "c.csv"
    c.write_bytes(b"\xef\xbb\xbf" + trajectory_csv_text(traj.slice(0, 20)).encode())
    np.testing.assert_array_equal(rp.read_trajectory_csv(c).q, traj.q[:20])


# ---------------------------------------------------------------------------------------
# 7. derivative columns and time units are checked
# ---------------------------------------------------------------------------------------
def _with(traj, **changes):
    fields = dict(t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd, bite_force=traj.bite_force)
    return rp.Trajectory(**(fields | changes), check_units=False)


@pytest.mark.parametrize(
    "case, message",
    [
        (
            "degrees",
            r"column '(alpha|beta)_d': rates do not match the positions '(alpha|beta)'"
            r" \(integral off by .* "
            r"tolerance 5 %\) \(degrees per second\? give radians and seconds\)",
        ),
        ("zeros", r"column '\w+_d': rates do not match the positions '\w+' .* \(all zero\)"),
        ("accelerations", r"column 'beta_dd': accelerations do not match the positions 'beta_d'"),
        (
            "milliseconds",
            r"median time step 1 s is longer than 0\.05 s:"
            r" times look like milliseconds; give seconds",
        ),
    ],
)
def test_7_derivative_columns_and_time_units_are_checked(tmp_path, capsys, traj, case, message):
    sub = traj.slice(500, 700)
    qd, qdd = sub.qd.copy(), sub.qdd.copy()
    if case == "degrees":
        bad = _with(
            sub,
            qd=np.column_stack([qd[:, :2], np.degrees(qd[:, 2:])]),
            qdd=np.column_stack([qdd[:, :2], np.degrees(qdd[:, 2:])]),
        )
    elif case == "zeros":
        bad = _with(sub, qd=0 * qd, qdd=0 * qdd)
    elif case == "accelerations":
        qdd[:, 3] *= -1
        bad = _with(sub, qdd=qdd)
    else:
        bad = _with(sub, t=1e3 * sub.t, qd=qd / 1e3, qdd=qdd / 1e6)
    p = write_csv(tmp_path / "bad.csv", bad)
    with pytest.raises(rp.TrajectoryError, match=f"^{p}: {message}"):
        rp.read_trajectory_csv(p)
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "out", "-q")
    assert code == 2 and one_line_error(err, "solve")
    assert not (tmp_path / "out").exists()
    write_csv(tmp_path / "good.csv", sub)
    rp.read_trajectory_csv(tmp_path / "good.csv")  # the untouched columns pass the same check


# ---------------------------------------------------------------------------------------
# 8. animate / view validate
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "case, message",
    [
        (
            "forward",
            r"far\.csv: sample (\d+) \(t = [\d.]+ s\):"
            r" left condyle at X = .* is outside hkp\.x_range",
        ),
        (
            "backward",
            r"far\.csv: sample (\d+) \(t = [\d.]+ s\):"
            r" (left|right) condyle at X = .* is outside hkp\.x_range",
        ),
    ],
)
@pytest.mark.parametrize("command", ["animate", "view"])
def test_8_animate_and_view_check_the_workspace(
    tmp_path, capsys, mech, traj, case, message, command
):
    import re

    sub = traj.slice(500, 900)
    u = np.linspace(0.0, 1.0, sub.n_samples)
    q = sub.q.copy()
    q[:, 0] += (0.05 if case == "forward" else -0.004) * (
        10 * u**3 - 15 * u**4 + 6 * u**5
    )  # leaves smoothly
    p = write_csv(tmp_path / "far.csv", _with(sub, q=q), derivatives=False)
    extra = ["--html", tmp_path / "a.html"] if command == "animate" else ["--no-wait"]
    code, _, err = rapm(capsys, command, "--trajectory", p, *extra)
    assert code == 2
    k = int(re.search(message, one_line_error(err, command)).group(1))
    kinematics.inverse_kinematics(
        mech, q[:k]
    )  # the first pose outside: every earlier one is inside
    with pytest.raises(rp.WorkspaceError):
        kinematics.inverse_kinematics(mech, q[k])
    assert not (tmp_path / "a.html").exists()


@pytest.mark.parametrize("fps", ["0", "-5", "nan"])
def test_8_fps_must_be_positive(tmp_path, capsys, fps):
    for command, extra in (("animate", ["--html", tmp_path / "a.html"]), ("view", ["--no-wait"])):
        code, _, err = rapm(capsys, command, "--fps", fps, *extra)
        assert code == 2 and "argument --fps: expected" in err.strip().splitlines()[-1]
    assert not (tmp_path / "a.html").exists()


def test_8_one_sample_trajectory_is_one_frame(tmp_path, capsys, traj):
    p = write_csv(tmp_path / "one.csv", traj.slice(700, 701))
    code, out, err = rapm(capsys, "animate", "--trajectory", p, "--html", tmp_path / "a.html")
    assert code == 0, err
    assert "a.html: 1 frames at 25 fps" in out and (tmp_path / "a.html").stat().st_size > 1000


# ---------------------------------------------------------------------------------------
# 12. simulate parameters
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, message",
    [
        (("--encoder-bits", "0"), "argument --encoder-bits: expected 1 to 48 bits, got 0"),
        (("--encoder-bits", "-3"), "argument --encoder-bits: expected 1 to 48 bits, got -3"),
        (("--encoder-bits", "2000"), "argument --encoder-bits: expected 1 to 48 bits, got 2000"),
        (("--duration", "0"), "argument --duration: expected a number > 0, got '0'"),
        (("--duration", "-1"), "argument --duration: expected a number > 0, got '-1'"),
        (
            ("--model-error", "mass=-150%"),
            "argument --model-error: the mass change must be finite and above -100%",
        ),
        (("--noise=-1e-5",), "argument --noise: expected a number >= 0"),
    ],
)
def test_12_simulate_parameters(tmp_path, capsys, args, message):
    code, _, err = rapm(capsys, "simulate", *args, "--out", tmp_path / "sim")
    assert code == 2 and message in err.strip().splitlines()[-1]
    assert not (tmp_path / "sim").exists()


def test_12_simulate_needs_two_samples(tmp_path, capsys, traj):
    p = write_csv(tmp_path / "one.csv", traj.slice(700, 701))
    code, _, err = rapm(capsys, "simulate", "--trajectory", p, "--out", tmp_path / "sim")
    assert code == 2
    assert one_line_error(err, "simulate").endswith(
        f"{p}: simulate needs at least 2 samples (the control period), got 1"
    )
    assert not (tmp_path / "sim").exists()


# ---------------------------------------------------------------------------------------
# 13. an unreachable incisor path is reported where it leaves the workspace
# ---------------------------------------------------------------------------------------
def test_13_unreachable_incisor_path_first_bad_sample(mech, traj):
    sub = traj.slice(0, 400)
    path = incisor_position(mech, sub.q)
    path[200:, 0] += 2e-4 * np.arange(200)  # drifts forward 0.2 mm per sample (in metres)
    with pytest.raises(rp.WorkspaceError) as e:
        rp.incisor_to_task(mech, sub.t, path, source="drift")
    k = e.value.sample
    assert 200 < k < 400 and "millimetres" not in str(e.value)
    assert str(e.value).startswith(f"drift: sample {k} (t = {sub.t[k]:.6g} s): ")
    rp.incisor_to_task(mech, sub.t[:k], path[:k])  # every earlier sample is inside the workspace


# ---------------------------------------------------------------------------------------
# 14. summary.json is strict JSON
# ---------------------------------------------------------------------------------------
def test_14_json_never_holds_nan(tmp_path):
    from rapm_pin.outputs import write_json

    with pytest.raises(rp.RapmError, match=r"x\.json: cannot write a non-finite number as JSON"):
        write_json(tmp_path / "x.json", {"margin": float("nan")})
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------
# 15. API errors are our errors
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (
            dict(method="denco"),
            rp.OptionError,
            r"unknown method 'denco' \(did you mean 'denoc'\?\); choose one of denoc",
        ),
        (
            dict(distribution="minnorm"),
            rp.OptionError,
            r"unknown distribution 'minnorm' \(did you mean 'min-norm'\?\)",
        ),
        (dict(chunk_size=-5), rp.OptionError, r"chunk_size must be a positive integer, got -5"),
        (
            dict(distribution="bounded", distribution_options={"torque_limit": [1, 1, 1]}),
            rp.OptionError,
            r"torque_limit must be one value or 6",
        ),
        (
            dict(distribution="weighted", distribution_options={"wieghts": [1] * 6}),
            rp.OptionError,
            r"unknown distribution option 'wieghts' \(did you mean 'weights'\?\)",
        ),
        (dict(sanity_factor=0), rp.OptionError, r"sanity_factor must be > 0"),
    ],
)
def test_15_api_argument_errors(mech, traj, kwargs, error, message):
    with pytest.raises(error, match=message) as e:
        rp.inverse_dynamics(mech, traj.slice(0, 10), **kwargs)
    assert isinstance(e.value, rp.RapmError) and isinstance(e.value, ValueError)


def test_15_api_input_errors(mech, traj):
    with pytest.raises(rp.OptionError, match=r"traj must be a Trajectory"):
        rp.inverse_dynamics(mech, traj.q)
    path = incisor_position(mech, traj.q[:20])
    path[7, 1] = np.nan
    with pytest.raises(
        rp.TrajectoryError, match=r"^<incisor path>: sample 7: incisor path is not finite"
    ):
        rp.incisor_to_task(mech, traj.t[:20], path)
    with pytest.raises(
        rp.OptionError, match=r"smoothing must be None \('gcv'\) or a finite number >= 0, got -1"
    ):
        rp.trajectory_from_samples(traj.t[:20], traj.q[:20], smoothing=-1)
    with pytest.raises(
        rp.TrajectoryError, match=r"^<memory>: q must have shape \(20, 4\), got \(20, 3\)"
    ):
        rp.trajectory_from_samples(traj.t[:20], traj.q[:20, :3])


def test_15_every_error_is_exported():
    from rapm_pin import errors

    classes = [v for v in vars(errors).values() if isinstance(v, type) and issubclass(v, Exception)]
    for cls in classes:
        assert getattr(rp, cls.__name__) is cls and cls.__name__ in rp.__all__
    assert issubclass(rp.DistributionError, rp.RapmError) and "DistributionError" in rp.__all__


# ---------------------------------------------------------------------------------------
# 16. permissions follow the umask
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "umask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700)]
)
def test_16_permissions_follow_the_umask(tmp_path, capsys, traj, umask, file_mode, dir_mode):
    p = write_csv(tmp_path / "chew.csv", traj.slice(500, 520))
    old = os.umask(umask)
    try:
        assert rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "out", "-q")[0] == 0
        assert (
            rapm(capsys, "urdf", reference_mechanism_path(), "-o", tmp_path / "r.urdf", "-q")[0]
            == 0
        )
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == dir_mode
    for f in [*(tmp_path / "out").iterdir(), tmp_path / "r.urdf"]:
        assert stat.S_IMODE(f.stat().st_mode) == file_mode, f.name


# ---------------------------------------------------------------------------------------
# 17. every command that writes a file refuses an existing one without --force
# ---------------------------------------------------------------------------------------
def test_17_urdf_and_bench_refuse_an_existing_file(tmp_path, capsys):
    for command, args in (
        ("urdf", [reference_mechanism_path(), "-o"]),
        ("bench", ["--smoke", "--json"]),
    ):
        f = tmp_path / f"{command}.out"
        f.write_text("mine")
        code, _, err = rapm(capsys, command, *args, f, "-q")
        assert code == 2
        assert (
            one_line_error(err, command)
            == f"rapm {command}: error: {f}: exists (use --force to overwrite)"
        )
        assert f.read_text() == "mine"
    assert (
        rapm(
            capsys, "urdf", reference_mechanism_path(), "-o", tmp_path / "urdf.out", "--force", "-q"
        )[0]
        == 0
    )
    assert (tmp_path / "urdf.out").read_text().startswith("<?xml")


# ---------------------------------------------------------------------------------------
# 18. solve runs only the asked method; writability before the work
# ---------------------------------------------------------------------------------------
def test_18_solve_runs_only_the_asked_method(tmp_path, capsys, traj, monkeypatch):
    from rapm_pin import solve

    calls = []
    original = solve.inverse_dynamics

    def recording(mech, tr, method="denoc", **kw):
        calls.append(method)
        return original(mech, tr, method, **kw)

    monkeypatch.setattr(solve, "inverse_dynamics", recording)
    p = write_csv(tmp_path / "chew.csv", traj.slice(500, 540))
    assert rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "a", "-q")[0] == 0
    assert calls == ["denoc"]
    assert not (tmp_path / "a" / "method_differences.png").exists()
    assert "method_check" not in json.loads((tmp_path / "a" / "summary.json").read_text())
    calls.clear()
    assert (
        rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "b", "--check-methods", "-q")[
            0
        ]
        == 0
    )
    assert calls == ["denoc", "lagrange", "pinocchio"]
    check = json.loads((tmp_path / "b" / "summary.json").read_text())["method_check"]
    assert (
        sorted(check) == ["lagrange", "pinocchio"]
        and max(d["tau_rel"] for d in check.values()) < 1e-9
    )
    # an output that cannot be created fails before any work
    calls.clear()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", blocker / "out", "-q")
    assert code == 2 and calls == []
    assert one_line_error(err, "solve").startswith(
        f"rapm solve: error: {blocker / 'out'}: cannot create the output directory"
    )


def test_reference_model_is_unchanged_by_the_new_key_checks():
    assert sorted(tomllib.loads(REFERENCE_TEXT)) == ["chain", "end_effector", "gravity", "hkp"]


def test_irregular_sampling_is_flagged(tmp_path, capsys, traj):
    sub = traj.slice(500, 560)
    t = sub.t.copy()
    t[30:] += 0.0005  # one step of 1.5 ms among 1 ms steps
    p = write_csv(
        tmp_path / "irr.csv",
        rp.Trajectory(t=t, q=sub.q, qd=sub.qd, qdd=sub.qdd, check_units=False),
        derivatives=False,
    )
    with pytest.warns(
        rp.IrregularSamplingWarning, match=r"irregular sampling: steps from 0\.001 s to 0\.0015 s"
    ):
        rp.read_trajectory_csv(p)
    code, _, err = rapm(capsys, "solve", "--trajectory", p, "--out", tmp_path / "o", "-q")
    assert code == 0
    assert (  # the first line; the HKP tension of these samples follows (issue 23)
        err.splitlines()[0]
        == f"rapm solve: warning: {p}: irregular sampling: steps from 0.001 s to 0.0015 s"
        f" (median 0.001 s)"
    )
    sampling = json.loads((tmp_path / "o" / "summary.json").read_text())["settings"]["sampling"]
    assert sampling["irregular"] is True and sampling["max_step_s"] == pytest.approx(0.0015)


def test_urdf_comment_is_safe_for_any_file_name(tmp_path):
    import xml.dom.minidom

    from rapm_pin.urdf import urdf_string

    f = tmp_path / "a--b<c>.toml"
    f.write_text(REFERENCE_TEXT)
    xml.dom.minidom.parseString(urdf_string(rp.load_mechanism(f)))


def test_7_constant_column_with_rounding_level_rates_passes(tmp_path, traj):
    sub = traj.slice(500, 700)
    q, qd, qdd = sub.q.copy(), sub.qd.copy(), sub.qdd.copy()
    rng = np.random.default_rng(0)
    q[:, 0] = 0.0
    qd[:, 0], qdd[:, 0] = 1e-18 * rng.standard_normal(200), 1e-15 * rng.standard_normal(200)
    p = write_csv(tmp_path / "c.csv", _with(sub, q=q, qd=qd, qdd=qdd))
    np.testing.assert_array_equal(rp.read_trajectory_csv(p).qd, qd)
