"""The kernels' workspace: one registry of named views, and the online call's compiled entry."""

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin.kernels import online as kernel
from rapm_pin.kernels import workspace
from rapm_pin.kernels.params import pack
from rapm_pin.online import OnlineInverseDynamics, Status


@pytest.fixture(scope="module")
def chew(mech, traj):
    return rp.inverse_dynamics(mech, traj)


def _new(mech):
    pk = pack(mech)
    return workspace.new_workspace(pk.P, pk.C, np.zeros(kernel.N_OPT), np.zeros(6, dtype=np.int64))


def test_every_field_is_its_own_view_of_one_buffer(mech):
    work = _new(mech)
    names = [name for name, _ in workspace.FIELDS]
    assert len(set(names)) == len(names)
    assert set(work.arrays) == set(workspace.INPUTS) | set(names)
    base = work.arrays[names[0]].base
    spans = []
    for name, shape in workspace.FIELDS:
        a = work.arrays[name]
        assert a.shape == shape and a.dtype == np.float64 and a.flags.c_contiguous, name
        assert a.base is base, name  # one buffer: the kernels' intermediates stay together
        start = a.__array_interface__["data"][0]
        spans.append((start, start + a.nbytes, name))
    spans.sort()
    for (_, end, name), (start, _, after) in zip(spans, spans[1:]):
        assert end <= start, f"{name} overlaps {after}"
    for name, _ in workspace.FIELDS:
        expected = np.nan if name in workspace.NAN_FIELDS else 0.0
        if name == "L_T":
            np.testing.assert_array_equal(work.arrays[name], np.eye(6))
        else:
            np.testing.assert_array_equal(
                work.arrays[name], np.full_like(work.arrays[name], expected)
            )


def test_kernels_write_the_arrays_python_reads(mech, traj):
    """The structref holds the very arrays of ``arrays`` (no copy): a kernel's write is seen."""
    work = _new(mech)
    theta, theta_d = np.empty(6), np.empty(6)
    residual = kernel.crank_state(work, traj.q[1000], traj.qd[1000], theta, theta_d)
    assert residual <= 1e-12
    np.testing.assert_array_equal(work.arrays["x6"][[0, 1, 3, 4]], traj.q[1000])
    lengths = np.linalg.norm(work.arrays["SM"], axis=1)  # |S_iM_i| = L_i: the loops closed
    np.testing.assert_allclose(lengths, mech.coupler_length, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        theta, rp.kinematics.inverse_kinematics(mech, traj.q[1000]), rtol=0, atol=1e-12
    )


def test_compiled_entry_equals_the_dispatcher_and_keeps_the_statuses(mech, traj, chew):
    fast = OnlineInverseDynamics(mech, traj.q[0])
    slow = OnlineInverseDynamics(mech, traj.q[0], warmup=False)
    assert fast._inverse_dynamics is not kernel.inverse_dynamics  # the entry point
    assert slow._inverse_dynamics is kernel.inverse_dynamics
    th, thd, thdd, f = (
        np.ascontiguousarray(a) for a in (chew.theta, chew.theta_d, chew.theta_dd, traj.bite_force)
    )
    tau, hkp, tau2, hkp2 = np.empty(6), np.empty(2), np.empty(6), np.empty(2)
    bad = th[2].copy()
    bad[3] = np.nan
    cases = [(th[n], thd[n], thdd[n], f[n]) for n in range(3)]
    cases += [(bad, thd[2], thdd[2], f[2]), (th[3][:5].copy(), thd[3], thdd[3], f[3])]
    cases += [(th[3] + 3.0, thd[3], thdd[3], f[3]), (th[3], thd[3], thdd[3], f[3])]
    statuses = []
    for args in cases:
        s = fast.compute(*args, tau, hkp)
        assert slow.compute(*args, tau2, hkp2) == s
        statuses.append(s)
        if s == Status.OK:
            np.testing.assert_array_equal(tau, tau2)
            np.testing.assert_array_equal(hkp, hkp2)
            np.testing.assert_array_equal(fast.q, slow.q)
    assert statuses == [
        Status.OK,
        Status.OK,
        Status.OK,
        Status.NON_FINITE_INPUT,
        Status.INVALID_INPUT,
        Status.FK_NOT_CONVERGED,
        Status.OK,  # recovered from the kept warm start
    ]
    np.testing.assert_allclose(tau, chew.tau[3], rtol=0, atol=1e-10 * np.abs(chew.tau).max())
