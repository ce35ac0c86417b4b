"""The Delta of Gepetto's example-parallel-robots: dependent rows, light closure bodies.

Loaded from robot.urdf + robot.yaml: three 6-D welds of planar loops, 18 rows of rank 9;
5 degrees of freedom (3 of them spins of the light closure bodies) and 2 motors.

It completes a state from the motors and the spins, computes the accelerations that given motor
torques produce (forward dynamics), recovers the torques by inverse dynamics and prints the
constraint forces (9 of the 18 directions are dependent: minimum-norm), then the torques that
hold the completed state (zero task accelerations: feasible, as the spins carry no load).

    python examples/delta.py [path/to/robot_delta] [--show]
"""

import argparse
from pathlib import Path

import numpy as np

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop

DEFAULT = (
    Path(__file__).resolve().parents[1]
    / "tests/data/peer_models/example_parallel_robots/robot_delta"
)
TASK = ["mot1_rod1", "mot1_rod2", "closedloop1_A", "closedloop2_A", "closedloop3_A"]


def main(argv=None) -> int:
    """Run the example."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "path", nargs="?", default=str(DEFAULT), help="robot.urdf + robot.yaml directory"
    )
    ap.add_argument("--show", action="store_true", help="display the state in meshcat")
    args = ap.parse_args(argv)
    loaded = load_closed_loop(args.path)
    cm = ConstrainedModel(loaded.model, loaded.constraints, loaded.actuated, task=TASK)
    print(
        f"rows {cm.n_rows}, independent {loaded.n_independent_rows}, mobility {loaded.mobility}, "
        f"motors {len(cm.actuated)}"
    )
    q_guess = loaded.project_configuration(loaded.q_reference)
    state = cm.complete_state(q_guess, np.array([0.3, -0.2, 0.0, 0.0, 0.0]), np.zeros(5))
    print("residuals:", {k: f"{x:.1e}" for k, x in state.residuals.items()})
    tau = np.array([0.05, -0.02])
    a, _ = cm.forward_dynamics(state.q, state.v, tau)
    result = cm.inverse_dynamics(state.q, state.v, a)
    for joint, t in zip(cm.actuated, result.tau):
        print(f"tau[{joint}] = {t:+.6e} N*m (given {tau[cm.actuated.index(joint)]:+.2e})")
    for name, force in result.constraint_forces.items():
        print(f"wrench[{name}] = {np.round(force, 6)}")
    print(
        f"{result.minimum_norm_rows} dependent rows (minimum-norm forces); "
        f"residual {result.residual:.1e}"
    )
    held = cm.inverse_dynamics(state.q, state.v, state.a)  # the completed (zero) accelerations
    print(f"torques for zero task accelerations: {np.round(held.tau, 9)} N*m")
    if args.show:
        from rapm_pin.closed_loop.visuals import show

        show(cm, state.q)
        input("meshcat open; press Enter to quit ")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
