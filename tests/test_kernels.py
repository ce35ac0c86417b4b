"""The compiled kernels: one sample at a time == the batch path == the golden data."""

import numpy as np
import pytest
from conftest import assert_rel
from hypothesis import assume, given
from test_reliability import mechanisms, smooth_trajectories

import rapm_pin as rp
from rapm_pin import denoc, kinematics
from rapm_pin.kernels import online as kernel
from rapm_pin.kernels.params import pack
from rapm_pin.online import OnlineInverseDynamics


def single_sample_solve(mech, q, qd, qdd, f):
    """The checked DeNOC one compiled call per sample (``kernels.online.task_inverse_dynamics``)."""
    pk = pack(mech)
    opts = np.zeros(kernel.N_OPT)
    opts[kernel.OPT_COND_LIMIT] = kinematics.COND_LIMIT
    opts[kernel.OPT_SANITY_FACTOR] = rp.sanity.SANITY_FACTOR
    work = kernel.new_workspace(pk.P, pk.C, opts, np.zeros(6, dtype=np.int64))
    tau, hkp = np.empty((len(q), 6)), np.empty((len(q), 2))
    for n in range(len(q)):
        status = kernel.task_inverse_dynamics(work, q[n], qd[n], qdd[n], f[n], tau[n], hkp[n])
        assert status == kernel.OK, (n, status)
    return tau, hkp


def test_single_sample_equals_batch_and_golden(mech, golden):
    args = [np.ascontiguousarray(golden[k]) for k in ("q", "qd", "qdd", "f")]
    tau, hkp = single_sample_solve(mech, *args)
    batch = denoc.solve(mech, *args)
    assert_rel(tau, batch.tau, 1e-12, "tau single vs batch")
    assert_rel(hkp, batch.hkp_force, 1e-12, "hkp single vs batch")
    assert_rel(batch.tau, golden["tau_rapm"], 1e-12, "tau vs golden")
    assert_rel(batch.hkp_force, golden["hkp_normal"], 1e-12, "hkp vs golden")
    assert_rel(batch.chains.theta, golden["theta"], 1e-12, "theta vs golden")
    six = denoc.solve(
        mech,
        kinematics.full_pose(mech, args[0]),
        kinematics.ee_motion(mech, *args[:2]).x6_d,
        kinematics.ee_motion(mech, *args[:3]).x6_dd,
        args[3],
        counterpart=True,
    )
    assert_rel(six.tau, golden["tau_6rss"], 1e-12, "6RSS tau vs golden")


def test_forward_kinematics_kernel_recovers_the_golden_poses(mech, golden):
    q = kinematics.forward_kinematics(mech, golden["theta"])
    np.testing.assert_allclose(q, golden["q"], rtol=0, atol=1e-13)


@given(mechanisms(), smooth_trajectories())
def test_single_sample_online_and_batch_agree_on_random_mechanisms(mech, traj):
    try:
        batch = denoc.solve(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
        dense = denoc.solve_blocks(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    except rp.WorkspaceError:
        assume(False)
    args = [np.ascontiguousarray(a) for a in (traj.q, traj.qd, traj.qdd, traj.bite_force)]
    tau, hkp = single_sample_solve(mech, *args)
    assert_rel(tau, batch.tau, 1e-12, "tau")
    assert_rel(hkp, batch.hkp_force, 1e-12, "hkp")
    # the paper's dense matrices (independent of the kernels' dynamics) agree too
    assert_rel(dense.tau, batch.tau, 1e-10, "dense tau")
    online = OnlineInverseDynamics(mech, traj.q[0])
    ck = batch.chains
    for n in range(len(traj.t)):
        r = online(ck.theta[n], ck.theta_d[n], ck.theta_dd[n], traj.bite_force[n])
        np.testing.assert_allclose(
            r.tau, batch.tau[n], rtol=0, atol=1e-10 * np.abs(batch.tau).max()
        )
        np.testing.assert_allclose(
            r.hkp_force,
            batch.hkp_force[n],
            rtol=0,
            atol=1e-10 * np.abs(batch.hkp_force).max() + 1e-12,
        )


def test_kernels_do_not_raise_on_bad_states(mech):
    """NaN and unreachable poses give flags (then our WorkspaceError), never a numba exception."""
    q = np.array([[0.05, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 0.0]])
    ck = kinematics.chain_kinematics(
        mech, kinematics.ee_motion(mech, q, np.zeros((2, 4)), np.zeros((2, 4))), check=False
    )
    assert np.all(np.isnan(ck.theta[1]))
    with pytest.raises(rp.WorkspaceError, match=r"^sample 0: chain \w+: no real crank solution"):
        kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
