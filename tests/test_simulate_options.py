"""``rapm simulate`` a user can steer, and the tracking figures the docs quote (issue 23, item 4).

Each figure of docs/cli.md is the output of the command written beside it; these tests run
those commands.
"""

import json

import pytest

from rapm_pin.cli import main


def simulate(tmp_path, capsys, *args):
    out = tmp_path / "sim"
    code = main(["simulate", "--out", str(out), "-q", *args])
    captured = capsys.readouterr()
    summary = json.loads((out / "simulation.json").read_text()) if code == 0 else None
    return code, summary, captured.err


def test_perfect_model_with_ideal_sensing_tracks_to_5e_7_rad(tmp_path, capsys):
    # docs/cli.md: rapm simulate --duration 1 --ideal-sensing --controller computed-torque
    code, s, _ = simulate(
        tmp_path, capsys, "--duration", "1", "--ideal-sensing", "--controller", "computed-torque"
    )
    assert code == 0
    q_max = max(s["tracking"]["computed-torque"]["q_max"])
    assert 3e-7 < q_max < 7e-7, q_max  # "tracks to 5e-7 rad"
    assert s["encoders"] == "ideal" and s["velocity_filter_hz"] is None


def test_encoders_and_the_rate_filter_set_the_tracking_error(tmp_path, capsys):
    # docs/cli.md: the default 17-bit encoders with the 40 Hz rate filter track to 4e-4 rad;
    # without the filter (and 48-bit encoders) to 5e-5 rad
    code, s, _ = simulate(tmp_path, capsys, "--duration", "1", "--controller", "computed-torque")
    filtered = max(s["tracking"]["computed-torque"]["q_max"])
    assert 3e-4 < filtered < 5e-4, filtered
    code, s, _ = simulate(
        tmp_path,
        capsys,
        "--duration",
        "1",
        "--controller",
        "computed-torque",
        "--velocity-filter",
        "none",
        "--encoder-bits",
        "48",
        "--force",
    )
    raw = max(s["tracking"]["computed-torque"]["q_max"])
    assert 3e-5 < raw < 8e-5 and s["velocity_filter_hz"] is None, raw


def test_pd_over_computed_torque_with_model_error_and_noise_is_about_11(tmp_path, capsys):
    # docs/cli.md: rapm simulate --duration 0.8 --model-error mass=+10% --noise 2e-5 --seed 1
    code, s, err = simulate(
        tmp_path,
        capsys,
        "--duration",
        "0.8",
        "--model-error",
        "mass=+10%",
        "--noise",
        "2e-5",
        "--seed",
        "1",
    )
    assert code == 0 and s["model_error_mass"] == pytest.approx(0.10)
    assert 9.0 < s["pd_over_computed_torque_incisor_rms"] < 14.0
    # the simulated contacts pull too (minimum-norm torques): counted, warned
    import numpy as np

    header = (tmp_path / "sim" / "simulation_pd.csv").read_text().split("\n", 1)[0].split(",")
    data = np.loadtxt(tmp_path / "sim" / "simulation_pd.csv", delimiter=",", skiprows=1)
    hkp = data[:, [header.index("hkp_left"), header.index("hkp_right")]]
    n = int(np.count_nonzero((hkp < 0).any(1)))
    assert s["physical"]["pd"]["hkp_tension"]["samples"] == n > 0
    assert f"warning: pd: HKP tension at {n} of 801 samples" in err
    assert "warning: computed-torque: HKP tension" in err


def test_gains_are_used_and_recorded(tmp_path, capsys):
    code, soft, _ = simulate(
        tmp_path, capsys, "--duration", "0.3", "--ideal-sensing", "--controller",
        "computed-torque", "--kp", "100", "--kd", "20",
    )  # fmt: skip
    assert code == 0 and soft["gains"]["computed-torque"] == {"kp": 100.0, "kd": 20.0}
    code, stiff, _ = simulate(
        tmp_path, capsys, "--duration", "0.3", "--ideal-sensing", "--controller",
        "computed-torque", "--force",
    )  # fmt: skip
    # with a perfect model the error comes from the torque hold; soft gains correct it less
    assert max(soft["tracking"]["computed-torque"]["q_max"]) > max(
        stiff["tracking"]["computed-torque"]["q_max"]
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--duration", "10"],
            "rapm simulate: error: --duration 10 s is past the end of reference chew (5 s long): "
            "give at most 5 s",
        ),
        (["--model-error", "mass=10"], "a bare number is ambiguous"),
        (["--model-error", "mass=0.1"], "a bare number is ambiguous"),
        (["--ideal-sensing", "--noise", "1e-5"], "--ideal-sensing reads exact angles"),
        (["--velocity-filter", "0"], "expected a number > 0"),
    ],
)
def test_bad_simulate_options(tmp_path, capsys, args, message):
    try:
        code, _, err = simulate(tmp_path, capsys, *args)
    except SystemExit as exc:  # argparse's own errors
        code, err = exc.code, capsys.readouterr().err
    assert code == 2 and message in err
    assert not (tmp_path / "sim").exists()


def test_model_error_forms_and_console_statement(tmp_path, capsys):
    out = tmp_path / "sim"
    args = ["simulate", "--out", str(out), "--duration", "0.05", "--controller", "pd"]
    assert main([*args, "--model-error", "mass=x1.1"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("model error: mandible mass and inertia +0.1 (+10%, x1.1); encoders 17")
    summary = json.loads((out / "simulation.json").read_text())
    assert summary["model_error_mass"] == pytest.approx(0.1)
    assert main([*args, "--model-error", "mass=-5%", "--force"]) == 0
    assert "(-5%, x0.95)" in capsys.readouterr().out


def test_the_animation_labels_each_robot_and_shows_the_time(tmp_path, capsys):
    import re

    import numpy as np

    from rapm_pin import viz

    code, _, _ = simulate(tmp_path, capsys, "--duration", "0.4", "--controller", "pd")
    page = (tmp_path / "sim" / "simulation.html").read_text()
    legend = re.search(r'<div id="rapm-overlay".*?</div></div>', page).group(0)
    assert "at the origin: the simulated robot (PD only)" in legend
    assert "shifted 0.22 m along -y: the reference motion" in legend
    # the reference copy is where the legend says
    moved = [
        c
        for c in viz.scene_commands(page)
        if c.get("path") == "/meshcat/reference" and c.get("type") == "set_transform"
    ]
    assert np.allclose(np.array(moved[0]["matrix"]).reshape(4, 4).T[:3, 3], [0, -0.22, 0])
    times = json.loads(re.search(r"var times = (\[.*?\]), fps = 25\.0;", page).group(1))
    np.testing.assert_allclose(times, np.arange(0, 0.4001, 0.04), atol=1e-9)  # 25 fps of 1 kHz
    assert "viewer.animator" in page and f'id="{viz.TIME_READOUT_ID}"' in page
