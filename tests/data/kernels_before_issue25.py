"""How ``kernels_before_issue25.npz`` was made.

Run at commit 4dd87d2 (main before issue 25's kernel work: the DeNOC batch unfused, the online
kernels calling their workspace views, the forward kinematics started from the last pose) from
the repository root with ``PYTHONPATH=src``. The whole trajectories were solved by the DeNOC
batch (samples are independent; the file keeps 200 of each); the online call ran the samples
from the first kept one on, in order, starting at that sample's pose.
"""

import numpy as np

import rapm_pin as rp
from rapm_pin.online import OnlineInverseDynamics

FRICTION = dict(
    friction=0.1,
    friction_velocity=1e-3,
    viscous_friction=1e-4,
    coulomb_friction=2e-3,
    coulomb_velocity=0.05,
)
out = {}
for surface, path, traj, keep in (
    ("plane", None, rp.reference_trajectory(), slice(1000, 1200)),
    (
        "curved",
        "examples/data/rapm_curved_eminence.toml",
        rp.reference_trajectory(duration=1.0),
        slice(500, 700),
    ),
):
    mech = rp.load_mechanism(path) if path else rp.load_mechanism()
    for name, m in (("nofric", mech), ("fric", mech.with_friction(**FRICTION))):
        sol = rp.inverse_dynamics(m, traj)
        for key in ("tau", "hkp_force", "theta", "theta_d", "theta_dd"):
            out[f"{surface}/{name}/batch/{key}"] = getattr(sol, key)[keep]
        online = OnlineInverseDynamics(m, traj.q[keep.start])
        tau, hkp = np.empty((200, 6)), np.empty((200, 2))
        for i, n in enumerate(range(keep.start, keep.stop)):
            status = online.compute(
                np.ascontiguousarray(sol.theta[n]),
                np.ascontiguousarray(sol.theta_d[n]),
                np.ascontiguousarray(sol.theta_dd[n]),
                np.ascontiguousarray(traj.bite_force[n]),
                tau[i],
                hkp[i],
            )
            assert status == 0, (surface, name, n, status)
        out[f"{surface}/{name}/online/tau"] = tau
        out[f"{surface}/{name}/online/hkp_force"] = hkp
np.savez_compressed("tests/data/kernels_before_issue25.npz", **out)
