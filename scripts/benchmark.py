#!/usr/bin/env python3
"""Benchmark of every method on the reference chew (same as `rapm bench`); see --help."""

import sys

from rapm_pin.benchmark import main

if __name__ == "__main__":
    sys.exit(main())
