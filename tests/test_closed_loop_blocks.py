"""The block-triangular ``J_o^-1`` and the 6RSS state from the RAPM's completion (issue 25).

Both are shortcuts of the Pinocchio layer's batch: each is compared with the path it replaces
(a dense inverse; the 6RSS model's own completion with its own Pinocchio pass).
"""

from pathlib import Path

import numpy as np
import pytest
from conftest import FRICTION, assert_rel, random_feasible_poses

import rapm_pin as rp
from rapm_pin import pinocchio_model
from rapm_pin.closed_loop import batch
from rapm_pin.closed_loop.blocks import block_inverse, small_inverse, triangular_blocks
from rapm_pin.errors import ConstraintModelError
from rapm_pin.pinocchio_model import PinocchioRAPM


@pytest.fixture(scope="module")
def pmodel(mech):
    return PinocchioRAPM.from_mechanism(mech)


@pytest.fixture(scope="module")
def rapm_rows(pmodel, mech):
    cm = pmodel.rapm
    Q = pmodel.seed_configuration(random_feasible_poses(mech, 16, seed=41))
    return cm, Q, batch.batch_rows(cm, Q, [], tol=1e-13)[0]


def test_rapm_jo_is_the_planes_block_then_one_block_per_chain(rapm_rows):
    cm, _, J = rapm_rows
    Jo = J[:, :, cm.other_v]
    stages = triangular_blocks(np.any(Jo != 0, axis=0))
    # the two HKP planes resolve PZ and RZ alone; each chain's 3 loop rows its own 3 joints
    assert [s.rows.shape for s in stages] == [(1, 2), (6, 3)]
    assert sorted(stages[0].rows.ravel()) == [18, 19]
    assert sorted(stages[1].earlier_rows) == [18, 19]
    assert_rel(block_inverse(Jo, stages), np.linalg.inv(Jo), 1e-13, "J_o^-1 by blocks")


def test_block_inverse_of_a_random_block_triangular_matrix():
    rng = np.random.default_rng(3)
    sizes = [2, 3, 1, 4, 3]
    m = sum(sizes)
    starts = np.cumsum([0] + sizes)
    pattern = np.zeros((m, m), bool)
    for k, (a, b) in enumerate(zip(starts[:-1], starts[1:])):
        pattern[a:b, a:b] = True
        for l in range(k):  # some couplings to earlier blocks
            if (k + l) % 2:
                pattern[a:b, starts[l] : starts[l + 1]] = True
    rows, cols = rng.permutation(m), rng.permutation(m)  # hide the structure
    pattern = pattern[rows][:, cols]
    M = rng.standard_normal((7, m, m)) * pattern + 3 * np.eye(m)[rows][:, cols]
    stages = triangular_blocks(np.any(M != 0, axis=0))
    assert stages is not None and sum(s.rows.size for s in stages) == m
    assert_rel(block_inverse(M, stages), np.linalg.inv(M), 1e-12, "random block triangular")


def test_irreducible_or_structurally_singular_patterns_take_the_dense_path():
    assert triangular_blocks(np.ones((4, 4), bool)) is None
    singular = np.eye(3, dtype=bool)
    singular[:, 2] = False
    singular[2, 0] = True
    assert triangular_blocks(singular) is None


@pytest.mark.parametrize("size", [1, 2, 3, 5])
def test_small_inverse_is_the_inverse(size):
    D = np.random.default_rng(size).standard_normal((4, 6, size, size)) + 2 * np.eye(size)
    assert_rel(small_inverse(D), np.linalg.inv(D), 1e-12, f"{size} x {size}")


def test_a_singular_chain_block_names_the_sample(rapm_rows):
    cm, _, J = rapm_rows
    J = J.copy()
    o = cm.other_v
    J[5, 0:3, o[2]] = J[5, 0:3, o[3]]  # chain 1's block: two equal columns, det exactly 0
    with pytest.raises(ConstraintModelError, match=r"^sample 5: task joints .*singular"):
        batch.task_inverses(cm, J)


def test_6rss_state_from_the_rapm_completion_is_its_own_completion(pmodel, mech, traj):
    """``_condyle_state_of`` (no Pinocchio pass) equals the 6RSS model's own completion."""
    seeds = pmodel.seed_configuration(traj.q[1000:1040])
    xd, xdd, f = traj.qd[1000:1040], traj.qdd[1000:1040], traj.bite_force[1000:1040]
    state, *_ = pmodel._completed(pmodel.rapm, seeds, xd, xdd, f, True)
    derived = pmodel._condyle_state_of(state)
    own = pmodel.condyle_state(state.Q, state.V, state.A)
    for name in ("Q", "V", "A", "J", "J_f", "Jo_inv", "X", "drift", "rnea"):
        assert_rel(getattr(derived, name), getattr(own, name), 1e-12, name)


def test_null_space_sensitivities_equal_the_6rss_batch_with_unit_condyle_forces(pmodel, traj):
    """The distributions' ``d lambda / dz`` from the RAPM's own rows equals the 6RSS route.

    The 6RSS model with the RAPM's normal forces plus a unit one at each condyle in turn gives
    the torques and loop forces per unit HKP force (``condyle_force_batches``); the null-space
    basis mapped through them must give the HKP and loop forces per unit ``z`` that
    ``inverse_dynamics`` takes from ``-J_o^-T (S^T N2)_o``.
    """
    from rapm_pin import kinematics
    from rapm_pin.distribution import null_space_basis

    sl = slice(1000, 1040)
    x, xd, xdd, f = traj.q[sl], traj.qd[sl], traj.qdd[sl], traj.bite_force[sl]
    cm = pmodel.rapm
    state, tau, lam, _ = pmodel._completed(cm, pmodel.seed_configuration(x), xd, xdd, f, True)
    motion = kinematics.ee_motion(pmodel.mech, x, xd, xdd)
    N2 = null_space_basis(kinematics.chain_kinematics(pmodel.mech, motion).J_theta1)
    S, r = x.shape[0], cm.n_rigid_rows
    hkp, loops = lam[:, r:], -lam[:, :r].reshape(S, 6, 3)
    n = pmodel._condyle_normals(motion.x6, motion.R)
    at_hkp = [hkp[:, k, None] * n[:, k] for k in range(2)]
    unit = [(at_hkp[0] + n[:, 0], at_hkp[1]), (at_hkp[0], at_hkp[1] + n[:, 1])]
    tau2, loop2, _ = pmodel.condyle_force_batches(
        state.Q, state.V, state.A, f, unit, pmodel._condyle_state_of(state)
    )
    G = np.stack([tau2[0] - tau, tau2[1] - tau], axis=2)  # (S, 6, 2) torques per unit N
    Lam_6rss = np.linalg.solve(np.swapaxes(G, 1, 2) @ G, np.swapaxes(G, 1, 2) @ N2)
    dloops_6rss = np.stack([loop2[0] - loops, loop2[1] - loops], axis=-1) @ Lam_6rss[:, None]
    d_lam = -np.swapaxes(state.Jo_inv, 1, 2) @ (cm.actuation_matrix @ N2)[:, cm.other_v]
    assert_rel(d_lam[:, r:], Lam_6rss, 1e-10, "HKP forces per unit z")
    assert_rel(-d_lam[:, :r].reshape(S, 6, 3, 2), dloops_6rss, 1e-10, "loop forces per unit z")
    # and the torques along N2 keep the task equations: no task force
    assert np.abs(np.einsum("nij,njk->nik", G, Lam_6rss) - N2).max() < 1e-10


def test_bulk_joint_rates_are_pinocchios_jacobian_time_variation(pmodel, mech):
    """``FramePoints.joint_motions``: ``dJ_j v`` by ``o_v_i x J_i`` in bulk equals Pinocchio's."""
    import pinocchio as pin

    cm = pmodel.rapm
    Q = pmodel.seed_configuration(random_feasible_poses(mech, 6, seed=43))
    V = np.random.default_rng(8).standard_normal((Q.shape[0], cm.model.nv))
    points = cm._points.frames
    J, dJ = np.empty((6, 6, cm.model.nv)), np.empty((6, 6, cm.model.nv))
    data = cm.model.createData()
    for n in range(6):
        pin.computeJointJacobiansTimeVariation(cm.model, data, Q[n], V[n])
        J[n], dJ[n] = data.J, data.dJ
    twist, acc = points.joint_motions(J, V)
    masked = V[:, :, None] * points.support.T
    assert_rel(twist, np.swapaxes(J @ masked, 1, 2), 1e-14, "twists")
    assert_rel(acc, np.swapaxes(dJ @ masked, 1, 2), 1e-13, "dJ v")


def test_bulk_point_jacobians_are_pinocchios_frame_jacobians(pmodel, mech):
    import pinocchio as pin

    cm = pmodel.rapm
    Q = pmodel.seed_configuration(random_feasible_poses(mech, 3, seed=44))
    frames = [pmodel.bite_frame, *pmodel.condyle_frames]
    J, J_f, _, _ = batch.batch_rows(cm, Q, frames, tol=1e-13)
    for n, q in enumerate(Q):
        pin.computeJointJacobians(cm.model, cm.data, q)
        pin.updateFramePlacements(cm.model, cm.data)
        for k, frame in enumerate(frames):
            own = pin.getFrameJacobian(cm.model, cm.data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
            assert_rel(J_f[k, n], own, 1e-14, f"frame {frame}, sample {n}")


BEFORE = Path(__file__).parent / "data" / "pinocchio_layer_before_issue25.npz"
CURVED = Path(__file__).parents[1] / "examples" / "data" / "rapm_curved_eminence.toml"


@pytest.mark.parametrize("surface", ["plane", "curved"])
@pytest.mark.parametrize("with_friction", [False, True])
@pytest.mark.parametrize("distribution", ["min-norm", "compressive-hkp"])
@pytest.mark.parametrize("block", [None, 30])
def test_the_numbers_of_the_code_before_the_rework(
    surface, with_friction, distribution, block, monkeypatch
):
    """The shortcuts change rounding only: 1e-12 against the dense, per-sample code's outputs.

    ``block``: the chunk solved in blocks of that many samples (``BLOCK_SAMPLES``).
    """
    if block is not None:
        monkeypatch.setattr(pinocchio_model, "BLOCK_SAMPLES", block)
    before = np.load(BEFORE)
    if surface == "plane":
        mech, traj = rp.load_mechanism(), rp.reference_trajectory().slice(1000, 1100)
    else:
        mech = rp.load_mechanism(CURVED)
        traj = rp.reference_trajectory(duration=1.0).slice(500, 600)
    mech = mech.with_friction(**FRICTION) if with_friction else mech
    sol = rp.inverse_dynamics(mech, traj, "pinocchio", distribution=distribution)
    name = f"{surface}/{'fric' if with_friction else 'nofric'}/{distribution}"
    for key in ("tau", "hkp_force", "loop_forces"):
        assert_rel(getattr(sol, key), before[f"{name}/{key}"], 1e-12, f"{name} {key}")


def test_blocks_name_samples_of_the_whole_chunk(monkeypatch):
    """Solved in blocks, errors and residuals are those of the whole chunk."""
    mech = rp.load_mechanism()
    traj = rp.reference_trajectory().slice(1000, 1100)
    x, xd, xdd, f = traj.q, traj.qd, traj.qdd, traj.bite_force
    solver = pinocchio_model.prepare(mech)
    whole = solver(x, xd, xdd, f)
    monkeypatch.setattr(pinocchio_model, "BLOCK_SAMPLES", 30)
    blocks = solver(x, xd, xdd, f)
    assert blocks.tau.shape == whole.tau.shape and blocks.residuals.keys() == whole.residuals.keys()
    assert_rel(blocks.tau, whole.tau, 1e-12, "tau by blocks")
    far = x.copy()
    far[70, 0] = 1.0  # 1 m: outside the workspace, in the third block
    with pytest.raises(rp.WorkspaceError, match=r"^sample 70\b") as caught:
        solver(far, xd, xdd, f)
    assert caught.value.sample == 70


def test_bulk_quadric_rows_are_the_rows_per_sample():
    """The curved HKPs' rows (``SurfaceRows``) in bulk are the per-sample methods' rows.

    The residual, ``J_c`` and the drift, from Pinocchio's ``dJ`` and from ``J`` alone.
    """
    mech = rp.load_mechanism(CURVED)
    pm = PinocchioRAPM.from_mechanism(mech)
    cm = pm.rapm
    assert cm._points is not None and cm._points.quadric_rows.tolist() == [0, 1]
    Q = pm.seed_configuration(random_feasible_poses(mech, 8, seed=45))
    Q[3] += 1e-3  # off the manifold: a residual to compare (and a projection in the batch)
    R = cm._points.residuals(cm._points.frames.positions(_placements(cm, Q)))
    V = np.random.default_rng(9).standard_normal((Q.shape[0], cm.model.nv))
    J, _, _, states = batch.batch_rows(cm, Q, [], tol=1e-13)  # Q projected in place
    drift_dJ, drift_J = cm._drifts(Q, V), cm._drifts(Q, V, J=states.J, P=states.P)
    for n, q in enumerate(Q):
        assert_rel(J[n], cm._jacobian(q), 1e-13, f"J_c, sample {n}")
        own = cm._drift(q, V[n])
        assert_rel(drift_dJ[n], own, 1e-12, f"drift (dJ), sample {n}")
        assert_rel(drift_J[n], own, 1e-12, f"drift (J), sample {n}")
    Q0 = pm.seed_configuration(random_feasible_poses(mech, 8, seed=45))
    Q0[3] += 1e-3
    own = np.array([cm._residual(q) for q in Q0])
    assert np.abs(own[3]).max() > 1e-5  # the off sample's residual is not rounding
    assert np.abs(R - own).max() < 1e-14, "residuals (m)"


def _placements(cm, Q):
    import pinocchio as pin

    points = cm._points.frames
    H = points.empty_placements(Q.shape[0])
    for n, q in enumerate(Q):
        pin.forwardKinematics(cm.model, cm.data, q)
        points.read_placements(cm.data, H[n])
    return H


def test_weighted_point_jacobians_are_pinocchios_frame_jacobians_weighted(pmodel, mech):
    """``FramePoints.weighted_jacobians``: ``w . J_p`` in one product equals Pinocchio's."""
    import pinocchio as pin

    cm = pmodel.rapm
    Q = pmodel.seed_configuration(random_feasible_poses(mech, 4, seed=45))
    frames = [*cm._points.frames.frame_ids, pmodel.bite_frame]
    points = batch.FramePoints(cm.model, frames)
    J_world, H = np.empty((4, 6, cm.model.nv)), points.empty_placements(4)
    for n, q in enumerate(Q):
        pin.computeJointJacobians(cm.model, cm.data, q)
        J_world[n] = cm.data.J
        points.read_placements(cm.data, H[n])
    P = points.positions(H)
    rng = np.random.default_rng(9)
    which = rng.integers(0, len(frames), 11)
    for weights in (rng.standard_normal((11, 3)), rng.standard_normal((4, 11, 3))):
        rows = points.weighted_jacobians(J_world, P, which, weights)
        for n, q in enumerate(Q):
            pin.computeJointJacobians(cm.model, cm.data, q)
            pin.updateFramePlacements(cm.model, cm.data)
            for r, f in enumerate(which):
                own = pin.getFrameJacobian(cm.model, cm.data, frames[f], pin.LOCAL_WORLD_ALIGNED)
                w = weights[r] if weights.ndim == 2 else weights[n, r]
                assert_rel(rows[n, r], w @ own[:3], 1e-13, f"row {r}, sample {n}")


def test_pattern_blocks_are_the_triangular_blocks_analysed_once(rapm_rows):
    from rapm_pin.closed_loop.blocks import pattern_blocks

    cm, _, J = rapm_rows
    pattern = np.any(J[:, :, cm.other_v] != 0, axis=0)
    first, again = pattern_blocks(pattern), pattern_blocks(pattern.copy())
    assert first is again  # one analysis per distinct pattern
    for cached, fresh in zip(first, triangular_blocks(pattern), strict=True):
        for a, b in zip(cached, fresh, strict=True):
            np.testing.assert_array_equal(a, b)
            assert not a.flags.writeable
    assert pattern_blocks(np.ones((4, 4), bool)) is None


def test_block_inverse_reads_jo_in_place_from_the_rows(rapm_rows):
    """``block_inverse(J, stages, other_v)``: ``J_o`` read from the rows equals the gathered one."""
    cm, _, J = rapm_rows
    Jo = J[:, :, cm.other_v]
    stages = triangular_blocks(np.any(Jo != 0, axis=0))
    in_place = block_inverse(J, stages, cm.other_v)
    np.testing.assert_array_equal(in_place, block_inverse(Jo, stages))
    assert_rel(in_place, np.linalg.inv(Jo), 1e-13, "J_o^-1 from the rows")
