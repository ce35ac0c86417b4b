"""Robotiq 2F-85 from MuJoCo Menagerie, as published: one actuator, two four-bar fingers.

The file uses ``<default>`` classes, hinges offset from their bodies (joint ``pos``), two
``<equality><connect>`` loops, a ``<equality><joint>`` coupling of the two drivers, a fixed tendon
driven by one ``<general>`` (position-like) actuator and inertia from mesh geoms. MuJoCo compiles
it; the loader builds the Pinocchio model from the compiled arrays and checks it against MuJoCo.

At a closed posture with the driver at ``--driver`` rad, at rest, the example finds the actuator
force that holds the driver still against gravity and the finger springs (the pads, two
unactuated degrees of freedom, still accelerate), the loop forces, and checks both against
MuJoCo: its equations of motion with that force and those loop forces, and the control
``ctrl`` for which MuJoCo's actuator produces that force. Where that force or control is beyond
the actuator's ``forcerange``/``ctrlrange`` (near the open end, ``--driver 0``, the control is
below 0), MuJoCo clamps it and the example says the posture is not held.

    python examples/robotiq_gripper.py [--driver 0.4]
"""

import argparse
import warnings
from pathlib import Path

import mujoco
import numpy as np

from rapm_pin.closed_loop import load_closed_loop, mjcf

DEFAULT = (
    Path(__file__).resolve().parents[1]
    / "tests/data/peer_models/mujoco_menagerie/robotiq_2f85/2f85.xml"
)


def main(argv=None) -> int:
    """Run the example."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("path", nargs="?", default=str(DEFAULT), help="MJCF file")
    ap.add_argument("--driver", type=float, default=0.4, help="driver angle (rad, 0 to 0.8)")
    args = ap.parse_args(argv)
    cm = load_closed_loop(args.path)
    print(
        f"nq {cm.model.nq}, nv {cm.model.nv}; rows {cm.n_rows}, independent "
        f"{cm.n_independent_rows}, mobility {cm.mobility}, actuators {list(cm.actuators)}"
    )
    worst = mjcf.check_against_mujoco(cm)
    print("agreement with MuJoCo at load:", {k: f"{x:.1e}" for k, x in worst.items()})
    # a closed posture with the right driver at the requested angle
    driver = cm.model.joints[cm.model.getJointId("right_driver_joint")]
    q = cm.q_reference.copy()
    q[driver.idx_q] = args.driver
    q = cm.project_configuration(q, fixed=[driver.idx_v])
    v = np.zeros(cm.model.nv)
    passive = cm.passive_torques(q, v)
    # the accelerations are affine in the actuator force: hold the driver (a_driver = 0)
    a0, _ = cm.forward_dynamics(q, v, np.zeros(1), passive=passive)
    a1, _ = cm.forward_dynamics(q, v, np.ones(1), passive=passive)
    force = -a0[driver.idx_v] / (a1[driver.idx_v] - a0[driver.idx_v])
    a, lam = cm.forward_dynamics(q, v, np.array([force]), passive=passive)
    result = cm.inverse_dynamics(q, v, a, passive=passive)
    print(f"driver {args.driver:.3f} rad: actuator force to hold it {force:+.6f} N")
    print(f"inverse dynamics of the resulting motion: tau {result.tau[0]:+.6f} N")
    for name in ("right_follower_joint", "right_spring_link_joint"):
        joint = cm.model.joints[cm.model.getJointId(name)]
        print(f"  a[{name}] = {a[joint.idx_v]:+.4f} rad/s^2 (unactuated, not held)")
    for name, f in result.constraint_forces.items():
        print(f"force[{name}] = {np.round(f, 5) + 0.0} (N, world axes; N*m for the coupling)")
    # MuJoCo: its equations of motion with this force and these loop forces
    ref = cm.mujoco
    data = mujoco.MjData(ref.model)
    data.qpos[:] = ref.qpos(q)
    with warnings.catch_warnings():  # said below, in the example's words
        warnings.simplefilter("ignore")
        ctrl = ref.actuator_controls(cm, result.tau, q, v)
    beyond = ref.limits_exceeded(result.tau, ctrl)
    data.ctrl[:] = ctrl
    mujoco.mj_forward(ref.model, data)
    M = np.zeros((ref.model.nv, ref.model.nv))
    mujoco.mj_fullM(ref.model, data, M)
    b = M @ ref.qacc(q, v, a) + data.qfrc_bias - data.qfrc_passive
    gap = b - data.qfrc_actuator - cm.jacobian(q).T @ result.lam
    lo, hi = ref.model.actuator_forcerange[0]
    print(
        f"MuJoCo: ctrl {ctrl[0]:.4f} of 0..255 gives actuator_force "
        f"{data.actuator_force[0]:+.6f} N (forcerange {lo:g}..{hi:g} N); equations of motion "
        f"residual {np.abs(gap).max():.1e} N*m; loop residual "
        f"{np.abs(data.efc_pos[data.efc_type == 0]).max():.1e}"
    )
    for line in beyond:  # MuJoCo clamps it: its actuator cannot hold this posture
        print(f"NOT HELD in MuJoCo: {line} (MuJoCo clamps it)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
