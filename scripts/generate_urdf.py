#!/usr/bin/env python3
"""Regenerate models/urdf/rapm_reference.urdf (or OUT) from a mechanism TOML file."""

import argparse
from pathlib import Path

import rapm_pin as rp
from rapm_pin.urdf import write_urdf

ROOT = Path(__file__).resolve().parents[1]

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mechanism", nargs="?", default=str(ROOT / "models" / "rapm_reference.toml"))
    ap.add_argument("-o", "--out", default=str(ROOT / "models" / "urdf" / "rapm_reference.urdf"))
    args = ap.parse_args()
    print(write_urdf(rp.load_mechanism(args.mechanism), args.out))
