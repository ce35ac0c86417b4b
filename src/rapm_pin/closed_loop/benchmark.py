"""Timing of the generic layer on the peer models (rows for ``rapm_pin.benchmark``).

For each model: consistent states (closed configuration, velocity and the accelerations of random
motor torques) are prepared once; then :meth:`~.ConstrainedModel.inverse_dynamics` and
:meth:`~.ConstrainedModel.forward_dynamics` are timed over them, one sample per call. The caller
divides by its ``pin.rnea`` unit of the same run.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from .four_bar import four_bar
from .ladder_quadruped import ladder_quadruped
from .loaders import load_closed_loop
from .model import ConstrainedModel

#: the peer models shipped with the test data of a source tree
PEER_MODELS = Path(__file__).resolve().parents[3] / "tests" / "data" / "peer_models"


def peer_models() -> dict[str, ConstrainedModel]:
    """The models the generic layer is timed on.

    Returns:
        ``{name: model}``: Pinocchio's four-bar, the peer models found in the source tree and
        the 16-loop :func:`.ladder_quadruped.ladder_quadruped`.

    """
    models = {"four_bar": four_bar()}
    epr = PEER_MODELS / "example_parallel_robots"
    for name in (
        "5bar_linkage",
        "5bar_linkage_iso3d",
        "5bar_linkage_iso6d",
        "robot_delta",
        "digit_like",
    ):
        if (epr / name).is_dir():
            models[name] = load_closed_loop(epr / name)
    cassie = PEER_MODELS / "mujoco_menagerie" / "cassie_dyn.xml"
    if cassie.is_file():
        models["cassie"] = load_closed_loop(cassie)
    models["ladder_quadruped"] = ladder_quadruped()  # 16 loops, 44 DOF, built in code
    return models


def consistent_states(cm: ConstrainedModel, n: int, seed: int = 0) -> list[tuple]:
    """States on the constraints to time the dynamics on.

    Args:
        cm: the model.
        n: number of states.
        seed: of the random perturbations, velocities and torques.

    Returns:
        ``n`` tuples ``(q (nq,), v (nv,), a (nv,), tau (na,))``: ``q`` closed near the
        reference, ``v`` in the null space of ``J_c``, ``a`` the forward dynamics of the
        random motor torques ``tau``.

    """
    rng = np.random.default_rng(seed)
    q0 = cm.project_configuration(cm.q_reference)
    states = []
    for _ in range(n):
        q = cm.project_configuration(
            pin.integrate(cm.model, q0, 0.05 * rng.standard_normal(cm.model.nv))
        )
        N = cm.null_space_basis(cm.jacobian(q))
        v = N @ rng.standard_normal(N.shape[1])
        tau = rng.standard_normal(len(cm.actuators))
        a, _ = cm.forward_dynamics(q, v, tau)
        states.append((q, v, a, tau))
    return states


def _median_per_call(fn, states, repeat: int) -> float:
    fn(*states[0])  # warm-up
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        for s in states:
            fn(*s)
        runs.append(time.perf_counter() - t)
    return statistics.median(runs)


def time_models(smoke: bool = False) -> dict:
    """Benchmark rows of the generic layer on every peer model.

    ``closed_loop_id/<model>`` (one sample per call), ``closed_loop_id_batch/<model>`` (all
    samples in one :meth:`~.ConstrainedModel.inverse_dynamics_samples` call) and
    ``closed_loop_fd/<model>``.

    Args:
        smoke: a few samples only.

    Returns:
        ``{key: {"seconds", "samples", "rows", "rank", "mobility", "motors", "nq", "nv"}}``:
        seconds for the ``samples`` samples (median of repetitions).

    """
    n, repeat = (3, 1) if smoke else (50, 5)
    rows = {}
    for name, cm in peer_models().items():
        states = consistent_states(cm, n)
        info = {
            "samples": n,
            "rows": cm.n_rows,
            "rank": cm.n_independent_rows,
            "mobility": cm.mobility,
            "motors": len(cm.actuators),
            "nq": cm.model.nq,
            "nv": cm.model.nv,
        }
        rows[f"closed_loop_id/{name}"] = info | {
            "seconds": _median_per_call(
                lambda q, v, a, tau: cm.inverse_dynamics(q, v, a), states, repeat
            )
        }
        Q, V, A = (np.array([s[k] for s in states]) for k in range(3))
        rows[f"closed_loop_id_batch/{name}"] = info | {
            "seconds": _median_per_call(
                lambda *_: cm.inverse_dynamics_samples(Q, V, A), states[:1], repeat
            )
        }
        rows[f"closed_loop_fd/{name}"] = info | {
            "seconds": _median_per_call(
                lambda q, v, a, tau: cm.forward_dynamics(q, v, tau), states, repeat
            )
        }
    return rows
