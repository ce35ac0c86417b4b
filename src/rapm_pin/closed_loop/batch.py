"""Completion and inverse dynamics of many task samples: Pinocchio per sample, algebra batched.

For a task selection whose other joints resolve the constraint rows one to one (square,
invertible ``J_o``, e.g. the RAPM), with ``X = J_o^-1 J_t`` (``dv_o / dv_t``):

    v_o = -X v_t,        a_o = -X a_t - J_o^-1 drift,        b = M a + h - J_f^T f,

and the torques in the task basis ``N = [I; -X]`` with ``G = (S N)^T (k, na)``:

    tau = G^T (G G^T)^-1 N^T b,        lambda = J_o^-T (b - S^T tau)_o,

the same minimum-norm solution as the SVD of :mod:`.inverse` (``P S^T tau = P b`` holds iff
``N^T S^T tau = N^T b``; ``lambda`` is unique when ``J_c`` has full row rank). A sample takes
these formulas when both ranks are certain with a margin of 10 over ``rank_rtol``: ``J_c`` has
full row rank (:func:`.rank.certainly_full_row_rank`) and the singular values of ``P S^T = N
(N^T N)^-1 G``, whose condition number is at most ``cond(G) cond(N)``, are all kept
(``cond(G)^2 = cond(G G^T) <= tr(G G^T) |L^-1|_F^2`` from its Cholesky factor ``L``; where that
bound, at most ``k^2`` times too large, does not suffice, by the eigenvalues of ``G G^T``).
Per sample, in one compiled pass (:mod:`rapm_pin.kernels.closed_loop`). The other samples go
through the SVDs of :func:`.inverse.minimum_norm`.

For point rows (3-D contacts in ``LOCAL_WORLD_ALIGNED``, planes and quadric surfaces, e.g. the
RAPM with flat or curved HKPs) Pinocchio runs once per sample: ``computeJointJacobians`` at
``q``, whose ``data.J`` and parent-joint
placements give, in bulk (:mod:`.points`), the rows (``J_p1 - J_p2``, ``n . J_p``), the force
points' Jacobians and the drift (``dJ v`` by Pinocchio's own ``o_v x J_i``); then ``rnea`` at
``(q, v, a)`` for all samples in one ``pin.rneaInParallel`` call. Other rows are read row by
row. ``J_o^-1`` follows its block-triangular structure (:mod:`.blocks`); a model whose rows are
some of another's (the RAPM's 6RSS) takes its completion from the other's
(:func:`sub_samples`), and several sets of point forces share one completion
(:func:`solve_samples`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import ClosureError, ConstraintModelError
from ..kernels import closed_loop as closed_loop_kernels
from .arguments import configurations, numbers, point_forces, positive
from .blocks import block_solve, pattern_blocks
from .constraints import jacobian_rows
from .inverse import minimum_norm
from .points import FramePoints
from .projection import project_configuration
from .rank import frobenius2, single_blas_thread
from .results import InverseDynamicsSamples

if TYPE_CHECKING:  # the model binds batch_inverse_dynamics as its method
    from .model import ConstrainedModel

#: threads of ``pin.rneaInParallel`` in the batch (1: on a shared 2-core machine a second
#: thread was slower than none; the batched call still saves the Python loop)
RNEA_THREADS = 1


def batch_inverse_dynamics(
    cm: ConstrainedModel,
    Q_seed: np.ndarray,
    V_task: np.ndarray,
    A_task: np.ndarray,
    forces: Sequence[tuple[int, ArrayLike]] = (),
    *,
    tol: float = 1e-13,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """State completion and minimum-norm inverse dynamics of ``N`` samples (module equations).

    Args:
        cm: the constrained model (``self`` of :meth:`.ConstrainedModel.batch_inverse_dynamics`),
            with a task selection leaving one other joint rate per constraint row.
        Q_seed: ``(N, nq)`` configurations near the constraints; those whose residual exceeds
            ``tol`` are projected with the task joints fixed.
        V_task: ``(N, k)`` task velocities.
        A_task: ``(N, k)`` task accelerations.
        forces: ``[(frame_id, F (N, 3))]`` external point forces in world axes (N).
        tol: position tolerance (max abs, m and rad).

    Returns:
        ``tau (N, na)``, ``lambda (N, n_rows)``, the completed ``Q (N, nq)``, ``V (N, nv)``,
        ``A (N, nv)`` and the residuals ``{"position", "velocity", "acceleration",
        "dynamics"}`` (max abs over the samples; a seed that could not be closed shows in
        ``position``).

    Raises:
        ConstraintModelError: no task selection, ``J_o`` not square, or singular at a sample
            (``"sample n: "``).
        InfeasibleMotionError: a sample beyond the actuators (``"sample n: "``).
        ArgumentError: an argument of the wrong kind or shape (a ragged batch, sample counts
            that differ), or not finite (named).

    """
    where = "batch_inverse_dynamics"
    Q_seed = configurations(where, "Q_seed", cm.model, Q_seed, True)
    forces = point_forces(where, cm, forces, Q_seed.shape[0])
    state = complete_samples(cm, Q_seed, V_task, A_task, [frame_id for frame_id, _ in forces], tol)
    tau, lam, residuals = solve_samples(cm, state, [[F for _, F in forces]])
    return tau[0], lam[0], state.Q, state.V, state.A, residuals


class CompletedSamples(NamedTuple):
    """The completed states of ``N`` samples and what their inverse dynamics is solved with.

    Attributes:
        Q: ``(N, nq)`` configurations on the constraints.
        V: ``(N, nv)`` velocities.
        A: ``(N, nv)`` accelerations.
        J: ``(N, m, nv)`` constraint rows.
        J_f: ``(n_forces, N, 3, nv)`` linear Jacobians of the force points (world axes).
        Jo_inv: ``(N, m, m)`` inverse of the other joints' columns.
        X: ``(N, m, k)`` ``J_o^-1 J_t``.
        drift: ``(N, m)`` ``J_c_dot v``.
        rnea: ``(N, nv)`` ``M a + h`` (no external forces).
        position: ``(N,)`` position residuals.
    """

    Q: np.ndarray
    V: np.ndarray
    A: np.ndarray
    J: np.ndarray
    J_f: np.ndarray
    Jo_inv: np.ndarray
    X: np.ndarray
    drift: np.ndarray
    rnea: np.ndarray
    position: np.ndarray


def complete_samples(
    cm: ConstrainedModel,
    Q_seed: np.ndarray,
    V_task: np.ndarray,
    A_task: np.ndarray,
    force_frames: Sequence[int],
    tol: float = 1e-13,
) -> CompletedSamples:
    """The state completion of :func:`batch_inverse_dynamics`, for any number of force sets.

    Args:
        cm: the constrained model, with a task selection leaving one other joint rate per
            constraint row.
        Q_seed: ``(N, nq)`` configurations near the constraints (projected beyond ``tol``).
        V_task: ``(N, k)`` task velocities.
        A_task: ``(N, k)`` task accelerations.
        force_frames: frame ids of the points where external forces act.
        tol: position tolerance (max abs, m and rad).

    Returns:
        The :class:`CompletedSamples` (the force points' Jacobians give their velocities too,
        ``J_f V``).

    Raises:
        ConstraintModelError: no task selection, ``J_o`` not square, or singular at a sample.
    """
    if cm.task_v is None or cm.other_v.size != cm.n_rows:
        raise ConstraintModelError(
            "batch_inverse_dynamics needs a task selection leaving one other joint rate per "
            f"constraint row ({cm.n_rows} rows)"
        )
    where = "batch_inverse_dynamics"
    Q = configurations(where, "Q_seed", cm.model, Q_seed, True).copy()
    k = cm.task_v.size
    V_task = numbers(where, "V_task", V_task, (Q.shape[0], k))
    A_task = numbers(where, "A_task", A_task, (Q.shape[0], k))
    tol = positive(where, "tol", tol)
    N, nv = Q.shape[0], cm.model.nv
    t, o = cm.task_v, cm.other_v
    with single_blas_thread():  # the (6 N, nv) products of the drift: one thread (rank.py)
        J, J_f, pos_res, P = batch_rows(cm, Q, force_frames, tol)
        Jo_inv, X = task_inverses_and_map(cm, J)  # X: dv_o / dv_t
        V = np.empty((N, nv))
        V[:, t] = V_task
        V[:, o] = -(X @ V_task[..., None])[..., 0]
        drift = batch_drift(cm, Q, V, P)
        A = np.empty((N, nv))
        A[:, t] = A_task
        A[:, o] = -(X @ A_task[..., None])[..., 0] - (Jo_inv @ drift[..., None])[..., 0]
    rnea = batch_rnea(cm, Q, V, A)
    return CompletedSamples(Q, V, A, J, J_f, Jo_inv, X, drift, rnea, pos_res)


def sub_samples(
    cm: ConstrainedModel,
    state: CompletedSamples,
    rows: np.ndarray,
    J_f: np.ndarray,
    parent: ConstrainedModel | None = None,
) -> CompletedSamples:
    """The completed samples of a model whose rows are some rows of ``state``'s model.

    The same tree and states (a state on all the rows is on some of them): the rows, drifts
    and ``rnea`` are taken from ``state``, only ``J_o^-1`` and ``X`` of ``cm``'s task selection
    are new; no Pinocchio pass (e.g. the 6RSS loops of the RAPM's completion).

    Args:
        cm: the constrained model, on ``state``'s tree, with a task selection leaving one
            other joint rate per constraint row.
        state: :func:`complete_samples` of the larger model.
        rows: ``(cm.n_rows,)`` the indices of ``cm``'s rows among ``state``'s rows.
        J_f: ``(n_forces, N, 3, nv)`` linear Jacobians of ``cm``'s force points at ``state.Q``.
        parent: ``state``'s model. When its other rows are zero in ``cm``'s other columns at
            every sample, its ``J_o`` is block triangular with ``cm``'s ``J_o`` as a diagonal
            block, whose inverse is then a block of ``state.Jo_inv`` (not inverted again).

    Returns:
        The :class:`CompletedSamples` of ``cm`` (``position``: the larger model's residuals).

    Raises:
        ConstraintModelError: no task selection, ``J_o`` not square, or singular at a sample.
    """
    if cm.task_v is None or cm.other_v.size != cm.n_rows or len(rows) != cm.n_rows:
        raise ConstraintModelError(
            "sub_samples needs a task selection leaving one other joint rate per constraint "
            f"row ({cm.n_rows} rows, {len(rows)} given)"
        )
    rows = np.asarray(rows)
    J = _pick(state.J, rows, 1)
    Jo_inv = None
    if parent is not None and parent.other_v is not None and state.Jo_inv is not None:
        index = _sub_index(cm, parent, rows, state.J.shape[1])
        if index is not None:
            rest, cols = index
            coupling = np.take(np.take(state.J, rest, axis=1), cm.other_v, axis=2)
            if not np.any(coupling):  # [[A, 0], [C, D]]: D^-1 is a block of the inverse
                Jo_inv = _pick(_pick(state.Jo_inv, cols, 1), rows, 2)
    if Jo_inv is None:
        Jo_inv = task_inverses(cm, J)
    X = Jo_inv @ _pick(J, cm.task_v, 2)
    drift = _pick(state.drift, rows, 1)
    return CompletedSamples(
        state.Q, state.V, state.A, J, J_f, Jo_inv, X, drift, state.rnea, state.position
    )


def _pick(a: np.ndarray, index: np.ndarray, axis: int) -> np.ndarray:
    """``np.take(a, index, axis)`` by slices where the indices run on.

    One run: a view (no copy); a few runs: their slices joined (block copies; a gather of 20
    of 24 columns took ~5x as long); else ``np.take``.
    """
    starts = np.flatnonzero(np.diff(index) != 1) + 1
    if index.size == 0 or starts.size > 3:
        return np.take(a, index, axis=axis)
    head = (slice(None),) * axis
    bounds = zip([0, *starts.tolist()], [*starts.tolist(), index.size])
    parts = [a[(*head, slice(index[i], index[j - 1] + 1))] for i, j in bounds]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=axis)


def _sub_index(
    cm: ConstrainedModel, parent: ConstrainedModel, rows: np.ndarray, m: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The parent's other rows and the rows of ``J_o^-1`` of ``cm``'s other joints (cached).

    ``None`` when ``cm``'s other joints are not among the parent's (no block to take).
    """
    key = (parent.other_v.tobytes(), rows.tobytes(), m)  # all the index depends on
    if key not in cm._sub_rows:
        cols = np.searchsorted(parent.other_v, cm.other_v)
        index = None
        if np.array_equal(parent.other_v[np.minimum(cols, parent.other_v.size - 1)], cm.other_v):
            index = np.setdiff1d(np.arange(m), rows), cols
        cm._sub_rows[key] = index
    return cm._sub_rows[key]


def solve_samples(
    cm: ConstrainedModel, state: CompletedSamples, force_sets: Sequence[Sequence[ArrayLike]]
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Minimum-norm inverse dynamics of completed samples under several sets of point forces.

    One stacked right-hand side ``b = M a + h - J_f^T f`` per set on the same states (the
    forces enter only there), solved together by :func:`task_minimum_norm`.

    Args:
        cm: the constrained model of ``state``.
        state: :func:`complete_samples` of ``N`` samples.
        force_sets: ``B`` sets, each one ``F (N, 3)`` (N, world axes) per force frame of
            ``state``.

    Returns:
        ``tau (B, N, na)``, ``lambda (B, N, n_rows)`` and the residuals ``{"position",
        "velocity", "acceleration", "dynamics"}`` (max abs over samples and sets).

    Raises:
        InfeasibleMotionError: a sample beyond the actuators (``"sample n: "``).
    """
    J, X, Jo_inv = np.ascontiguousarray(state.J, dtype=float), state.X, state.Jo_inv
    N, nv = state.rnea.shape
    sets = len(force_sets)
    n_forces = max(map(len, force_sets), default=0)
    F = np.zeros((n_forces, sets, N, 3))  # M a + h - J_f^T f, a missing force zero
    for c, forces in enumerate(force_sets):
        for i, force in enumerate(forces):
            F[i, c] = np.asarray(force, float)
    B = np.empty((sets, N, nv))
    closed_loop_kernels.right_hand_sides(
        np.ascontiguousarray(state.rnea, dtype=float),
        np.ascontiguousarray(state.J_f[:n_forces], dtype=float),
        F,
        B,
    )
    rates = np.empty(2)  # max |J v|, max |J a + drift|, in the minimum norm's pass
    states = (*(np.ascontiguousarray(a, dtype=float) for a in (state.V, state.A, state.drift)),)
    solution = _task_minimum_norm(cm, J, Jo_inv, X, B[0] if sets == 1 else B, (*states, rates))
    tau, lam = solution.tau, solution.lam
    residuals = dict(
        position=float(state.position.max(initial=0.0)),
        velocity=float(rates[0]),
        acceleration=float(rates[1]),
        dynamics=float(solution.residual.max(initial=0.0)),
    )
    return tau.reshape(sets, N, -1), lam.reshape(sets, N, -1), residuals


def task_inverses(cm: ConstrainedModel, J: np.ndarray) -> np.ndarray:
    """``J_o^-1`` of every sample: used three times, and its norm certifies the rank.

    Args:
        cm: the constrained model (its ``other_v``).
        J: ``(N, m, nv)`` constraint rows, ``m = len(other_v)``.

    Returns:
        ``(N, m, m)`` inverses of the other joints' columns.

    Raises:
        ConstraintModelError: ``J_o`` singular at a sample (names the first).

    """
    return task_inverses_and_map(cm, J)[0]


def task_inverses_and_map(cm: ConstrainedModel, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`task_inverses` and ``X = J_o^-1 J_t`` (``dv_o / dv_t``), in one pass.

    A block-triangular ``J_o`` is solved with the stages of the pattern this model's last
    samples had (:mod:`.blocks`), checked in the same pass against the pattern of these
    samples: where it differs, solved again with theirs (the numbers are always those of the
    samples' own pattern).

    Args:
        cm: the constrained model (its ``other_v`` and ``task_v``).
        J: ``(N, m, nv)`` constraint rows, ``m = len(other_v)``.

    Returns:
        ``(N, m, m)`` inverses of the other joints' columns and ``(N, m, k)`` ``X``.

    Raises:
        ConstraintModelError: ``J_o`` singular at a sample (names the first).
    """
    o, t = cm.other_v, cm.task_v
    J = np.ascontiguousarray(J, dtype=float)
    key = (J.shape[1:], o.tobytes(), t.tobytes())

    def own_pattern() -> np.ndarray:
        total = np.empty(J.shape[1:])  # sum over the samples of |J|: their pattern
        closed_loop_kernels.nonzero_pattern(J, total)
        return total[:, o] != 0

    pattern = _LAST_PATTERN.get(key)
    guessed = pattern is not None
    if not guessed:
        pattern = own_pattern()
    try:
        while True:
            blocks = pattern_blocks(pattern)
            if blocks is None and guessed:  # the dense route only for these samples' own
                pattern, guessed = own_pattern(), False
                continue
            if blocks is None:
                Jo = _pick(J, o, 2)
                inv = np.linalg.inv(Jo)
                X = inv @ _pick(J, t, 2)
                with np.errstate(over="ignore", invalid="ignore"):
                    size = np.sqrt(frobenius2(inv) * frobenius2(Jo))
                break
            # block triangular (the RAPM: the planes' 2 x 2, then a 3 x 3 per chain)
            solution = block_solve(J, blocks, o, t)  # J_o read in place
            seen = solution.magnitudes[:, o] != 0
            if np.array_equal(seen, pattern):
                inv, X, size = solution.inv, solution.X, solution.bound
                break
            pattern = seen  # the stages of another pattern: again with these samples' own
        if len(_LAST_PATTERN) >= 64:
            _LAST_PATTERN.clear()
        _LAST_PATTERN[key] = pattern
        # LU meets an exact zero pivot only by luck of rounding: judge by the condition bound
        singular = ~(size < 1.0 / np.finfo(float).eps)
    except np.linalg.LinAlgError:
        inv = None
        singular = np.array([np.linalg.matrix_rank(a) < a.shape[0] for a in _pick(J, o, 2)])
    if np.any(singular):
        raise ConstraintModelError(
            f"sample {int(np.argmax(singular))}: "
            f"task joints {list(cm.task)}: not independent coordinates of the motion here "
            "(the other joints' columns are singular)"
        )
    return inv, X


#: the pattern of ``J_o`` of the last samples, by (rows' shape, other and task columns)
_LAST_PATTERN: dict[tuple, np.ndarray] = {}


def batch_rows(
    cm: ConstrainedModel, Q: np.ndarray, force_frames: Iterable[int], tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Rows, point-force Jacobians and position residuals of ``N`` configurations.

    Args:
        cm: the constrained model.
        Q: ``(N, nq)`` configurations; those whose residual exceeds ``tol`` are projected in
            place (the task joints fixed).
        force_frames: frame ids of the points where external forces act.
        tol: position tolerance (max abs, m and rad).

    Returns:
        ``J (N, n_rows, nv)``, ``J_f (len(force_frames), N, 3, nv)`` (linear rows in world
        axes), the ``(N,)`` residuals and, for point rows, the :class:`PointStates` (frame
        positions, placements and world Jacobians; else ``None``).

    """
    model, data = cm.model, cm.data
    N, nv, m = Q.shape[0], model.nv, cm.n_rows
    if cm._points is not None:  # LOCAL_WORLD_ALIGNED or WORLD 3-D contacts, planes, quadrics
        return _batch_point_rows(cm, Q, list(force_frames), tol)
    J = np.empty((N, m, nv))
    J_f = np.empty((len(force_frames), N, 3, nv))  # LOCAL_WORLD_ALIGNED, linear rows
    R = np.empty((N, m))

    def evaluate(n: int) -> None:
        cm._jacobian(Q[n], out=J[n])
        cm._residual_from_data(out=R[n])
        for i, frame_id in enumerate(force_frames):
            J_frame = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
            J_f[i, n] = jacobian_rows(J_frame, model.nv)[:3]

    for n in range(N):
        evaluate(n)
    pos_res = np.abs(R).max(axis=1, initial=0.0)
    for n in np.flatnonzero(pos_res > tol):  # rare: the seed is off the manifold
        _project_sample(cm, Q, n, tol, pos_res)
        evaluate(n)
    return J, J_f, pos_res, None


def _project_sample(cm: ConstrainedModel, Q: np.ndarray, n: int, tol: float, pos_res) -> None:
    try:
        Q[n] = project_configuration(cm, Q[n], fixed=cm.task_v, tol=tol)
    except ClosureError:
        pass  # reported through the position residual
    pos_res[n] = np.abs(cm._residual(Q[n])).max(initial=0.0)


def _batch_point_rows(cm: ConstrainedModel, Q: np.ndarray, force_frames: list, tol: float):
    """:func:`batch_rows` for point rows: two reads per sample, the rows in bulk.

    One ``computeJointJacobians`` per sample, then ``data.J`` and the parent joints' placements
    are copied (one block of ``data.oMi``, :meth:`.points.FramePoints.placement_block`); the
    rows and the force points' Jacobians follow on all samples at once, compiled
    (:meth:`.points.PointRows.jacobians`): a loop's rows are ``J_p1 - J_p2``, exactly
    what ``getConstraintsJacobian`` gives for a ``LOCAL_WORLD_ALIGNED`` ``CONTACT_3D``
    (``tests/test_closed_loop_batch.py`` compares them), a plane's ``n . J_p``.
    """
    model, data = cm.model, cm.data
    N, nv = Q.shape[0], model.nv
    point_rows = cm._points
    key = tuple(force_frames)
    if key not in cm._point_stacks:  # the rows' frames, then the force points
        cm._point_stacks[key] = FramePoints(model, point_rows.frames.frame_ids + force_frames)
    points = cm._point_stacks[key]
    n_row_frames = len(point_rows.frames.frame_ids)
    J_world = np.empty((N, 6, nv))  # data.J: the drift needs it at the same q
    O = points.empty_placements(N)
    block = points.placement_block(data)  # data.oMi in place: one copy a sample
    joint_jacobians = pin.computeJointJacobians

    def evaluate(n: int) -> None:
        J_world[n] = joint_jacobians(model, data, Q[n])  # data.J
        points.read_placements(data, O[n])

    if block is None:
        for n in range(N):
            evaluate(n)
    else:  # the same reads, inlined
        for n in range(N):
            J_world[n] = joint_jacobians(model, data, Q[n])
            O[n] = block
    P = points.positions(O)
    pos_res = np.abs(point_rows.residuals(P)).max(axis=1, initial=0.0)  # the rows' frames
    for n in np.flatnonzero(pos_res > tol):  # rare: the seed is off the manifold
        _project_sample(cm, Q, n, tol, pos_res)
        evaluate(n)
        P[n] = points.positions(O[n : n + 1])[0]
    J, J_f = point_rows.jacobians(points, J_world, P, len(force_frames))
    return J, J_f, pos_res, PointStates(np.ascontiguousarray(P[:, :n_row_frames]), O, J_world)


class PointStates(NamedTuple):
    """What :func:`batch_rows` read per sample for point rows, reused by the drift.

    Attributes:
        P: ``(N, n_frames, 3)`` positions of the rows' frames (m).
        placements: ``(N, n_placements, 12)`` the parent joints' placements read
            (``FramePoints.read_placements``: the rotation column by column, the translation).
        J: ``(N, 6, nv)`` the world Jacobians ``data.J``.
    """

    P: np.ndarray
    placements: np.ndarray
    J: np.ndarray


def batch_drift(
    cm: ConstrainedModel, Q: np.ndarray, V: np.ndarray, P: PointStates | None
) -> np.ndarray:
    """``drift = J_c_dot v`` of ``N`` states.

    :meth:`.rows.ConstraintStack._drifts`: point rows and LOCAL welds from ``J`` and ``dJ`` read
    once per sample, the frames' accelerations in bulk (:mod:`.points`); other rows row by row.

    Args:
        cm: the constrained model.
        Q: ``(N, nq)`` configurations.
        V: ``(N, nv)`` velocities.
        P: the :class:`PointStates` :func:`batch_rows` read at ``Q`` (point rows: then only
            the Jacobian rates are read), or ``None``.

    Returns:
        ``(N, n_rows)`` drifts.

    """
    if P is None:
        return cm._drifts(Q, V)
    return cm._drifts(Q, V, J=P.J, P=P.P)


def batch_rnea(cm: ConstrainedModel, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``M a + h`` of ``N`` states in one ``pin.rneaInParallel`` call (``RNEA_THREADS``).

    The pool holds a copy of the model, made again whenever ``cm.model`` is no longer equal to
    it (loaders set damping and armature after construction).

    Args:
        cm: the constrained model.
        Q: ``(N, nq)`` configurations.
        V: ``(N, nv)`` velocities.
        A: ``(N, nv)`` accelerations.

    Returns:
        ``(N, nv)`` generalised forces (N, N*m).

    """
    B = np.empty((Q.shape[0], cm.model.nv))  # B.T is column-major: written in place
    pool = cm._rnea_pool
    if pool is None or pool.size() < RNEA_THREADS or not pool.getModel(0) == cm.model:
        pool = cm._rnea_pool = pin.ModelPool(cm.model, RNEA_THREADS)
    Q, V, A = (np.ascontiguousarray(x) for x in (Q, V, A))
    pin.rneaInParallel(RNEA_THREADS, pool, Q.T, V.T, A.T, B.T)
    return B


def task_minimum_norm(
    cm: ConstrainedModel, J: np.ndarray, Jo_inv: np.ndarray, X: np.ndarray, B: np.ndarray
) -> InverseDynamicsSamples:
    """:func:`.inverse.minimum_norm` through the task coordinates, SVD-free where certified.

    The module's formulas on every sample, the ones whose ranks are not certain overwritten by
    the SVD path.

    Args:
        cm: the constrained model (task selection, actuated coordinates).
        J: ``(N, m, nv)`` constraint rows.
        Jo_inv: ``(N, m, m)`` inverse of the other joints' columns.
        X: ``(N, m, k)`` ``J_o^-1 J_t``.
        B: ``(N, nv)`` ``b = M a + h - J_f^T f - tau_p``, or ``(sets, N, nv)``: several
            right-hand sides on the same samples (the factorisations and rank certificates
            shared).

    Returns:
        The :class:`~.results.InverseDynamicsSamples` (with ``sets``: ``tau``, ``lam`` and the
        residuals with the leading axis ``sets``).

    Raises:
        InfeasibleMotionError: the first sample beyond the actuators (``"sample n: "``).

    """
    nv = J.shape[2]
    no_states = (np.empty((0, nv)), np.empty((0, nv)), np.empty((0, J.shape[1])), np.empty(2))
    return _task_minimum_norm(cm, J, Jo_inv, X, B, no_states)


def _task_minimum_norm(
    cm: ConstrainedModel,
    J: np.ndarray,
    Jo_inv: np.ndarray,
    X: np.ndarray,
    B: np.ndarray,
    rates: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> InverseDynamicsSamples:
    """:func:`task_minimum_norm`, with the rate residuals of the states.

    ``rates = (V, A, drift, out (2,))``: ``out`` receives ``max |J v|`` and ``max |J a +
    drift|`` (no samples in ``V``: zeros), computed in the same pass.
    """
    n_samples, m, nv = J.shape
    t, o, actuation = cm.task_v, cm.other_v, cm.actuation_matrix
    k, na = t.size, actuation.shape[1]
    sets = B.shape[0] if B.ndim == 3 else 1
    tau, lam = np.empty((sets, n_samples, na)), np.empty((sets, n_samples, m))
    resid, GGt = np.empty((sets, n_samples)), np.empty((n_samples, k, k))
    status = np.empty(n_samples, np.int64)
    rtol = cm.tolerances.rank_rtol
    margin = (0.1 / rtol) ** 2  # on cond(G)^2 cond(N)^2
    S_nz = np.argwhere(actuation != 0)  # (row, column, the row's place in o or -1)
    place = np.full(nv, -1)
    place[o] = np.arange(m)
    S_nz = np.column_stack([S_nz, place[S_nz[:, 0]]]).astype(np.int64)
    closed_loop_kernels.task_minimum_norms(
        *(np.ascontiguousarray(a, dtype=float) for a in (J, Jo_inv, X, actuation[t])),
        S_nz,
        actuation[S_nz[:, 0], S_nz[:, 1]].astype(float),
        t.astype(np.int64),
        o.astype(np.int64),
        np.ascontiguousarray(B.reshape(sets, n_samples, nv), dtype=float),
        0.1 / rtol,
        margin,
        (tau, lam, resid),
        GGt,
        status,
        rates,
    )
    fast = status == closed_loop_kernels.CERTIFIED
    undecided = np.flatnonzero(status == closed_loop_kernels.UNDECIDED)
    if undecided.size:  # the Cholesky bound (at most k^2 too large) was not enough: eigenvalues
        with single_blas_thread():
            w_G = np.linalg.eigvalsh(GGt[undecided])  # cond(G)^2 = w_max / w_min
        # N^T N = I + X^T X: its eigenvalues lie in [1, 1 + |X|_F^2], a bound on cond(N)^2
        with np.errstate(divide="ignore", invalid="ignore"):
            cond2 = (w_G[:, -1] / w_G[:, 0]) * (1.0 + frobenius2(X[undecided]))
        fast[undecided] = (w_G[:, 0] > 0) & (cond2 < margin)
    rank = np.full(n_samples, m)
    internal = np.full(n_samples, na - k)
    if B.ndim == 2:
        tau, lam, resid = tau[0], lam[0], resid[0]
    slow = np.flatnonzero(~fast)
    if slow.size:
        for b in range(B.shape[0]) if B.ndim == 3 else (None,):
            at = slow if b is None else (b, slow)
            with single_blas_thread():  # LAPACK only here and for the eigenvalues
                sol = minimum_norm(cm, J[slow], B[at], lambda i: f"sample {slow[i]}: ")
            tau[at], lam[at], resid[at] = sol.tau, sol.lam, sol.residual
        rank[slow], internal[slow] = sol.rank, sol.internal
    return InverseDynamicsSamples(tau, lam, resid, rank, internal, cm.slices)
