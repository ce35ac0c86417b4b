"""Agility Cassie from MuJoCo Menagerie: loops, springs, gears, under-actuation.

A free-floating pelvis, ball joints, four ``<equality><connect>`` loops (12 rows of rank 10),
22 degrees of freedom and 10 motors.

It closes the loops from the ``qpos0`` reference, completes a state with the floating base in the
task, computes what the motors (with the joint springs read from the file) produce, recovers the
motor torques and commands (``tau / gear``) by inverse dynamics, prints the loop forces, and
shows that arbitrary accelerations of this under-actuated robot are refused.

    python examples/cassie.py [path/to/cassie.xml] [--show]
"""

import argparse
from pathlib import Path

import numpy as np

from rapm_pin.closed_loop import ConstrainedModel, load_closed_loop
from rapm_pin.errors import InfeasibleMotionError

DEFAULT = (
    Path(__file__).resolve().parents[1] / "tests/data/peer_models/mujoco_menagerie/cassie_dyn.xml"
)
LEG = ("hip-roll", "hip-yaw", "hip-pitch", "knee", "shin", "heel-spring", "plantar-rod")
TASK = ["cassie-pelvis_free"] + [f"{side}-{j}" for side in ("left", "right") for j in LEG]


def main(argv=None) -> int:
    """Run the example."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("path", nargs="?", default=str(DEFAULT), help="MJCF file")
    ap.add_argument("--show", action="store_true", help="display the state in meshcat")
    args = ap.parse_args(argv)
    loaded = load_closed_loop(args.path)
    cm = ConstrainedModel(loaded.model, loaded.constraints, loaded.actuated, task=TASK)
    cm.stiffness, cm.spring_reference = loaded.stiffness, loaded.spring_reference
    print(
        f"nq {cm.model.nq}, nv {cm.model.nv}; rows {cm.n_rows}, independent "
        f"{loaded.n_independent_rows}, mobility {loaded.mobility}, motors {len(cm.actuated)}"
    )
    q_closed = loaded.project_configuration(loaded.q_reference)
    v_task = np.zeros(cm.task_v.size)
    v_task[:6] = [0.1, 0.0, 0.0, 0.0, 0.2, 0.0]  # pelvis moving forward and pitching
    state = cm.complete_state(q_closed, v_task, np.zeros(cm.task_v.size))
    print("residuals:", {k: f"{x:.1e}" for k, x in state.residuals.items()})
    passive = cm.passive_torques(state.q, state.v)
    tau = 2.0 * np.ones(len(cm.actuated))
    a, _ = cm.forward_dynamics(state.q, state.v, tau, passive=passive)
    result = cm.inverse_dynamics(state.q, state.v, a, passive=passive)
    for joint, t, gear in zip(cm.actuated, result.tau, loaded.gear):
        print(f"tau[{joint:16s}] = {t:+.6f} N*m   motor command {t / gear:+.6f}")
    for name, force in result.constraint_forces.items():
        print(f"force[{name}] = {np.round(force, 4)} N")
    print(
        f"{result.minimum_norm_rows} dependent rows (minimum-norm forces); "
        f"residual {result.residual:.1e}"
    )
    try:
        cm.inverse_dynamics(state.q, state.v, state.a, passive=passive)
    except InfeasibleMotionError as exc:
        print(f"zero task accelerations (the pelvis would have to float): {exc}")
    if args.show:
        from rapm_pin.closed_loop.visuals import show

        show(cm, state.q)
        input("meshcat open; press Enter to quit ")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
