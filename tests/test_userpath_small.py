"""The small items of a new user's path (issue 23, items 6 and 9)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import rapm_pin as rp
from rapm_pin import kernels
from rapm_pin.cli import main
from rapm_pin.errors import MechanismError

RAPM = str(Path(sys.executable).parent / "rapm")


def test_a_cold_numba_cache_is_detected(tmp_path):
    code = "from rapm_pin import kernels; print(kernels.cache_is_cold())"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    cold = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert cold.stdout.strip() == "True", cold.stderr
    assert kernels.cache_is_cold() is False  # this test session's kernels are compiled


def test_the_cli_says_it_compiles_on_a_cold_cache(monkeypatch, capsys):
    monkeypatch.setattr(kernels, "cache_is_cold", lambda: True)
    assert main(["check", str(rp.reference_mechanism_path())]) == 0
    err = capsys.readouterr().err
    assert err == "rapm: compiling kernels (first run only, ~90 s)\n"
    assert main(["check", "-q", str(rp.reference_mechanism_path())]) == 0
    assert capsys.readouterr().err == ""


def test_rerunning_the_quick_start_replaces_the_demo(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--out", "results", "-q"]) == 0
    first = json.loads(Path("results/manifest.json").read_text())
    assert main(["demo", "--out", "results"]) == 0
    assert "replacing the previous demo run in results/" in capsys.readouterr().out
    second = json.loads(Path("results/manifest.json").read_text())
    timed = ("timing.json", "comparison.json")  # the files that hold the solve times
    assert {k: v for k, v in second["files"].items() if not k.endswith(timed)} == {
        k: v for k, v in first["files"].items() if not k.endswith(timed)
    }
    # another command's run, or foreign files, are still refused
    assert main(["solve", "--out", "other", "-q"]) == 0
    assert main(["demo", "--out", "other", "-q"]) == 2
    Path("results/mine.txt").write_text("keep")
    assert main(["demo", "--out", "results", "-q"]) == 2
    assert Path("results/mine.txt").read_text() == "keep"


def test_a_closed_pipe_ends_quietly():
    proc = subprocess.Popen(
        [RAPM, "check", str(rp.reference_mechanism_path())],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()  # the reader is gone before anything is printed (`| head -0`)
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err and err == ""


def test_a_chain_named_t_is_refused(tmp_path):
    text = rp.reference_mechanism_path().read_text()
    bad = tmp_path / "t.toml"
    bad.write_text(text.replace('name = "masseter_L"', 'name = "t"', 1))
    with pytest.raises(MechanismError, match=r"chain\[0\]\.name: 't' is the time column"):
        rp.load_mechanism(bad)


def test_every_option_has_a_help_text():
    import argparse

    from rapm_pin.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = [
        f"{name} {action.option_strings or action.dest}"
        for name, command in sub.choices.items()
        for action in command._actions
        if not action.help or action.help == argparse.SUPPRESS
    ]
    assert missing == []


def test_the_files_solve_help_names_exist():
    from rapm_pin.cli import build_parser

    root = Path(__file__).resolve().parents[1]
    parser = build_parser()
    sub = next(a for a in parser._actions if hasattr(a, "choices") and a.choices)
    text = sub.choices["solve"].format_help()
    named = [w for w in text.split() if w.startswith("examples/")]
    assert len(named) == 3 and all((root / w).is_file() for w in named), named
