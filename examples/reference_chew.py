"""Inverse dynamics of the reference chew by the three methods of the package.

Loads the packaged chewing robot (six RSS chains, a mandible on two condyle planes), evaluates
the 5 s peanut chew at 1 kHz with the paper's DeNOC (Eqs. 21-38), the Pinocchio layer (URDF tree
closed by constraint models) and the task-space Lagrangian model, and prints Table 1's figure of
merit ``F`` (Eq. 39) for the RAPM and its 6RSS counterpart, the peak torques and HKP forces and
how far the methods are apart.

Run: ``python examples/reference_chew.py [--duration 5.0]``
"""

from __future__ import annotations

import argparse

import numpy as np

import rapm_pin as rp


def main(duration: float = 5.0) -> dict:
    """Solve the chew of ``duration`` seconds (s) by every method; return the figures printed."""
    mech = rp.load_mechanism()  # the packaged reference mechanism
    traj = rp.reference_trajectory(duration=duration)  # q_EE = [X, Y, alpha, beta] (m, rad)
    rapm = {
        m: rp.inverse_dynamics(mech, traj, method=m) for m in ("denoc", "pinocchio", "lagrange")
    }
    six_rss = rp.inverse_dynamics(mech, traj, counterpart=True)  # same 6-D motion, no HKPs
    ref = rapm["denoc"]
    print(f"{traj.n_samples} samples over {duration:g} s")
    print(
        f"F (Eq. 39): RAPM {ref.F:.5f} N*m, 6RSS {six_rss.F:.5f} N*m, ratio {six_rss.F / ref.F:.3f}"
    )
    print(
        f"peak |tau|: {np.max(np.abs(ref.tau)):.4f} N*m; HKP normal forces "
        f"{ref.hkp_force.min():.3f} .. {ref.hkp_force.max():.3f} N (positive: the plane pushes)"
    )
    scale = np.max(np.abs(ref.tau))
    gaps = {
        m: float(np.max(np.abs(s.tau - ref.tau)) / scale) for m, s in rapm.items() if m != "denoc"
    }
    for m, gap in gaps.items():
        print(f"{m:>10} vs denoc: largest torque difference {gap:.1e} of the peak torque")
    return {"F_rapm": ref.F, "F_6rss": six_rss.F, "gaps": gaps}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--duration", type=float, default=5.0, help="seconds of the chew (default 5)"
    )
    main(parser.parse_args().duration)
