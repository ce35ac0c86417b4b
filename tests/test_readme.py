"""The README's Python blocks run as written, in order, in one namespace."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def test_readme_python_blocks_run(capsys):
    blocks = python_blocks()
    assert len(blocks) >= 2
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
    # what the blocks promise: round trips and the methods' shapes
    traj, mech, sol = namespace["traj"], namespace["mech"], namespace["sol"]
    assert np.max(np.abs(namespace["q_back"] - traj.q)) < 1e-10
    assert sol.tau.shape == (traj.n_samples, 6)
    assert capsys.readouterr().out.strip().startswith("http://127.0.0.1:")
    assert mech.n_chains == 6
