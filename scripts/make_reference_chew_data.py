#!/usr/bin/env python3
"""Regenerate examples/data/: the package's reference chew as the files a user would bring.

``reference_chew.csv``: the task trajectory (``t,X,Y,alpha,beta``, rates, accelerations and the
bite force; ``rapm solve --trajectory``); ``reference_chew_joints.csv``: its crank angles,
rates and accelerations (``rapm solve --joints``, ``rapm identify --joints``), by the closed-form
chain kinematics of the reference mechanism; ``reference_chew_bite.csv``: its bite force
``t,Fx,Fy,Fz`` (``--bite``). All from ``rapm_pin.reference_trajectory()`` (5 s at 1 kHz, analytic
derivatives) and written by the package's own writers.
"""

import argparse
from pathlib import Path

import rapm_pin as rp
from rapm_pin import kinematics
from rapm_pin.io import write_csv
from rapm_pin.outputs import joints_table
from rapm_pin.trajectory import FORCE_COLUMNS, write_trajectory_csv

ROOT = Path(__file__).resolve().parents[1]


def main(out: Path) -> list[Path]:
    """Write the three files into ``out``; returns their paths."""
    mech = rp.load_mechanism()
    traj = rp.reference_trajectory()
    ck = kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, traj.q, traj.qd, traj.qdd))
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "reference_chew.csv", out / "reference_chew_joints.csv"]
    paths.append(out / "reference_chew_bite.csv")
    write_trajectory_csv(traj, paths[0])
    write_csv(paths[1], *joints_table(mech.chain_names, traj.t, ck.theta, ck.theta_d, ck.theta_dd))
    write_csv(paths[2], ["t", *FORCE_COLUMNS], [traj.t, traj.bite_force])
    return paths


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("-o", "--out", default=str(ROOT / "examples" / "data"))
    for p in main(Path(ap.parse_args().out)):
        print(p)
