"""The kernels' numbers against the code before issue 25's work on them (1e-12).

``tests/data/kernels_before_issue25.npz`` holds the DeNOC batch's and the online call's outputs
computed at commit 4dd87d2 (``tests/data/kernels_before_issue25.py`` says how): the unfused
batch, the online kernels calling their workspace views, the forward kinematics started from
the last pose. Issue 25 asks for speed with the numbers unchanged.
"""

from pathlib import Path

import numpy as np
import pytest
from conftest import FRICTION, assert_rel

import rapm_pin as rp
from rapm_pin.online import OnlineInverseDynamics, Status

BEFORE = Path(__file__).parent / "data" / "kernels_before_issue25.npz"
CURVED = Path(__file__).parents[1] / "examples" / "data" / "rapm_curved_eminence.toml"


def _case(surface, with_friction):
    if surface == "plane":
        mech, traj, keep = rp.load_mechanism(), rp.reference_trajectory(), slice(1000, 1200)
    else:
        mech = rp.load_mechanism(CURVED)
        traj, keep = rp.reference_trajectory(duration=1.0), slice(500, 700)
    mech = mech.with_friction(**FRICTION) if with_friction else mech
    return mech, traj, keep, f"{surface}/{'fric' if with_friction else 'nofric'}"


@pytest.mark.parametrize("surface", ["plane", "curved"])
@pytest.mark.parametrize("with_friction", [False, True])
def test_denoc_batch_as_before(surface, with_friction):
    mech, traj, keep, name = _case(surface, with_friction)
    before = np.load(BEFORE)
    sol = rp.inverse_dynamics(mech, traj.slice(keep.start, keep.stop))
    for key in ("tau", "hkp_force", "theta", "theta_d", "theta_dd"):
        assert_rel(getattr(sol, key), before[f"{name}/batch/{key}"], 1e-12, f"{name} {key}")


@pytest.mark.parametrize("surface", ["plane", "curved"])
@pytest.mark.parametrize("with_friction", [False, True])
def test_online_call_as_before(surface, with_friction):
    """Encoder readings in, in order along the chew, from the first sample's pose."""
    mech, traj, keep, name = _case(surface, with_friction)
    before = np.load(BEFORE)
    theta, theta_d, theta_dd = (
        before[f"{name}/batch/{k}"] for k in ("theta", "theta_d", "theta_dd")
    )
    online = OnlineInverseDynamics(mech, traj.q[keep.start])
    tau, hkp = np.empty((200, 6)), np.empty((200, 2))
    for i, n in enumerate(range(keep.start, keep.stop)):
        status = online.compute(
            theta[i],
            theta_d[i],
            theta_dd[i],
            np.ascontiguousarray(traj.bite_force[n]),
            tau[i],
            hkp[i],
        )
        assert status == Status.OK, (name, n, status)
    assert_rel(tau, before[f"{name}/online/tau"], 1e-12, f"{name} online tau")
    assert_rel(hkp, before[f"{name}/online/hkp_force"], 1e-12, f"{name} online hkp")
