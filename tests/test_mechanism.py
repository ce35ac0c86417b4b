import re
import tomllib

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin.mechanism import mechanism_from_dict, reference_mechanism_path


def test_reference_loads_with_derived_geometry(mech):
    assert mech.n_chains == 6
    assert mech.chain_names[0] == "masseter_L"
    for c in mech.chains:
        R = c.R_C0
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], c.axis)
        RN = c.R_N0
        np.testing.assert_allclose(RN.T @ RN, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(RN[:, 0] * c.coupler_length, c.M - c.S0, atol=1e-15)
    assert len(mech.sha256) == 64
    np.testing.assert_allclose(mech.hkp.condyle_right, mech.hkp.condyle_left * [1, -1, 1])


def test_objects_are_immutable(mech):
    import dataclasses

    with pytest.raises(ValueError, match="read-only"):
        mech.gravity[2] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        mech.hkp = None


def _raw():
    return tomllib.loads(reference_mechanism_path().read_text())


def _write(tmp_path, data):
    lines = []

    def val(v):
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, float) and not np.isfinite(v):
            return "nan" if np.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)

    for k, v in data.items():
        if not isinstance(v, (dict, list)) or (
            isinstance(v, list) and not all(isinstance(x, dict) for x in v)
        ):
            lines.append(f"{k} = {val(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {val(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for t in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {val(vv)}" for kk, vv in t.items()]
    p = tmp_path / "mech.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_roundtrip_writer_is_faithful(tmp_path, mech):
    m2 = rp.load_mechanism(_write(tmp_path, _raw()))
    np.testing.assert_array_equal(m2.G, mech.G)


def _mutate(path, value):
    d = _raw()
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


CASES = [
    (("gravity",), KeyError, r"gravity: missing required field"),
    (("gravity",), [0.0, -9.81], r"gravity: must have shape \(3,\), got \(2,\)"),
    (("hkp", "p1"), "a", r"hkp\.p1: must be a number, got str"),
    (("hkp", "p2"), 0.02, r"hkp\.condyle_left: not on the plane Z = p1\*X \+ p2 at home"),
    (("hkp", "x_range"), [-0.02, -0.01], r"hkp\.condyle_left: X = -0\.026 outside hkp\.x_range"),
    (
        ("hkp", "y_abs_range"),
        [0.07, 0.071],
        r"hkp\.condyle_left: Y = 0\.072 outside hkp\.y_abs_range",
    ),
    (("end_effector", "mass"), 0.0, r"end_effector\.mass: must be positive, got 0\.0"),
    (("end_effector", "mass"), float("nan"), r"end_effector\.mass: must be finite, got nan"),
    (
        ("end_effector", "com_inertia"),
        [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, -1e-5]],
        r"end_effector\.com_inertia: not positive semi-definite",
    ),
    (
        ("end_effector", "com_inertia"),
        [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 5e-4]],
        r"end_effector\.com_inertia: principal moments .* violate the triangle inequality",
    ),
    (
        ("end_effector", "com_inertia"),
        [[1e-4, 1e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]],
        r"end_effector\.com_inertia: must be symmetric",
    ),
    (
        ("end_effector", "incisor"),
        [0.0, float("inf"), 0.0],
        r"end_effector\.incisor: must contain only finite numbers",
    ),
    (("chain", 3, "axis"), [0.0, 1.0, 0.1], r"chain\[3\]\.axis: must be a unit vector"),
    (
        ("chain", 0, "S0"),
        [0.0051623266064206585, 0.06, 0.03920775535473553],
        r"chain\[0\]\.S0: S0 - G must be perpendicular to the axis",
    ),
    (("chain", 2, "crank_mass"), -0.01, r"chain\[2\]\.crank_mass: must be positive, got -0\.01"),
    (
        ("chain", 1, "crank_inertia"),
        [5e-6, -5e-6, 1e-5],
        r"chain\[1\]\.crank_inertia: principal moments must be >= 0",
    ),
    (
        ("chain", 1, "crank_inertia"),
        [1e-6, 1e-6, 1e-5],
        r"chain\[1\]\.crank_inertia: principal moments .* violate the triangle inequality",
    ),
    (
        ("chain", 5, "coupler_inertia"),
        [1e-7, 3.7813e-06, 3.7813e-06],
        r"chain\[5\]\.coupler_inertia: must be \[0, I, I\]",
    ),
    (("chain", 4, "M"), KeyError, r"chain\[4\]\.M: missing required field"),
    (("chain", 4, "name"), "masseter_L", r"chain: chain names must be unique"),
]


@pytest.mark.parametrize(
    "path,value,message",
    CASES,
    ids=[".".join(map(str, c[0])) + f"-{i}" for i, c in enumerate(CASES)],
)
def test_validation_errors_name_file_and_field(tmp_path, path, value, message):
    f = _write(tmp_path, _mutate(path, value))
    with pytest.raises(rp.MechanismError) as exc:
        rp.load_mechanism(f)
    assert str(exc.value).startswith(str(f) + ": ")
    assert re.search(message, str(exc.value)), str(exc.value)


def test_wrong_number_of_chains(tmp_path):
    d = _raw()
    d["chain"] = d["chain"][:5]
    with pytest.raises(
        rp.MechanismError, match=r"chain: need exactly 6 \[\[chain\]\] tables, got 5"
    ):
        rp.load_mechanism(_write(tmp_path, d))


def test_bad_toml_and_missing_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("gravity = [0, 0,\n")
    with pytest.raises(rp.MechanismError, match=r"bad\.toml: not valid TOML"):
        rp.load_mechanism(p)
    with pytest.raises(rp.MechanismError, match=r"nope\.toml: cannot read file"):
        rp.load_mechanism(tmp_path / "nope.toml")


def test_from_dict_source_label():
    with pytest.raises(rp.MechanismError, match=r"^<memory>: gravity: missing required field$"):
        mechanism_from_dict({})


def test_incisor_gap_key():
    """``end_effector.incisor_gap``: 0 by default, metres in [0, 0.05], kept by the writer."""
    from rapm_pin.identification.mechanism_toml import mechanism_table

    data = tomllib.loads(reference_mechanism_path().read_text())
    assert mechanism_from_dict(data).end_effector.incisor_gap == 0.0
    data["end_effector"]["incisor_gap"] = 0.0005
    mech = mechanism_from_dict(data)
    assert mech.end_effector.incisor_gap == 0.0005
    assert mechanism_table(mech)["end_effector"]["incisor_gap"] == 0.0005
    data["end_effector"]["incisor_gap"] = 0.5  # millimetres
    with pytest.raises(
        rp.MechanismError,
        match=r"end_effector\.incisor_gap: must be between 0 and 0\.05 m \(metres, not "
        r"millimetres\), got 0\.5",
    ):
        mechanism_from_dict(data)
