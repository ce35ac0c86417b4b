"""``kernels.jit``: every kernel sets numba's runtime explicitly, and nothing leaks.

The per-sample kernels run without numba's reference counting (``jit.kernel``): a kernel that
created an array there would leak it, and one compiled without the setting would inherit its
caller's. So: every cached dispatcher of the package was made by ``kernel`` or
``runtime_kernel``, and numba's allocation counters balance over every compiled path.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import textwrap

import pytest
from numba.core.errors import NumbaRuntimeError, TypingError

from rapm_pin import numba_cache
from rapm_pin.kernels import jit


def _dispatchers():
    modules = [importlib.import_module(name) for name in numba_cache.KERNEL_MODULES]
    return numba_cache.cached_kernels(modules)


def test_every_kernel_sets_the_runtime_explicitly():
    found = _dispatchers()
    assert len(found) > 100
    for d in found:
        assert d.targetoptions.get("_nrt") in (True, False), d.py_func.__qualname__


def test_a_kernel_that_creates_an_array_does_not_compile():
    import numpy as np

    @jit.kernel(cache=False)
    def creates(x):
        y = np.empty(3)
        y[0] = x[0]
        return y[0]

    with pytest.raises((NumbaRuntimeError, TypingError)):
        creates(np.ones(3))

    @jit.runtime_kernel(cache=False)
    def allowed(x):
        y = np.empty(3)
        y[0] = x[0]
        return y[0]

    assert allowed(np.ones(3)) == 1.0


_PATHS = textwrap.dedent(
    """
    import json
    import numpy as np
    from numba.core.runtime import rtsys
    from rapm_pin import inverse_dynamics, load_mechanism, reference_trajectory, simulation
    from rapm_pin.online import OnlineInverseDynamics
    from rapm_pin.reports import surface_pair

    mech = load_mechanism()
    traj = reference_trajectory().slice(1000, 1100)
    mech_f = mech.with_friction(friction=0.1, friction_velocity=1e-3, viscous_friction=1e-4,
                                coulomb_friction=2e-3, coulomb_velocity=0.05)
    mech_q = surface_pair(mech)["quadric"]

    def every_path():
        for m in (mech, mech_f, mech_q):
            sol = inverse_dynamics(m, traj)
            inverse_dynamics(m, traj, "pinocchio")  # the seeds, the closed-loop passes
            inverse_dynamics(m, traj, counterpart=True)
            inverse_dynamics(m, traj, distribution="compressive-hkp")
            online = OnlineInverseDynamics(m, traj.q[0])
            tau, hkp, q = np.empty(6), np.empty(2), np.empty(4)
            for n in range(0, traj.n_samples, 10):
                online.compute(sol.theta[n], sol.theta_d[n], sol.theta_dd[n],
                               traj.bite_force[n], tau, hkp)
                online.forward_kinematics(sol.theta[n], q)
        ref = reference_trajectory(duration=0.005)
        for m in (mech, mech_f):
            simulation.simulate(simulation.LeanPlant(m), simulation.ComputedTorque(m), ref)

    every_path()  # compiles (or loads) every kernel first
    counts = []
    for _ in range(3):
        before = rtsys.get_allocation_stats()
        every_path()
        after = rtsys.get_allocation_stats()
        counts.append([after.alloc - before.alloc, after.free - before.free,
                       after.mi_alloc - before.mi_alloc, after.mi_free - before.mi_free])
    print(json.dumps(counts))
    """
)


def test_numba_allocations_balance_on_every_compiled_path():
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    run = subprocess.run(
        [sys.executable, "-c", _PATHS], env=env, capture_output=True, text=True, timeout=900
    )
    assert run.returncode == 0, run.stderr[-2000:]
    counts = json.loads(run.stdout.strip().splitlines()[-1])
    for alloc, free, mi_alloc, mi_free in counts:
        assert alloc > 0  # the loops' scratch: the counters do count
        assert alloc == free
        assert mi_alloc == mi_free
