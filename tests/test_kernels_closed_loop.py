"""The compiled passes of the generic closed-loop layer (``kernels.closed_loop``, issue 25).

Each is compared with an independent numpy route: the eigenvalue criterion and the SVD for the
task minimum norm's certificate, dense inverses for the block inverse and its task map, numpy
products for the right-hand sides and the rate residuals.
"""

import numpy as np
import pytest
from closed_loop_peers import load
from conftest import assert_rel, random_feasible_poses

from rapm_pin.closed_loop import ConstrainedModel, batch, blocks
from rapm_pin.closed_loop.benchmark import consistent_states
from rapm_pin.kernels import closed_loop as closed_loop_kernels
from rapm_pin.pinocchio_model import PinocchioRAPM


@pytest.fixture(scope="module")
def rapm(mech):
    pmodel = PinocchioRAPM.from_mechanism(mech)
    Q = pmodel.seed_configuration(random_feasible_poses(mech, 12, seed=31))
    return pmodel.rapm, batch.batch_rows(pmodel.rapm, Q, [], tol=1e-13)[0]


def _criteria(cm, J):
    """The eigenvalue criterion of the code before issue 25 and the Cholesky bound, by numpy.

    Returns ``J_o^-1``, ``X``, the criterion, the bound's verdict and ``cond(G)^2 cond(N)^2``.
    """
    t, o, S = cm.task_v, cm.other_v, cm.actuation_matrix
    Jo_inv = np.linalg.inv(J[:, :, o])
    X = Jo_inv @ J[:, :, t]
    G = S[t] - np.swapaxes(X, 1, 2) @ S[o]
    GGt = G @ np.swapaxes(G, 1, 2)
    cond2_N = 1.0 + (X**2).sum(axis=(1, 2))
    w = np.linalg.eigvalsh(GGt)
    L_inv = np.linalg.inv(np.linalg.cholesky(GGt))
    bound = np.trace(GGt, axis1=1, axis2=2) * (L_inv**2).sum(axis=(1, 2))
    full = np.sqrt((Jo_inv**2).sum(axis=(1, 2)) * (J**2).sum(axis=(1, 2)))
    margin = (0.1 / cm.tolerances.rank_rtol) ** 2
    rank_ok = full < 0.1 / cm.tolerances.rank_rtol
    cond2 = w[:, -1] / w[:, 0] * cond2_N
    return Jo_inv, X, rank_ok & (cond2 < margin), bound * cond2_N < margin, cond2


def test_the_svd_gets_exactly_the_samples_the_eigenvalues_do_not_certify(rapm, monkeypatch):
    """The Cholesky bound certifies some samples, the eigenvalues decide the rest, soundly.

    A task column scaled per sample spreads ``cond(G G^T) (1 + |X|_F^2)`` across the margin:
    some samples certified by the bound, some only by the eigenvalues, some by neither.
    """
    cm, J = rapm
    J = J.copy()
    margin = (0.1 / cm.tolerances.rank_rtol) ** 2
    cond2 = _criteria(cm, J)[4]  # ~ s^4 for the task column scaled by s
    crossing = (margin / cond2) ** 0.25
    J[:, :, cm.task_v[0]] *= (crossing * np.logspace(-0.12, 0.08, J.shape[0]))[:, None]
    Jo_inv, X, certified, by_bound, _ = _criteria(cm, J)
    assert by_bound.any() and (certified & ~by_bound).any() and (~certified).any()
    assert not (by_bound & ~certified).any()  # the bound is never below the eigenvalues' value
    to_svd, eigenvalues = [], []
    minimum_norm, eigvalsh = batch.minimum_norm, np.linalg.eigvalsh

    def recorded(cm_, J_, B_, prefix):
        to_svd.extend(int(prefix(i).split()[1].rstrip(":")) for i in range(J_.shape[0]))
        return minimum_norm(cm_, J_, B_, prefix)

    def counted(a):
        eigenvalues.append(a.shape[0])
        return eigvalsh(a)

    monkeypatch.setattr(batch, "minimum_norm", recorded)
    monkeypatch.setattr(np.linalg, "eigvalsh", counted)
    B = np.random.default_rng(6).standard_normal((J.shape[0], cm.model.nv))
    fast = batch.task_minimum_norm(cm, J, Jo_inv, X, B)
    monkeypatch.undo()
    assert sorted(to_svd) == np.flatnonzero(~certified).tolist()
    assert eigenvalues == [int((~by_bound).sum())]  # only the samples the bound left open
    svd = batch.minimum_norm(cm, J, B, lambda n: f"sample {n}: ")
    np.testing.assert_array_equal(fast.rank, svd.rank)
    keep = certified  # the fast formulas where certified (conditioning up to the margin)
    assert_rel(fast.tau[keep], svd.tau[keep], 1e-7, "tau")


def test_a_nan_right_hand_side_gives_a_nan_residual(rapm):
    cm, J = rapm
    Jo_inv = np.linalg.inv(J[:, :, cm.other_v])
    B = np.ones((J.shape[0], cm.model.nv))
    B[3, 5] = np.nan
    sol = batch.task_minimum_norm(cm, J, Jo_inv, Jo_inv @ J[:, :, cm.task_v], B)
    assert np.isnan(sol.residual[3]) and np.isfinite(np.delete(sol.residual, 3)).all()


@pytest.mark.parametrize("name", ["5bar_linkage_iso3d", "5bar_linkage_iso6d_spherical"])
def test_peer_robots_irreducible_jo_takes_the_dense_route(name):
    """Peer 5-bars with their motors as the task: one irreducible ``J_o``, inverted densely."""
    src = load(name)
    cm = ConstrainedModel(src.model, src.constraints, src.actuated, task=src.actuated)
    Q = np.array([s[0] for s in consistent_states(cm, 5, seed=2)])
    J = np.array([cm.jacobian(q) for q in Q])
    assert blocks.triangular_blocks(np.any(J[:, :, cm.other_v] != 0, axis=0)) is None
    inv, X = batch.task_inverses_and_map(cm, J)
    dense = np.linalg.inv(J[:, :, cm.other_v])
    assert_rel(inv, dense, 1e-12, f"{name} J_o^-1")
    assert_rel(X, dense @ J[:, :, cm.task_v], 1e-12, f"{name} X")


def test_the_last_pattern_never_changes_the_numbers(rapm):
    """Solved after samples of another pattern, a block's inverse is that of its own pattern."""
    cm, J = rapm
    batch._LAST_PATTERN.clear()
    own, own_X = batch.task_inverses_and_map(cm, J)
    wider = J.copy()
    wider[0, 0, cm.other_v[-1]] = 1e-3  # a coupling the RAPM's rows do not have
    dense = np.linalg.inv(wider[:, :, cm.other_v])
    assert_rel(batch.task_inverses(cm, wider), dense, 1e-12, "another pattern")
    again, again_X = batch.task_inverses_and_map(cm, J)  # after the wider pattern
    np.testing.assert_array_equal(again, own)
    np.testing.assert_array_equal(again_X, own_X)
    # after an irreducible pattern (a dense J_o: the dense route) the blocks' own numbers too
    full = J.copy()
    full[:, :, cm.other_v] += 1e-3 * np.random.default_rng(0).standard_normal(
        (J.shape[0], J.shape[1], cm.other_v.size)
    )
    assert blocks.pattern_blocks(np.any(full[:, :, cm.other_v] != 0, axis=0)) is None
    batch.task_inverses_and_map(cm, full)
    after, after_X = batch.task_inverses_and_map(cm, J)
    np.testing.assert_array_equal(after, own)
    np.testing.assert_array_equal(after_X, own_X)


@pytest.mark.parametrize("size", [4, 6])
def test_lu_blocks_in_the_substitution(size):
    """Diagonal blocks beyond 3 x 3 (LU with partial pivoting) in a block-triangular matrix."""
    rng = np.random.default_rng(size)
    m = 2 * size
    M = rng.standard_normal((5, m, m))
    M[:, :size, size:] = 0.0  # [[D1, 0], [C, D2]]
    M[:, :size, :size] = M[:, :size, :size][:, rng.permutation(size)]  # pivoting needed
    stages = blocks.triangular_blocks(np.any(M != 0, axis=0))
    assert [s.rows.shape for s in stages] == [(1, size), (1, size)]
    solution = blocks.block_solve(M, stages, task_columns=[0, 3])
    assert_rel(solution.inv, np.linalg.inv(M), 1e-11, f"{size} x {size} blocks")
    assert_rel(solution.X, np.linalg.inv(M) @ M[:, :, [0, 3]], 1e-11, "X")
    cond = np.linalg.norm(M, axis=(1, 2)) * np.linalg.norm(solution.inv, axis=(1, 2))
    assert_rel(solution.bound, cond, 1e-12, "bound")
    np.testing.assert_array_equal(solution.magnitudes != 0, np.any(M != 0, axis=0))
    singular = M.copy()
    singular[2, size:, size] = 0.0  # a zero column of the second block
    assert not np.isfinite(blocks.block_solve(singular, stages).bound[2])


def test_right_hand_sides_and_rate_residuals_are_the_numpy_products(rapm):
    cm, J = rapm
    rng = np.random.default_rng(7)
    N, m, nv = J.shape
    rnea, J_f = rng.standard_normal((N, nv)), rng.standard_normal((2, N, 3, nv))
    F = rng.standard_normal((2, 3, N, 3))
    B = np.empty((3, N, nv))
    closed_loop_kernels.right_hand_sides(rnea, J_f, F, B)
    expected = rnea - np.einsum("inrv,icnr->cnv", J_f, F)
    assert_rel(B, expected, 1e-14, "b = M a + h - J_f^T f")
    V, A, drift = rng.standard_normal((N, nv)), rng.standard_normal((N, nv)), rng.random((N, m))
    out = np.zeros(2)
    for n in range(N):
        closed_loop_kernels.rate_residuals(J[n], V[n], A[n], drift[n], out)
    assert_rel(out[0], np.abs(np.einsum("nij,nj->ni", J, V)).max(), 1e-14, "max |J v|")
    assert_rel(out[1], np.abs(np.einsum("nij,nj->ni", J, A) + drift).max(), 1e-14, "J a")
