"""A mechanism of your own: change the reference file, validate it, and compare the dynamics.

Mechanism files are TOML (``models/rapm_reference.toml`` documents every field). This example
reads the packaged file, makes the mandible 50 % heavier and moves the bite point to the right
molar, writes the result as a new file, loads it back (every field is validated: a wrong value is
a ``MechanismError`` naming the field), checks that the reference chew stays in its workspace
and compares the torques.

Run: ``python examples/custom_mechanism.py [--out DIR]``
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import rapm_pin as rp
from rapm_pin import kinematics


def heavier_mandible_toml(reference: rp.Mechanism, factor: float = 1.5) -> str:
    """Return the reference file's text for a heavier mandible.

    The mandible's mass (kg) and inertia (kg*m^2) are scaled by ``factor`` and the bite point
    (m, in {M}) is mirrored to the right molar (Y -> -Y).
    """
    ee = reference.end_effector
    new = {
        "mass": ee.mass * factor,  # only [end_effector] has a plain "mass" key
        "com_inertia": (ee.com_inertia * factor).tolist(),
        "bite_point": (ee.bite_point * [1.0, -1.0, 1.0]).tolist(),
    }
    lines = []
    for line in rp.reference_mechanism_path().read_text().splitlines():
        key = line.split("=")[0].strip()
        lines.append(f"{key} = {new[key]!r}" if key in new else line)
    return "\n".join(lines) + "\n"


def main(out: Path | None = None) -> dict:
    """Write, load and solve the modified mechanism; return its ``F`` and the reference's (N*m)."""
    out = Path(tempfile.mkdtemp()) if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    reference = rp.load_mechanism()
    path = out / "heavy_mandible.toml"
    path.write_text(heavier_mandible_toml(reference))
    custom = rp.load_mechanism(path)  # validated: raises rp.MechanismError on a bad field
    traj = rp.reference_trajectory(duration=2.0)
    print(
        f"mandible mass: {reference.end_effector.mass:.3g} kg -> {custom.end_effector.mass:.3g} kg"
    )
    # (N, 6) rad; WorkspaceError if a pose is unreachable
    theta = kinematics.inverse_kinematics(custom, traj.q)
    print(
        f"crank angles over the chew: {np.degrees(theta.min()):.2f} .. "
        f"{np.degrees(theta.max()):.2f} deg"
    )
    F = {
        name: rp.inverse_dynamics(m, traj).F
        for name, m in (("reference", reference), ("custom", custom))
    }
    print(f"F (Eq. 39): reference {F['reference']:.5f} N*m, heavier mandible {F['custom']:.5f} N*m")
    return F


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="where to write the new file")
    main(parser.parse_args().out)
