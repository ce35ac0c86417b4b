"""SVD-free inverse dynamics where the ranks are certified (``certified_minimum_norm``)."""

import numpy as np
import pytest
from closed_loop_peers import EXPECTED, load

from rapm_pin.closed_loop import inverse
from rapm_pin.closed_loop.benchmark import consistent_states
from rapm_pin.closed_loop.ladder_quadruped import ladder_quadruped


def _samples(cm, n=6):
    states = consistent_states(cm, n, seed=1)
    Q, V, A = (np.array([s[k] for s in states]) for k in range(3))
    J = np.array([cm.jacobian(q) for q in Q])
    B = np.array([cm.bias(q, v, a) for q, v, a in zip(Q, V, A)])
    return states, J, B


@pytest.mark.parametrize("name", [*EXPECTED, "ladder_quadruped"])
def test_certified_answers_are_the_svd_answers(name):
    cm = ladder_quadruped() if name == "ladder_quadruped" else load(name)
    states, J, B = _samples(cm)
    certified = inverse.certified_minimum_norm(cm, J, B)
    assert certified is not None and certified[0].all()  # regular states: no SVD needed
    _, PS, Pb, tau, lam, rank, spanned = certified
    PS_s, Pb_s, tau_s, lam_s, rank_s, spanned_s = inverse._svd_solution(cm, J, B)
    assert (rank == rank_s).all() and (spanned == spanned_s).all()
    scale = np.abs(B).max()
    np.testing.assert_allclose(tau, tau_s, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(lam, lam_s, rtol=0, atol=1e-9 * max(scale, np.abs(lam_s).max()))
    # the torques that produced the motion come back (to the precision of b: the 5-bar's
    # closure bodies weigh 654,498 kg)
    T = np.array([s[3] for s in states])
    np.testing.assert_allclose(tau, T, rtol=0, atol=1e-9 * max(scale, np.abs(T).max()))


def test_a_singular_sample_goes_to_the_svd():
    """The four-bar folded flat: its rows lose rank there, the certificate says no."""
    cm = load("four_bar")
    q = np.array([0.0, 0.0, 0.0])  # links aligned: not a closed state, but rows of rank 1
    J = cm.jacobian(q)[None]
    B = np.ones((1, 3))
    assert not inverse.certified_minimum_norm(cm, J, B)[0][0]


def test_ladder_quadruped_is_the_documented_mechanism():
    cm = ladder_quadruped()
    assert (cm.model.nv, cm.n_rows, cm.n_independent_rows, cm.mobility, len(cm.actuated)) == (
        44,
        48,
        32,
        12,
        12,
    )
    assert np.abs(cm.residual(cm.q_reference)).max() < 1e-15  # built closed


@pytest.mark.parametrize(
    "name",
    [
        "5bar_linkage",
        "5bar_linkage_iso3d",
        "robot_delta",
        "digit_like",
        "cassie",
        "ladder_quadruped",
    ],
)
def test_bulk_drifts_are_the_per_row_drifts(name):
    """LOCAL rows (``points.LocalDrifts``) and point rows in bulk against the per-row drifts."""
    cm = ladder_quadruped() if name == "ladder_quadruped" else load(name)
    # URDF+YAML rows are LOCAL (LocalDrifts); the MJCF loader's connects are world-aligned point
    # rows (Cassie), as are the ladder's
    bulk = cm._points if name in ("cassie", "ladder_quadruped") else cm._welds
    assert bulk is not None
    states = consistent_states(cm, 4, seed=2)
    Q, V = np.array([s[0] for s in states]), np.array([s[1] for s in states])
    per_row = np.array([cm.drift(q, v) for q, v in zip(Q, V)])
    np.testing.assert_allclose(
        cm._drifts(Q, V), per_row, rtol=0, atol=1e-13 * np.abs(per_row).max()
    )
