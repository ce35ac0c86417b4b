"""How ``pinocchio_layer_before_issue25.npz`` was made.

Run at commit 4dd87d2 (main before issue 25's Pinocchio-layer work: a dense ``J_o^-1``, the rows
from ``getConstraintsJacobian`` and ``computeJointJacobiansTimeVariation`` per sample, a second
6RSS completion for the distributions and friction) from the repository root with
``PYTHONPATH=src``. The whole trajectories were solved (samples are independent); the file
keeps 100 samples of each.
"""

import numpy as np

import rapm_pin as rp

FRICTION = dict(
    friction=0.1,
    friction_velocity=1e-3,
    viscous_friction=1e-4,
    coulomb_friction=2e-3,
    coulomb_velocity=0.05,
)
out = {}
for surface, path, traj, keep in (
    ("plane", None, rp.reference_trajectory(), slice(1000, 1100)),
    (
        "curved",
        "examples/data/rapm_curved_eminence.toml",
        rp.reference_trajectory(duration=1.0),
        slice(500, 600),
    ),
):
    mech = rp.load_mechanism(path) if path else rp.load_mechanism()
    for name, m in (("nofric", mech), ("fric", mech.with_friction(**FRICTION))):
        for distribution in ("min-norm", "compressive-hkp"):
            sol = rp.inverse_dynamics(m, traj, "pinocchio", distribution=distribution)
            for key in ("tau", "hkp_force", "loop_forces"):
                out[f"{surface}/{name}/{distribution}/{key}"] = getattr(sol, key)[keep]
np.savez_compressed("tests/data/pinocchio_layer_before_issue25.npz", **out)
