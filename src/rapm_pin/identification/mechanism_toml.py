"""A ``Mechanism`` back to the tables (and the TOML text) of the mechanism file.

Reading stays in ``rapm_pin.mechanism`` (the one place that validates): ``mechanism_table``
gives exactly what ``mechanism_from_dict`` reads, so a written file is checked by loading it.
"""

from __future__ import annotations

import math

import numpy as np

from ..mechanism import Mechanism


def mechanism_table(mech: Mechanism) -> dict:
    """The parsed-TOML tables of a mechanism.

    Args:
        mech: the mechanism.

    Returns:
        The tables ``mechanism_from_dict`` takes (``gravity``, ``hkp``, ``end_effector``,
        ``chain``).
    """
    ee = mech.end_effector
    chains = []
    for c in mech.chains:
        t = {
            "name": c.name,
            "G": np.asarray(c.G).tolist(),
            "axis": np.asarray(c.axis).tolist(),
            "S0": np.asarray(c.S0).tolist(),
            "M": np.asarray(c.M).tolist(),
            "crank_mass": float(c.crank_mass),
            "crank_inertia": np.asarray(c.crank_inertia, float).tolist(),
            "coupler_mass": float(c.coupler_mass),
            "coupler_inertia": np.asarray(c.coupler_inertia, float).tolist(),
        }
        if c.crank_com is not None:  # general bodies: only where the file gave them
            t["crank_com"] = np.asarray(c.crank_com, float).tolist()
        if c.coupler_com is not None:
            t["coupler_com"] = float(c.coupler_com)
        if c.torque_limit is not None:
            t["torque_limit"] = float(c.torque_limit)
        for key in ("viscous_friction", "coulomb_friction", "coulomb_velocity"):
            if getattr(c, key):
                t[key] = float(getattr(c, key))
        chains.append(t)
    return {
        "gravity": np.asarray(mech.gravity).tolist(),
        "hkp": (
            {
                "surface": "quadric",  # issue 26: the surfaces are geometry, written as read
                "quadric_left": mech.hkp.coefficients[0].tolist(),
                "quadric_right": mech.hkp.coefficients[1].tolist(),
            }
            if mech.hkp.curved
            else {"p1": mech.hkp.p1, "p2": mech.hkp.p2}
        )
        | {
            "x_range": list(mech.hkp.x_range),
            "y_abs_range": list(mech.hkp.y_abs_range),
            "condyle_left": np.asarray(mech.hkp.condyle_left).tolist(),
        }
        | {
            k: getattr(mech.hkp, k)
            for k in ("friction", "friction_velocity")
            if getattr(mech.hkp, k)
        },
        "end_effector": {
            "mass": float(ee.mass),
            "com_inertia": np.asarray(ee.com_inertia, float).tolist(),
            "incisor": np.asarray(ee.incisor).tolist(),
            "bite_point": np.asarray(ee.bite_point).tolist(),
        }
        | ({"incisor_gap": float(ee.incisor_gap)} if ee.incisor_gap else {}),
        "chain": chains,
    }


def _value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if not math.isfinite(v):
        raise ValueError(f"cannot write the non-finite number {v} to TOML")
    return repr(float(v))  # shortest text that reads back to the same double


def mechanism_toml(mech: Mechanism, header: str = "") -> str:
    """TOML text of ``mech`` that ``load_mechanism`` reads back to the same values.

    Args:
        mech: the mechanism.
        header: comment lines to put first (without ``#``).

    Returns:
        The TOML text.
    """
    t = mechanism_table(mech)
    out = [f"# {line}\n" for line in header.splitlines()]
    out.append(f"gravity = {_value(t['gravity'])}\n")
    for name in ("hkp", "end_effector"):
        out.append(f"\n[{name}]\n")
        out += [f"{k} = {_value(v)}\n" for k, v in t[name].items()]
    for c in t["chain"]:
        out.append("\n[[chain]]\n")
        out += [f"{k} = {_value(v)}\n" for k, v in c.items()]
    return "".join(out)
