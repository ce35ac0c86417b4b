"""One method registry (``methods.METHODS``): the CLI, demo, Table 1 and README follow it."""

import re
from pathlib import Path

import pytest

import rapm_pin as rp
from rapm_pin import cli, methods, reports
from rapm_pin.solve import METHODS

README = Path(__file__).resolve().parents[1] / "README.md"


def solve_parser():
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    return sub.choices["solve"]


def test_registry_names_and_descriptions():
    assert list(METHODS) == ["denoc", "lagrange", "pinocchio"]  # iterating gives the names
    assert METHODS is methods.METHODS  # rapm_pin.solve re-exports the registry
    for name, entry in METHODS.items():
        assert entry.name == name and str(entry) == entry.description, name
        description = entry.description
        assert description and "\n" not in description and len(description) < 100, name
        module = entry.load()  # every entry's module implements the contract
        assert callable(module.prepare) and callable(module.solve), name


def test_cli_method_choices_are_the_registry():
    method = next(a for a in solve_parser()._actions if a.dest == "method")
    assert tuple(method.choices) == tuple(METHODS)
    assert method.default == reports.REFERENCE_METHOD
    text = " ".join(solve_parser().format_help().split())
    for name, entry in METHODS.items():
        assert f"{name}: {entry.description}" in text


def test_unknown_method_lists_the_registry(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["solve", "--method", "euler", "--out", "x"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'euler' (choose from 'denoc', 'lagrange', 'pinocchio')" in err
    with pytest.raises(rp.OptionError, match="choose one of denoc, lagrange, pinocchio$"):
        rp.inverse_dynamics(rp.load_mechanism(), rp.reference_trajectory(), method="euler")


def test_reports_use_registered_methods():
    assert reports.REFERENCE_METHOD in METHODS
    assert sorted(reports.DEMO_METHODS) == sorted(METHODS)  # the demo runs every method
    assert reports.DEMO_METHODS[0] == reports.REFERENCE_METHOD  # differences are taken from it
    assert set(reports.TABLE1_METHODS) <= set(METHODS)


def test_readme_method_lists_are_the_registry():
    text = README.read_text()
    # the solve row of the command-line table
    listed = re.search(r"\[--method ([a-z|\\]+)\]", text).group(1).split("\\|")
    assert listed == list(METHODS)
    # the table of methods below it: name and description, in registry order
    section = text.split("\n### Methods\n", 1)[1].split("\n#", 1)[0]
    rows = re.findall(r"^\| `([a-z]+)` \| (.+?) \|$", section, re.M)
    assert dict(rows) == {name: m.description for name, m in METHODS.items()}
    assert [name for name, _ in rows] == list(METHODS)
