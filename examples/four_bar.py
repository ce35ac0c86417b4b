"""Pinocchio's four-bar linkage: complete a state from the crank, print torque and loop force.

The loop is planar but closed by a 3-D point constraint: 3 rows of rank 2. The crank torque is
unique; of the loop force, the component along the dependent (out-of-plane) row is not
determined by rigid bodies and is reported as the minimum-norm one (zero).

    python examples/four_bar.py [--both] [--show]
"""

import argparse

import numpy as np

from rapm_pin.closed_loop import ConstrainedModel
from rapm_pin.closed_loop.four_bar import four_bar


def main(argv=None) -> int:
    """Run the example."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--both", action="store_true", help="drive both cranks (redundant actuation)")
    ap.add_argument("--show", action="store_true", help="display the state in meshcat")
    args = ap.parse_args(argv)
    base = four_bar(("link_B1", "link_B2") if args.both else ("link_B1",))
    cm = ConstrainedModel(base.model, base.constraints, base.actuated, task=["link_B1"])
    print(
        f"rows {cm.n_rows}, independent {base.n_independent_rows}, mobility {base.mobility}, "
        f"motors {len(cm.actuated)}"
    )
    state = cm.complete_state(base.q_reference, np.array([0.8]), np.array([2.0]))
    print(
        "q =",
        np.round(state.q, 6),
        " residuals:",
        {k: f"{x:.1e}" for k, x in state.residuals.items()},
    )
    result = cm.inverse_dynamics(state.q, state.v, state.a)
    for joint, tau in zip(cm.actuated, result.tau):
        print(f"tau[{joint}] = {tau:+.6f} N*m")
    for name, force in result.constraint_forces.items():
        print(
            f"force[{name}] = {np.round(force, 6)} N (LOCAL axes; {result.minimum_norm_rows} "
            "dependent row, minimum-norm)"
        )
    print(f"dynamics residual {result.residual:.1e}; internal torques: {result.internal}")
    if args.show:
        from rapm_pin.closed_loop.visuals import show

        show(cm, state.q)
        input("meshcat open; press Enter to quit ")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
