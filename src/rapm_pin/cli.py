"""The ``rapm`` command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from . import __version__
from .errors import RapmError


def _summary_kinematics(mech, traj) -> str:
    from . import kinematics as K

    m = K.ee_motion(mech, traj.q, traj.qd, traj.qdd)
    ck = K.chain_kinematics(mech, m)
    inc = K.point_position(m, mech.end_effector.incisor)
    lines = [
        f"mechanism: {mech.source}",
        f"trajectory: {traj.source}, {traj.n_samples} samples over {traj.t[-1] - traj.t[0]:.3f} s",
        f"parasitic Z: [{m.x6[:, 2].min() * 1e3:.3f}, {m.x6[:, 2].max() * 1e3:.3f}] mm, "
        f"gamma: [{np.degrees(m.x6[:, 5].min()):.3f}, {np.degrees(m.x6[:, 5].max()):.3f}] deg",
        "incisor range (mm): "
        + ", ".join(f"{a} {np.ptp(inc[:, k]) * 1e3:.2f}" for k, a in enumerate("xyz")),
        f"cond(J_EE) max {np.linalg.cond(ck.J_EE).max():.1f}, cond(J_theta1) max {np.linalg.cond(ck.J_theta1).max():.1f}",
        f"{'chain':<14} {'theta min':>10} {'theta max':>10} {'|theta_d| max':>14}  (deg, deg/s)",
    ]
    for k, name in enumerate(mech.chain_names):
        th = np.degrees(ck.theta[:, k])
        lines.append(f"{name:<14} {th.min():>10.3f} {th.max():>10.3f} {np.degrees(np.abs(ck.theta_d[:, k]).max()):>14.2f}")
    return "\n".join(lines)


def cmd_check(args) -> int:
    from .mechanism import load_mechanism
    from .trajectory import reference_trajectory

    mech = load_mechanism(args.mechanism)
    print(f"{mech.source}: valid ({mech.n_chains} chains, sha256 {mech.sha256[:12]})")
    print(_summary_kinematics(mech, reference_trajectory()))
    return 0


def cmd_urdf(args) -> int:
    from .mechanism import load_mechanism
    from .urdf import write_urdf

    mech = load_mechanism(args.mechanism)
    print(write_urdf(mech, args.out))
    return 0


def cmd_demo(args) -> int:
    from .mechanism import load_mechanism
    from .trajectory import reference_trajectory

    mech = load_mechanism()
    print(_summary_kinematics(mech, reference_trajectory()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rapm",
        description="Dynamics of the redundantly actuated chewing robot (6 RSS chains + 2 HKPs).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"rapm-pin {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = sub.add_parser("demo", help="the main job on the packaged reference model",
                       description="Run the reference chew on the packaged reference model.\n\nexample:\n  rapm demo",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    d.set_defaults(func=cmd_demo)

    c = sub.add_parser("check", help="validate a mechanism file and print its workspace summary",
                       description="Validate a mechanism TOML file and print its workspace over the reference chew."
                                   "\n\nexample:\n  rapm check models/rapm_reference.toml",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("mechanism", help="mechanism TOML file")
    c.set_defaults(func=cmd_check)

    u = sub.add_parser("urdf", help="generate the URDF tree of a mechanism file",
                       description="Write the URDF kinematic tree of a mechanism.\n\nexample:\n"
                                   "  rapm urdf models/rapm_reference.toml -o rapm.urdf",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    u.add_argument("mechanism", help="mechanism TOML file")
    u.add_argument("-o", "--out", required=True, help="output URDF file")
    u.set_defaults(func=cmd_urdf)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except RapmError as exc:
        print(f"rapm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rapm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
