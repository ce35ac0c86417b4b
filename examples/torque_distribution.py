"""Torque distribution: choosing among the torques that all produce the same chew.

The RAPM has six motors for four degrees of freedom, so the torques that drive a motion form a
2-D family ``tau = tau_min + N2 z`` (``N2``: null space of ``J_theta1^T``), and the HKP normal
forces change with ``z``. The paper takes the minimum norm (Eq. 38). This example compares it with
the smallest peak torque (``min-max``), the minimum norm with both condyles pressed onto their
planes (``compressive-hkp``: a real jaw joint can only push) and the minimum norm within torque
limits (``bounded``), on the first chewing cycle.

Run: ``python examples/torque_distribution.py``
"""

from __future__ import annotations

import numpy as np

import rapm_pin as rp

STRATEGIES = {
    "min-norm": {},
    "min-max": {},
    "compressive-hkp": {"margin": 0.5},  # N: each condyle pressed with at least 0.5 N
    "bounded": {"torque_limit": 0.3},  # N*m on every motor
}


def main(duration: float = 0.8) -> dict:
    """Solve the first ``duration`` seconds with each strategy.

    Returns ``F``, peak torque and the smallest HKP force of each.
    """
    mech = rp.load_mechanism()
    traj = rp.reference_trajectory(duration=duration)
    print(f"{'strategy':<16}{'F (N*m)':>10}{'peak |tau| (N*m)':>18}{'min HKP force (N)':>19}")
    figures = {}
    for name, options in STRATEGIES.items():
        sol = rp.inverse_dynamics(mech, traj, distribution=name, distribution_options=options)
        figures[name] = (sol.F, float(np.max(np.abs(sol.tau))), float(np.min(sol.hkp_force)))
        print(
            f"{name:<16}{figures[name][0]:>10.5f}{figures[name][1]:>18.4f}{figures[name][2]:>19.3f}"
        )
    return figures


if __name__ == "__main__":
    main()
