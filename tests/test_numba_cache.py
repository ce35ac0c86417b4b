"""numba's cache and the kernels' sources (issue 25, ``rapm_pin.numba_cache``).

A copy of the package in a temporary directory: a kernel (``kernels.dynamics.motor_friction``)
is compiled and cached, then the kernel it calls from another file
(``friction.motor_friction_torque``) is edited. numba alone serves the stale machine code (it
checks the timestamp of the caller's own file only); with the source-hash stamp the edit is
compiled in, and the next run loads the fresh cache.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import rapm_pin

SCRIPT = """
import json, sys, types
if sys.argv[1] == "numba-only":  # numba's own invalidation, without the stamp check
    sys.modules["rapm_pin.numba_cache"] = types.SimpleNamespace(refresh=lambda: [])
import numpy as np
import rapm_pin
from rapm_pin.kernels import dynamics, layout
emptied = rapm_pin.numba_cache.refresh() if sys.argv[1] == "refresh-again" else None
C = np.zeros((6, layout.N_COL))
C[:, layout.B_VISC], C[:, layout.W_COUL] = 1.0, 1.0
out = np.empty(6)
dynamics.motor_friction(C, np.full(6, 2.0), out)
stats = dynamics.motor_friction.stats
print(json.dumps({"tau": out[0], "hits": sum(stats.cache_hits.values()), "emptied": emptied}))
"""


def _run(root: Path, mode: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # cache beside sources
    env["PYTHONPATH"] = str(root)
    r = subprocess.run(
        [sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, env=env, cwd=root
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_an_edited_callee_in_another_file_is_never_run_stale(tmp_path):
    package = tmp_path / "rapm_pin"
    shutil.copytree(
        Path(rapm_pin.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__")
    )
    first = _run(tmp_path, "plain")
    assert first["tau"] == 2.0 and first["hits"] == 0  # b theta_d, compiled
    assert (package / "kernels" / "__pycache__" / "rapm_pin_kernels.sha256").is_file()
    assert _run(tmp_path, "plain")["hits"] == 1  # loaded from the cache
    source = package / "friction.py"
    text = source.read_text()
    assert text.count("out[i] = b[i] * theta_d[i] + coulomb") == 1
    edited = text.replace("out[i] = b[i] * theta_d[i]", "out[i] = 3.0 * b[i] * theta_d[i]")
    source.write_text(edited)
    stale = _run(tmp_path, "numba-only")
    assert stale["tau"] == 2.0 and stale["hits"] == 1  # numba alone: the old callee, from cache
    fresh = _run(tmp_path, "plain")
    assert fresh["tau"] == 6.0 and fresh["hits"] == 0  # the stamp differed: compiled again
    again = _run(tmp_path, "refresh-again")
    assert again == {"tau": 6.0, "hits": 1, "emptied": []}  # stamp current: the fresh cache
