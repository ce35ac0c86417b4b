import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import rapm_pin as rp
from rapm_pin import kinematics

# Property-based tests: a fast default profile; HYPOTHESIS_PROFILE=thorough for a long run.
settings.register_profile(
    "fast", max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "thorough",
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fast"))

DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def mech():
    return rp.load_mechanism()


@pytest.fixture(scope="session")
def traj():
    return rp.reference_trajectory()


#: The friction of issue 16's example: mu 0.1, v_s 1 mm/s, the same friction in every motor.
FRICTION = dict(
    friction=0.1,
    friction_velocity=1e-3,
    viscous_friction=1e-4,
    coulomb_friction=2e-3,
    coulomb_velocity=0.05,
)


@pytest.fixture(scope="session")
def mf(mech):
    """The reference mechanism with ``FRICTION``."""
    return mech.with_friction(**FRICTION)


@pytest.fixture(scope="session")
def golden():
    return dict(np.load(DATA / "golden_reference_chew.npz"))


def central_difference(f, x, h):
    """Fourth-order central difference of ``f`` at ``x`` along the last axis entries of ``x``."""
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.shape[-1]):
        e = np.zeros_like(x)
        e[..., j] = h
        cols.append((-f(x + 2 * e) + 8 * f(x + e) - 8 * f(x - e) + f(x - 2 * e)) / (12 * h))
    return np.stack(cols, -1)


def time_derivative(f, t, h=1e-4):
    """Fourth-order central difference in time of ``f(t)``."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def assert_rel(a, b, rtol, what=""):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(np.max(np.abs(b)), 1e-300)
    err = np.max(np.abs(a - b)) / scale
    assert err <= rtol, f"{what}: relative error {err:.3e} > {rtol:.1e}"


def random_feasible_poses(mech, n, seed=0):
    """Random task poses spread over (and a little beyond) the reference chew's range."""
    rng = np.random.default_rng(seed)
    lo = np.array([-0.0005, -0.003, -0.03, -0.02])
    hi = np.array([0.004, 0.003, 0.03, 0.2])
    out = []
    while len(out) < n:
        q = lo + (hi - lo) * rng.random(4)
        try:
            kinematics.inverse_kinematics(mech, q)
        except rp.WorkspaceError:
            continue
        out.append(q)
    return np.array(out)


def pytest_sessionstart(session):
    """Compile the kernels once before the tests when numba's cache is cold (a fresh clone).

    The ``rapm`` subprocesses of the CLI tests would otherwise print the first-run notice
    ("compiling kernels ...") on stderr, which those tests compare exactly;
    ``tests/test_userpath_small.py`` tests the notice itself.
    """
    from rapm_pin import kernels
    from rapm_pin.online import OnlineInverseDynamics

    if kernels.cache_is_cold():
        mech, chew = rp.load_mechanism(), rp.reference_trajectory()
        rp.inverse_dynamics(mech, chew.slice(0, 20))
        OnlineInverseDynamics(mech, q0=chew.q[0])
