"""The friction keys of a mechanism file (issue 16): defaults, validation, ``with_friction``."""

import re
import tomllib

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin.mechanism import mechanism_from_dict, reference_mechanism_path


def _raw():
    return tomllib.loads(reference_mechanism_path().read_text())


def test_defaults_are_frictionless(mech):
    assert mech.hkp.friction == 0.0 and mech.hkp.friction_velocity == 0.0
    assert not mech.has_friction and not mech.has_motor_friction
    for name in ("viscous_friction", "coulomb_friction", "coulomb_velocity"):
        np.testing.assert_array_equal(getattr(mech, name), np.zeros(6))


def test_keys_are_read():
    d = _raw()
    d["hkp"].update(friction=0.1, friction_velocity=1e-3)
    d["chain"][2].update(viscous_friction=1e-4, coulomb_friction=2e-3, coulomb_velocity=0.05)
    m = mechanism_from_dict(d)
    assert (m.hkp.friction, m.hkp.friction_velocity) == (0.1, 1e-3)
    np.testing.assert_array_equal(m.viscous_friction, [0, 0, 1e-4, 0, 0, 0])
    np.testing.assert_array_equal(m.coulomb_friction, [0, 0, 2e-3, 0, 0, 0])
    np.testing.assert_array_equal(m.coulomb_velocity, [0, 0, 0.05, 0, 0, 0])
    assert m.has_friction and m.has_motor_friction
    d = _raw()
    d["chain"][0]["viscous_friction"] = 1e-4  # viscous friction needs no speed
    assert mechanism_from_dict(d).has_motor_friction


CASES = [
    (
        "hkp",
        {"friction": -0.1, "friction_velocity": 1e-3},
        "hkp.friction: must be >= 0 (0: no friction), got -0.1",
    ),
    (
        "hkp",
        {"friction": 0.1},
        "hkp.friction_velocity: missing required field (needed with friction = 0.1)",
    ),
    (
        "hkp",
        {"friction": 0.1, "friction_velocity": 0.0},
        "hkp.friction_velocity: must be positive, got 0.0",
    ),
    ("hkp", {"friction": "0.1"}, "hkp.friction: must be a number, got str"),
    ("hkp", {"friction": float("nan")}, "hkp.friction: must be finite, got nan"),
    ("hkp", {"frictoin": 0.1}, "hkp.frictoin: unknown key (did you mean 'friction'?)"),
    (
        1,
        {"viscous_friction": -1e-4},
        "chain[1].viscous_friction: must be >= 0 (0: no friction), got -0.0001",
    ),
    (
        4,
        {"coulomb_friction": 2e-3},
        "chain[4].coulomb_velocity: missing required field (needed with coulomb_friction = 0.002)",
    ),
    (
        4,
        {"coulomb_friction": 2e-3, "coulomb_velocity": -0.05},
        "chain[4].coulomb_velocity: must be positive, got -0.05",
    ),
    (
        5,
        {"coulomb_velocty": 0.05},
        "chain[5].coulomb_velocty: unknown key (did you mean 'coulomb_velocity'?)",
    ),
]


@pytest.mark.parametrize("table,update,message", CASES)
def test_bad_values_give_one_line_errors(table, update, message):
    d = _raw()
    (d["hkp"] if table == "hkp" else d["chain"][table]).update(update)
    with pytest.raises(rp.MechanismError) as exc:
        mechanism_from_dict(d, source="m.toml")
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith("m.toml: " + message), text


def test_with_friction_copies_and_validates(mech):
    m = mech.with_friction(
        friction=0.2,
        friction_velocity=2e-3,
        viscous_friction=[0, 1, 2, 3, 4, 5],
        coulomb_friction=1e-3,
        coulomb_velocity=0.1,
    )
    assert (m.hkp.friction, m.hkp.friction_velocity) == (0.2, 2e-3)
    np.testing.assert_array_equal(m.viscous_friction, np.arange(6.0))
    np.testing.assert_array_equal(m.coulomb_velocity, np.full(6, 0.1))
    assert not mech.has_friction  # the original is unchanged
    assert m.sha256 == "" and mech.sha256  # the copy is no longer the file's content
    np.testing.assert_array_equal(m.G, mech.G)
    with pytest.raises(
        rp.MechanismError, match=re.escape("hkp.friction_velocity: missing required")
    ):
        mech.with_friction(friction=0.1)
    with pytest.raises(
        rp.MechanismError, match=re.escape("chain[0].coulomb_velocity: must be positive")
    ):
        mech.with_friction(coulomb_friction=1e-3, coulomb_velocity=0.0)
