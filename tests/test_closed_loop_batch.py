"""The batch paths of the generic layer equal its per-sample, rank-revealing paths.

The batch reads point rows in bulk (``closed_loop.points``), stacks every rigid row in one
``getConstraintsJacobian`` and solves without SVD where the rank is certified; each shortcut
is compared with the path it replaces, on the RAPM and its 6RSS counterpart.
"""

import copy
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import assert_rel, random_feasible_poses

from rapm_pin import kinematics
from rapm_pin.closed_loop import ConstrainedModel, batch, inverse, load_closed_loop
from rapm_pin.errors import ConstraintModelError
from rapm_pin.pinocchio_model import PinocchioRAPM


@pytest.fixture(scope="module")
def pmodel(mech):
    return PinocchioRAPM.from_mechanism(mech)


def _seeds(pmodel, mech, counterpart, n=12, seed=31):
    q = random_feasible_poses(mech, n, seed=seed)
    if counterpart:
        x = kinematics.ee_motion(mech, q).x6
        return pmodel.free, pmodel.seed_configuration(x, counterpart=True)
    return pmodel.rapm, pmodel.seed_configuration(q)


@pytest.mark.parametrize("counterpart", [False, True])
def test_batch_rows_drift_and_force_jacobians_equal_the_per_row_ones(pmodel, mech, counterpart):
    cm, Q = _seeds(pmodel, mech, counterpart)
    assert cm._points is not None and cm._stacked is not None  # the bulk path is the one tested
    Q[3, cm.other_v[:2]] += 1e-3  # one seed off the constraints: projected in the batch
    bite = pmodel.bite_frame
    J, J_f, pos_res, P = batch.batch_rows(cm, Q, [bite], tol=1e-13)
    rng = np.random.default_rng(5)
    V = rng.standard_normal((Q.shape[0], cm.model.nv))  # J_dot v holds for any v
    drift = batch.batch_drift(cm, Q, V, P)
    assert pos_res.max() < 1e-13
    for n, q in enumerate(Q):
        assert np.abs(cm.residual(q)).max() < 1e-13
        assert_rel(J[n], cm.jacobian(q), 1e-13, f"rows, sample {n}")
        J_bite = pin.getFrameJacobian(cm.model, cm.data, bite, pin.LOCAL_WORLD_ALIGNED)[:3]
        assert_rel(J_f[0, n], J_bite, 1e-13, f"bite-point Jacobian, sample {n}")
        assert_rel(drift[n], cm.drift(q, V[n]), 1e-12, f"drift, sample {n}")


def test_certified_minimum_norm_equals_the_svd_and_hands_doubtful_samples_to_it(pmodel, mech):
    cm, Q = _seeds(pmodel, mech, False)
    J, _, _, _ = batch.batch_rows(cm, Q, [], tol=1e-13)
    J[4, 7] *= 1e-11  # a nearly dependent row: the SVD drops it, the certificate must refuse
    B = np.random.default_rng(6).standard_normal((Q.shape[0], cm.model.nv))
    Jo_inv = np.linalg.inv(J[:, :, cm.other_v])
    fast = batch.task_minimum_norm(cm, J, Jo_inv, Jo_inv @ J[:, :, cm.task_v], B)
    svd = inverse.minimum_norm(cm, J, B, lambda n: f"sample {n}: ")
    assert list(svd.rank) == [20] * 4 + [19] + [20] * (Q.shape[0] - 5)
    np.testing.assert_array_equal(fast.rank, svd.rank)
    np.testing.assert_array_equal(fast.internal, svd.internal)
    assert_rel(fast.tau, svd.tau, 1e-11, "tau")
    assert_rel(fast.lam, svd.lam, 1e-11, "lambda")
    assert fast.residual.max() < 1e-9


def test_singular_other_columns_name_the_sample(pmodel, mech):
    cm, Q = _seeds(pmodel, mech, False, n=4)
    J, _, _, _ = batch.batch_rows(cm, Q, [], tol=1e-13)
    J[2, 1] = J[2, 0]
    with pytest.raises(ConstraintModelError, match=r"^sample 2: task joints .*singular"):
        batch.task_inverses(cm, J)


@pytest.mark.parametrize("counterpart", [False, True])
def test_svd_free_completion_and_forward_dynamics_equal_the_svd_path(
    pmodel, mech, traj, counterpart
):
    cm = pmodel.free if counterpart else pmodel.rapm
    svd_cm = PinocchioRAPM(mech, pmodel.model)
    svd_cm = svd_cm.free if counterpart else svd_cm.rapm
    svd_cm._task_inverse = lambda J: None  # force the rank-revealing path
    tau = np.random.default_rng(7).standard_normal(6)
    for n in (300, 2500):
        if counterpart:
            m = kinematics.ee_motion(
                mech, traj.q[n : n + 1], traj.qd[n : n + 1], traj.qdd[n : n + 1]
            )
            x, xd, xdd = m.x6, m.x6_d[0], m.x6_dd[0]
        else:
            x, xd, xdd = traj.q[n : n + 1], traj.qd[n], traj.qdd[n]
        seed = pmodel.seed_configuration(x, counterpart=counterpart)[0]
        st, ref = cm.complete_state(seed, xd, xdd), svd_cm.complete_state(seed, xd, xdd)
        for name in ("q", "v", "a"):
            assert_rel(getattr(st, name), getattr(ref, name), 1e-12, f"completed {name}")
        f = [(pmodel.bite_frame, traj.bite_force[n])]
        a, lam = cm.forward_dynamics(st.q, st.v, tau, f)  # reuses the completed rows
        a_ref, lam_ref = svd_cm.forward_dynamics(st.q, st.v, tau, f)
        assert_rel(a, a_ref, 1e-10, "accelerations")
        assert_rel(lam, lam_ref, 1e-10, "constraint forces")
        cm._last_rows = None  # and from scratch
        a2, lam2 = cm.forward_dynamics(st.q, st.v, tau, f)
        assert_rel(a2, a, 1e-13, "accelerations (rows recomputed)")
        assert_rel(lam2, lam, 1e-13, "constraint forces (rows recomputed)")


def test_batch_on_a_local_frame_peer_model_equals_the_per_sample_path():
    """The 3-D 5-bar (a LOCAL contact: no bulk point path) with its motors as the task."""
    peer = Path(__file__).parent / "data" / "peer_models" / "example_parallel_robots"
    src = load_closed_loop(peer / "5bar_linkage_iso3d")
    base = pin.Model(src.model)
    cm = ConstrainedModel(base, src.constraints, src.actuated, task=src.actuated)
    assert cm._points is None and cm.other_v.size == cm.n_rows
    rng = np.random.default_rng(8)
    q0 = src.project_configuration(src.q_reference)
    Q = np.array([pin.integrate(base, q0, 0.05 * rng.standard_normal(base.nv)) for _ in range(6)])
    V_t, A_t = rng.standard_normal((6, 2)), rng.standard_normal((6, 2))
    tau, lam, Qc, V, A, res = cm.batch_inverse_dynamics(Q, V_t, A_t, tol=1e-12)
    assert res["position"] < 1e-12 and res["dynamics"] < 1e-9
    for n in range(6):
        st = cm.complete_state(Q[n], V_t[n], A_t[n])
        ref = cm.inverse_dynamics(st.q, st.v, st.a)
        assert_rel(V[n], st.v, 1e-10, "velocity")
        assert_rel(A[n], st.a, 1e-10, "acceleration")
        assert_rel(tau[n], ref.tau, 1e-10, "torques")
        assert_rel(lam[n], ref.lam, 1e-10, "constraint forces")


def test_stacked_force_sets_equal_one_batch_per_set(pmodel, mech):
    """Stacked force sets equal one batch per set (issue 25).

    One completion and a stacked right-hand side per force set (``solve_samples``) give what a
    full batch per set gives; the force points' Jacobians give their velocities.
    """
    cm, Q = _seeds(pmodel, mech, True, n=6)
    rng = np.random.default_rng(25)
    V_t, A_t = rng.standard_normal((6, 6)) * 0.05, rng.standard_normal((6, 6))
    frames = [pmodel.bite_frame, *pmodel.condyle_frames]
    sets = [[rng.standard_normal((6, 3)) * 10 for _ in frames] for _ in range(3)]
    state = batch.complete_samples(cm, Q, V_t, A_t, frames)
    tau, lam, res = batch.solve_samples(cm, state, sets)
    assert tau.shape == (3, 6, 6) and lam.shape == (3, 6, cm.n_rows)
    for b, forces in enumerate(sets):
        one = cm.batch_inverse_dynamics(Q, V_t, A_t, list(zip(frames, forces)))
        assert_rel(tau[b], one[0], 1e-14, f"torques of set {b}")
        assert_rel(lam[b], one[1], 1e-14, f"constraint forces of set {b}")
        assert_rel(state.V, one[3], 1e-14, "velocities")
        assert res["dynamics"] >= one[5]["dynamics"]
    data = cm.model.createData()
    for n in range(6):
        pin.forwardKinematics(cm.model, data, state.Q[n], state.V[n])
        for i, frame in enumerate(frames):
            v = pin.getFrameVelocity(cm.model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
            assert_rel(state.J_f[i, n] @ state.V[n], v, 1e-12, "frame velocity")


def test_world_loops_take_the_bulk_rows_of_their_local_world_aligned_twins(pmodel, mech):
    """A ``WORLD`` 3-D contact's rows are its point velocity in world axes: ``J_p1 - J_p2``."""
    from rapm_pin.pinocchio_model import EXACT_RANK_RTOL, RAPM_TASK, loop_constraints

    model = pmodel.model
    loops = loop_constraints(mech, model, pin.WORLD)
    cranks = [f"{c.name}_crank" for c in mech.chains]
    world = ConstrainedModel(
        model, loops, cranks, list(RAPM_TASK), pmodel.rapm.planes, rank_rtol=EXACT_RANK_RTOL
    )
    assert world._stacked is None and world._points is not None
    _, Q = _seeds(pmodel, mech, False)
    Q[3, world.other_v[:2]] += 1e-3  # projected in the batch
    J, _, pos_res, P = batch.batch_rows(world, Q, [], tol=1e-13)
    assert pos_res.max() < 1e-13
    V = np.random.default_rng(6).standard_normal((Q.shape[0], world.model.nv))
    drift = batch.batch_drift(world, Q, V, P)
    for n, q in enumerate(Q):
        assert_rel(J[n], world.jacobian(q), 1e-13, f"rows, sample {n}")
        assert_rel(drift[n], world.drift(q, V[n]), 1e-12, f"drift, sample {n}")


def test_batch_rnea_follows_an_edit_of_the_model_after_its_first_call(mech):
    """The kept ``pin.ModelPool`` is rebuilt when the model changes (loaders edit armature)."""
    cm = PinocchioRAPM.from_mechanism(mech).rapm
    rng = np.random.default_rng(12)
    Q = PinocchioRAPM.from_mechanism(mech).seed_configuration(random_feasible_poses(mech, 4))
    V, A = rng.standard_normal((2, 4, cm.model.nv))

    def per_sample():
        data = cm.model.createData()
        return np.array([pin.rnea(cm.model, data, q, v, a) for q, v, a in zip(Q, V, A)])

    assert_rel(batch.batch_rnea(cm, Q, V, A), per_sample(), 1e-14, "as built")
    cm.model.armature = np.full(cm.model.nv, 0.25)
    edited = batch.batch_rnea(cm, Q, V, A)
    assert_rel(edited, per_sample(), 1e-14, "after the armature edit")
    assert np.abs(edited - (per_sample() - 0.25 * A)).max() > 0.1  # the edit does change it


@pytest.mark.parametrize(
    "index", [[], [3], [2, 3, 4], [0, 1, 3, 4], [2, *range(5, 24)], [0, 2, 4, 6, 8], [5, 4]]
)
def test_pick_by_slices_is_take(index):
    """``batch._pick``: views and joined slices where indices run on, the same as ``np.take``."""
    a = np.random.default_rng(4).standard_normal((3, 5, 24))
    index = np.array(index, dtype=int)
    for axis in (1, 2):
        index_axis = index[index < a.shape[axis]]
        np.testing.assert_array_equal(
            batch._pick(a, index_axis, axis), np.take(a, index_axis, axis=axis)
        )


def test_placements_read_in_place_are_pinocchios_and_equal_the_joint_by_joint_reads(
    mech, monkeypatch
):
    """``FramePoints.placement_block``: one view over ``data.oMi``, the same as ``.homogeneous``.

    The batch with the view refused (``_placement_view`` -> ``None``: reads joint by joint)
    gives the same rows, bit for bit.
    """
    from rapm_pin.closed_loop import points as points_module

    pmodel = PinocchioRAPM.from_mechanism(mech)
    cm, Q = _seeds(pmodel, mech, False, n=5, seed=33)
    frames = cm._points.frames
    assert frames.placement_block(cm.data) is not None  # the in-place reads are the tested ones
    O = frames.empty_placements(1)[0]
    for q in Q:
        pin.forwardKinematics(cm.model, cm.data, q)
        frames.read_placements(cm.data, O)
        for k in range(frames.n_placements):
            H = cm.data.oMi[frames.first_joint + k].homogeneous
            assert np.array_equal(O[k, :9].reshape(3, 3).T, H[:3, :3])
            assert np.array_equal(O[k, 9:], H[:3, 3])
    frames_copy, data_copy = copy.deepcopy((frames, cm.data))  # the copy reads its own data
    pin.forwardKinematics(cm.model, data_copy, Q[0])
    frames_copy.read_placements(data_copy, O)
    assert np.array_equal(O[-1, 9:], data_copy.oMi[frames.first_joint + len(O) - 1].translation)
    assert not np.array_equal(O[-1, 9:], cm.data.oMi[frames.first_joint + len(O) - 1].translation)
    oMi = cm.data.oMi.tolist()
    assert points_module._placement_view([oMi[1], oMi[2], oMi[4]]) is None  # not one stride
    assert points_module._placement_view([oMi[1], pin.SE3(oMi[2])]) is None  # a copy
    fast = batch.batch_rows(cm, Q.copy(), [pmodel.bite_frame], tol=1e-13)
    slow_model = PinocchioRAPM.from_mechanism(mech).rapm
    monkeypatch.setattr(points_module, "_placement_view", lambda placed: None)
    slow = batch.batch_rows(slow_model, Q.copy(), [pmodel.bite_frame], tol=1e-13)
    assert slow_model._points.frames.placement_block(slow_model.data) is None
    for a, b in zip(fast[:3], slow[:3]):
        assert np.array_equal(a, b)
