"""The fused DeNOC batch, the warm-started parasitic solve and the kernels they rest on.

``kernels.batch.denoc_fused`` gives the unfused path's numbers and messages.
"""

import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import FRICTION
from hypothesis import given, settings
from hypothesis import strategies as st

import rapm_pin as rp
from rapm_pin import denoc, kinematics
from rapm_pin.denoc.method import solve_lean
from rapm_pin.errors import NearSingularWarning
from rapm_pin.kernels import checks, dynamics, task
from rapm_pin.kernels.params import pack
from rapm_pin.online import OnlineInverseDynamics, Status
from rapm_pin.sanity import first_beyond, scale_weight
from rapm_pin.solve import check_sanity, task_motion_6d

EXAMPLE = Path(__file__).parents[1] / "examples" / "data" / "rapm_curved_eminence.toml"
FIELDS = (
    "tau",
    "hkp_force",
    "theta",
    "theta_d",
    "theta_dd",
    "x6",
    "x6_d",
    "x6_dd",
    "tau_friction",
    "quadrant",
    "infeasible",
    "z",
)


@pytest.fixture(scope="module")
def curved():
    return rp.load_mechanism(EXAMPLE)


@pytest.fixture(scope="module")
def part():
    return rp.reference_trajectory().slice(1000, 1300)


@pytest.mark.parametrize("surface", ["plane", "quadric"])
@pytest.mark.parametrize("friction", [False, True], ids=["frictionless", "friction"])
@pytest.mark.parametrize(
    "counterpart, distribution",
    [(False, "min-norm"), (True, "min-norm"), (False, "compressive-hkp"), (False, "weighted")],
)
def test_fused_pass_equals_the_unfused_kernels(
    mech, curved, part, surface, friction, counterpart, distribution
):
    """Bit for bit: the same per-sample kernels on scratch instead of ``(N, ...)`` arrays."""
    m = mech if surface == "plane" else curved
    m = m.with_friction(**FRICTION) if friction else m
    x = task_motion_6d(m, part) if counterpart else (part.q, part.qd, part.qdd)
    kw = dict(counterpart=counterpart, distribution=distribution)
    if distribution == "weighted":
        kw["weights"] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    fused = solve_lean(m, *x, part.bite_force, **kw)
    full = denoc.solve(m, *x, part.bite_force, **kw)
    for name in FIELDS:
        a, b = getattr(full, name), getattr(fused, name)
        if a is None:
            assert b is None, name
        else:
            np.testing.assert_array_equal(b, a, err_msg=name)
    # only what the Solution keeps, unless the distribution needs the chain kinematics
    lean = friction or distribution == "min-norm"
    assert (fused.chains is None) == lean and (fused.R is None) == lean


def test_a_flagged_chunk_gets_the_unfused_message(mech, part):
    q = part.q.copy()
    q[7, 0] = 0.2  # far outside the HKP range: condyle out of range at sample 7
    with pytest.raises(rp.WorkspaceError) as want:
        denoc.solve(mech, q, part.qd, part.qdd, part.bite_force)
    with pytest.raises(rp.WorkspaceError) as got:
        solve_lean(mech, q, part.qd, part.qdd, part.bite_force)
    assert str(got.value) == str(want.value) and got.value.sample == 7


def test_conditioning_at_the_limit_warns_and_raises_as_before(mech, part, monkeypatch):
    # The bound decides only where it suffices: at a limit inside the chew's range of
    # ``cond(J_theta1)`` the fused pass hands over, with the unfused error or warning.
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, part.q, part.qd, part.qdd))
    cond = np.sqrt([np.linalg.cond(J.T @ J) for J in ck.J_theta1])
    monkeypatch.setattr(kinematics.workspace, "COND_LIMIT", float(np.median(cond)))
    args = (mech, part.q, part.qd, part.qdd, part.bite_force)
    with pytest.raises(rp.WorkspaceError) as want:
        denoc.solve(*args)
    with pytest.raises(rp.WorkspaceError) as got:
        solve_lean(*args)
    assert str(got.value) == str(want.value) and "near-singular" in str(got.value)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NearSingularWarning)
        fused = solve_lean(*args, allow_near_singular=True)
        full = denoc.solve(*args, allow_near_singular=True)
    messages = [str(w.message) for w in caught if issubclass(w.category, NearSingularWarning)]
    assert len(messages) == 2 and messages[0] == messages[1]
    np.testing.assert_array_equal(fused.tau, full.tau)


def _spd(draw_scales, seed):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((6, 4)) * np.asarray(draw_scales)
    G = J.T @ J
    Lf = np.linalg.cholesky(G)
    return G, np.ascontiguousarray(Lf)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(1e-2, 1e1), min_size=4, max_size=4),
    st.integers(0, 2**32 - 1),
    st.floats(0.5, 2.0),
)
def test_cond_below_decides_as_the_estimate(scales, seed, factor):
    # ``spd_cond_bound`` bounds the estimate of ``spd_cond`` from above, and ``cond_below``
    # answers what comparing the estimate answers, at limits near it.
    G, Lf = _spd(scales, seed)
    hi, lo, w = np.empty(4), np.empty(4), np.empty(4)
    estimate = checks.spd_cond(G, Lf, hi, lo, w)
    bound = checks.spd_cond_bound(G, Lf, w)
    true = np.linalg.cond(G)
    assert estimate <= true * (1 + 1e-6) and true <= bound * (1 + 1e-6) <= 16 * true * 1.001
    for limit in (factor * np.sqrt(estimate), np.sqrt(estimate), np.sqrt(bound) * factor):
        assert checks.cond_below(G, Lf, limit, hi, lo, w) == (np.sqrt(estimate) < limit)


def test_cond_bound_of_a_broken_factorisation_is_nan():
    G = np.array([[1.0, 2.0], [2.0, 1.0]])  # indefinite
    Lf = np.empty((2, 2))
    checks.cholesky(G, Lf)
    assert np.isnan(checks.spd_cond_bound(G, Lf, np.empty(2)))
    assert not checks.cond_below(G, Lf, 1e300, np.empty(2), np.empty(2), np.empty(2))


@given(st.integers(0, 2**32 - 1))
def test_lu_factors_replay_the_elimination(seed):
    # One factorisation of ``M^T`` serves several right-hand sides (the friction basis):
    # each solve equals a fresh factor-and-solve bit for bit, and solves ``M^T x = b``.
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((6, 6))
    M[:, 0] *= 1e-3  # a small first pivot: rows must be exchanged
    LU, piv = np.empty((6, 6)), np.empty(6)
    dynamics.lu_factor_transpose(M, LU, piv)
    assert np.any(piv != np.arange(6))
    for _ in range(3):
        b = rng.standard_normal(6)
        x, again = b.copy(), b.copy()
        dynamics.lu_solve_factored(LU, piv, x)
        dynamics.lu_solve_transpose(M, again, np.empty((6, 6)), np.empty(6))
        np.testing.assert_array_equal(x, again)
        np.testing.assert_allclose(M.T @ x, b, rtol=0, atol=1e-10 * np.abs(b).max())


def _cold(P, q):
    """``task.parasitic`` of each pose alone (no warm start)."""
    out = []
    for row in q:
        Zq, gq, Zqq, gqq = np.empty(4), np.empty(4), np.empty((4, 4)), np.empty((4, 4))
        Z, g = task.parasitic(P, row, 2, Zq, gq, Zqq, gqq, np.empty(6), np.full(6, np.nan))
        out.append((Z, g, Zq, gq, Zqq, gqq))
    return [np.array(v) for v in zip(*out)]


def test_warm_started_parasitic_solve_equals_the_cold_one(curved):
    # Along the chew each Newton solve starts from the previous sample's ``Z, gamma``
    # (issue 26); the converged answers are the cold starts' to rounding.
    q = np.ascontiguousarray(rp.reference_trajectory().q[::5])
    par = kinematics.parasitic_derivatives(curved, q)
    Z, g, Zq, gq, Zqq, gqq = _cold(pack(curved).P, q)
    np.testing.assert_allclose(par.Z, Z, rtol=0, atol=1e-16)
    np.testing.assert_allclose(par.gamma, g, rtol=0, atol=1e-15)
    for got, want in ((par.Z_q, Zq), (par.gamma_q, gq), (par.Z_qq, Zqq), (par.gamma_qq, gqq)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_a_far_warm_start_is_not_used(curved):
    # A warm start solved at a pose farther than ``WARM_START_RADIUS`` is ignored (it could
    # lie in another root's basin): the answer is the cold start's, bit for bit.
    P, q = pack(curved).P, np.array([0.004, 0.002, 0.01, -0.02])
    Z, g = _cold(P, q[None])[:2]
    far = np.array([0.3, 2.5, *(q + 2 * task.WARM_START_RADIUS)])  # a wrong root, far away
    Zq, gq, Zqq, gqq = np.empty(4), np.empty(4), np.empty((4, 4)), np.empty((4, 4))
    got = task.parasitic(P, q, 2, Zq, gq, Zqq, gqq, np.empty(6), far)
    assert got == (Z[0], g[0])
    np.testing.assert_array_equal(far, [Z[0], g[0], *q])  # the warm start now holds this pose


def test_online_parasitic_failure_has_its_own_status(curved):
    # A warm start at the parabola's vertex (``dF/d(Z, gamma)`` singular): the forward
    # kinematics leaves the surfaces' solutions; the call says so, keeps the warm start, and
    # the next call from a good warm start recovers.
    traj = rp.reference_trajectory(duration=0.01)
    sol = rp.inverse_dynamics(curved, traj)
    args = (sol.theta[3], sol.theta_d[3], sol.theta_dd[3], traj.bite_force[3])
    online = OnlineInverseDynamics(curved, traj.q[0])
    vertex = [0.026 + 0.684 / 16, 0.0, 0.0, 0.0]
    online.q[0] = vertex
    tau, hkp = np.empty(6), np.empty(2)
    assert online.compute(*args, tau, hkp) == Status.PARASITIC_SOLVE_FAILED
    np.testing.assert_array_equal(online.q[0], vertex)
    assert online.forward_kinematics(args[0], np.empty(4)) == Status.PARASITIC_SOLVE_FAILED
    with pytest.raises(rp.WorkspaceError, match=r"^sample 0: no regular solution Z, gamma"):
        online.solve(*args)
    online.q[0] = traj.q[2]
    assert online.compute(*args, tau, hkp) == Status.OK
    np.testing.assert_allclose(tau, sol.tau[3], rtol=0, atol=1e-10 * np.abs(sol.tau).max())


def _numpy_first_bad(tau, hkp, bite, tau_s, F_s, factor):
    finite = np.all(np.isfinite(tau), axis=1) & np.all(np.isfinite(hkp), axis=1)
    ratio = np.max(np.abs(tau), axis=1) / tau_s
    hkp_ratio = np.max(np.abs(hkp), axis=1) / F_s
    bad = ~finite | ~(ratio <= factor) | ~(hkp_ratio <= factor)
    return int(np.argmax(bad)) if np.any(bad) else -1


@given(st.integers(0, 2**32 - 1), st.floats(1.0, 1e3))
def test_compiled_sanity_test_equals_the_numpy_one(mech, seed, factor):
    rng = np.random.default_rng(seed)
    n = 40
    tau_s, F_s = rp.sanity.static_scales(mech, bite := rng.normal(size=(n, 3)) * 50)
    tau = rng.normal(size=(n, 6)) * tau_s[:, None] * factor * rng.uniform(0, 1.2, (n, 1))
    hkp = rng.normal(size=(n, 2)) * F_s[:, None] * factor * rng.uniform(0, 1.2, (n, 1))
    if seed % 3 == 0:
        tau[rng.integers(n), rng.integers(6)] = np.nan
    want = _numpy_first_bad(tau, hkp, bite, tau_s, F_s, factor)
    radius = float(np.max(mech.crank_radius))
    assert first_beyond(scale_weight(mech), radius, tau, hkp, bite, factor) == want
    if want >= 0:
        with pytest.raises(rp.ImplausibleResultError, match=rf"^sample {want}: "):
            check_sanity(mech, tau, hkp, bite, factor)
    else:
        check_sanity(mech, tau, hkp, bite, factor)


def test_online_start_extrapolated_along_the_chew_and_a_written_warm_start_honoured(mech):
    # along the chew the forward kinematics starts from the last two poses extrapolated; a
    # warm start the controller writes (a jump elsewhere) is used as it is, not the history
    traj = rp.reference_trajectory()
    sol = rp.inverse_dynamics(mech, traj)
    online = OnlineInverseDynamics(mech, traj.q[1000])
    tau, hkp = np.empty(6), np.empty(2)
    scale = np.abs(sol.tau).max()
    for n in [*range(1000, 1020), 3000, 3001, 3002]:
        if n == 3000:
            online.q[0] = traj.q[3000] + 1e-4  # the jump: the history points elsewhere
        args = (sol.theta[n], sol.theta_d[n], sol.theta_dd[n], traj.bite_force[n])
        assert online.compute(*args, tau, hkp) == Status.OK, n
        np.testing.assert_allclose(tau, sol.tau[n], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(online.q[0], traj.q[n], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "array, warmed",
    [
        (np.zeros(6), True),
        (np.zeros((4, 6))[2], True),
        (np.zeros(12)[::2], False),
        (np.zeros(6, dtype=np.float32), False),
        (np.zeros((6, 1)), False),
        (np.frombuffer(np.zeros(6).tobytes()), False),  # read-only
        ([0.0] * 6, False),
    ],
)
def test_the_compiled_signature_test_reads_the_flags(array, warmed):
    from rapm_pin.online import _warmed

    assert _warmed(array) == warmed
    if isinstance(array, np.ndarray) and array.ndim == 1 and array.dtype == np.float64:
        flags = array.flags
        assert _warmed(array) == (flags.c_contiguous and flags.writeable and flags.aligned)
