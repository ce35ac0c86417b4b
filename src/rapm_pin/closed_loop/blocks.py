"""The inverse of ``J_o`` by its block-triangular structure (one small inverse per block).

The other joints' columns ``J_o`` of a mechanism whose loops close on a common body are block
triangular once rows and columns are ordered: the rows that only the common body's joints
resolve (the RAPM's two HKP planes on ``PZ, RZ``) form a first block, each chain's loop rows
a block on the chain's own joints that depends on the first block only. With a perfect
matching of rows to columns (a structurally nonsingular ``J_o``) the strongly connected
components of the row graph (row ``i`` -> row ``j`` when row ``i`` has an entry in the column
matched to ``j``), in topological order, are the diagonal blocks ``D_k`` (Dulmage-Mendelsohn);
then, by block forward substitution,

    Y[c_k, :] = D_k^-1 (E_k - sum_{l < k} J_o[r_k, c_l] Y[c_l, :]),        Y = J_o^-1,

with ``r_k, c_k`` the rows and columns of block ``k`` and ``E_k`` the rows ``r_k`` of the
identity: the same inverse as a dense LU (to rounding), from inverses of the blocks' size.
The pattern is that of the samples at hand (an entry zero at every sample is zero in the
formula, exactly), so the structure never assumes what the data do not show.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..kernels import closed_loop as closed_loop_kernels


class Stage(NamedTuple):
    """Diagonal blocks of one size solved together, after the blocks they depend on.

    Attributes:
        rows: ``(s, b)`` the rows of its ``s`` blocks of size ``b``.
        cols: ``(s, b)`` their matched columns.
        earlier: ``(p,)`` the columns of the blocks of the earlier stages.
        earlier_rows: ``(p,)`` their rows: the only columns of ``J_o^-1`` besides ``rows``
            that are nonzero in the rows ``cols`` of ``J_o^-1``.
    """

    rows: np.ndarray
    cols: np.ndarray
    earlier: np.ndarray
    earlier_rows: np.ndarray


def triangular_blocks(pattern: np.ndarray) -> list[Stage] | None:
    """The diagonal blocks of a square sparsity pattern, grouped into stages of the substitution.

    Args:
        pattern: ``(m, m)`` booleans, ``True`` where ``J_o`` may be nonzero.

    Returns:
        The stages in the order of the module's substitution (a stage: blocks of one size
        depending on earlier stages only), or ``None`` when the pattern is one block
        (irreducible) or has no perfect matching (structurally singular).
    """
    from scipy.sparse import csr_matrix  # only here: the graph algorithms
    from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

    m = pattern.shape[0]
    if m < 2:
        return None
    match = maximum_bipartite_matching(csr_matrix(pattern), perm_type="column")  # row -> col
    if np.any(match < 0):
        return None
    # row i depends on row j when row i has an entry in the column matched to row j
    depends = pattern[:, match]
    n_blocks, label = connected_components(csr_matrix(depends), directed=True, connection="strong")
    if n_blocks < 2:
        return None
    members = [np.flatnonzero(label == b) for b in range(n_blocks)]
    needs = [
        {int(b) for b in label[np.flatnonzero(depends[rows].any(axis=0))]} - {k}
        for k, rows in enumerate(members)
    ]
    stages, done = [], set()
    while len(done) < n_blocks:  # Kahn: blocks after the blocks they depend on, by size
        ready = [k for k in range(n_blocks) if k not in done and needs[k] <= done]
        earlier_rows = np.sort(np.concatenate([members[k] for k in done] or [[]])).astype(int)
        earlier = match[earlier_rows]
        for size in sorted({members[k].size for k in ready}):
            same = [k for k in ready if members[k].size == size]
            rows = np.array([members[k] for k in same])
            stages.append(Stage(rows, match[rows], earlier, earlier_rows))
        done.update(ready)
    return stages


def pattern_blocks(pattern: np.ndarray) -> tuple[Stage, ...] | None:
    """:func:`triangular_blocks` of a pattern, computed once per distinct pattern (cached).

    The stages depend on the pattern alone; a model's solves (and its new instances: each
    ``prepare``) meet the same few patterns, each ~1-2 ms to analyse.

    Args:
        pattern: ``(m, m)`` booleans, ``True`` where ``J_o`` may be nonzero.

    Returns:
        The stages, or ``None`` (as :func:`triangular_blocks`); shared: not to be modified.
    """
    pattern = np.asarray(pattern, dtype=bool)
    return _cached_blocks(pattern.shape, pattern.tobytes())


@functools.lru_cache(maxsize=64)
def _cached_blocks(shape: tuple[int, int], bits: bytes) -> tuple[Stage, ...] | None:
    stages = triangular_blocks(np.frombuffer(bits, dtype=bool).reshape(shape))
    if stages is None:
        return None
    for stage in stages:
        for index in stage:
            index.setflags(write=False)  # shared by every caller
    return tuple(stages)


def block_inverse(
    Jo: np.ndarray, stages: Sequence[Stage], columns: np.ndarray | None = None
) -> np.ndarray:
    """``J_o^-1`` of every sample by block forward substitution (module equation).

    Args:
        Jo: ``(N, m, m)`` the other joints' columns, block triangular as ``stages`` say; or,
            with ``columns``, ``(N, m, n)`` rows of which ``J_o`` are those columns (read in
            place: no gathered copy of ``J_o``).
        stages: :func:`triangular_blocks` of their pattern.
        columns: ``(m,)`` the columns of ``J_o`` among ``Jo``'s, or None (all, in order).

    Returns:
        ``(N, m, m)`` inverses (not finite where a diagonal block is singular).
    """
    return block_solve(Jo, stages, columns).inv


class BlockSolution(NamedTuple):
    """What :func:`block_solve` computes in its one pass over the samples.

    Attributes:
        inv: ``(N, m, m)`` ``J_o^-1`` (not finite where a diagonal block is singular).
        X: ``(N, m, k)`` ``J_o^-1 J_t``, ``J_t`` the task columns.
        bound: ``(N,)`` ``|J_o|_F |J_o^-1|_F >= cond(J_o)`` (NaN or inf where singular).
        magnitudes: ``(m, n)`` the sums over the samples of ``|J|``: zero exactly where every
            sample's entry is (the pattern the stages must be those of).
    """

    inv: np.ndarray
    X: np.ndarray
    bound: np.ndarray
    magnitudes: np.ndarray


def block_solve(
    J: np.ndarray,
    stages: Sequence[Stage],
    columns: np.ndarray | None = None,
    task_columns: np.ndarray | None = None,
) -> BlockSolution:
    """:func:`block_inverse` with ``J_o^-1 J_t``, the singularity bound and the pattern.

    One compiled pass over the samples (``kernels.closed_loop.block_inverses``).

    Args:
        J: as ``Jo`` of :func:`block_inverse`.
        stages: :func:`triangular_blocks` of the pattern of ``J_o``.
        columns: as :func:`block_inverse`.
        task_columns: ``(k,)`` the columns ``J_t`` among ``J``'s (none: ``k = 0``).

    Returns:
        The :class:`BlockSolution`.
    """
    N, m, n = J.shape
    column = np.arange(m) if columns is None else np.asarray(columns)
    task = np.zeros(0, np.int64) if task_columns is None else np.asarray(task_columns, np.int64)
    out = BlockSolution(
        np.empty((N, m, m)), np.empty((N, m, task.size)), np.empty(N), np.empty((m, n))
    )
    closed_loop_kernels.block_inverses(
        np.ascontiguousarray(J, dtype=float),
        column.astype(np.int64),
        task,
        *_packed(stages),
        tuple(out),
    )
    return out


def _packed(stages: Sequence[Stage]) -> tuple[np.ndarray, ...]:
    """The stages' blocks as the padded arrays of :mod:`rapm_pin.kernels.closed_loop`.

    ``sizes (K,)``, ``rows, cols (K, b_max)``, ``n_earlier (K,)``, ``earlier, earlier_rows
    (K, m)``, one row per diagonal block in the order of the substitution.
    """
    key = id(stages)
    hit = _PACKED.get(key)
    if hit is not None and hit[0] is stages:
        return hit[1]
    blocks = [(stage, r, c) for stage in stages for r, c in zip(stage.rows, stage.cols)]
    K = len(blocks)
    b_max = max(stage.rows.shape[1] for stage in stages)
    m = sum(stage.rows.size for stage in stages)
    sizes, n_earlier = np.zeros(K, np.int64), np.zeros(K, np.int64)
    rows, cols = np.zeros((K, b_max), np.int64), np.zeros((K, b_max), np.int64)
    earlier, earlier_rows = np.zeros((K, m), np.int64), np.zeros((K, m), np.int64)
    for k, (stage, r, c) in enumerate(blocks):
        sizes[k], n_earlier[k] = r.size, stage.earlier.size
        rows[k, : r.size], cols[k, : r.size] = r, c
        earlier[k, : stage.earlier.size] = stage.earlier
        earlier_rows[k, : stage.earlier.size] = stage.earlier_rows
    packed = (sizes, rows, cols, n_earlier, earlier, earlier_rows)
    if isinstance(stages, tuple):  # the shared stages of pattern_blocks: packed once
        if len(_PACKED) >= 64:
            _PACKED.clear()
        _PACKED[key] = (stages, packed)
    return packed


#: id of a tuple of stages -> (the stages, kept alive, and their packed arrays)
_PACKED: dict[int, tuple[tuple[Stage, ...], tuple[np.ndarray, ...]]] = {}


def small_inverse(D: np.ndarray) -> np.ndarray:
    """Inverses of many small matrices: closed form (adjugate over determinant) up to 3 x 3.

    LAPACK's per-matrix call costs more than the arithmetic of a 3 x 3; beyond, LU with partial
    pivoting (``kernels.closed_loop.invert``, the diagonal blocks' inverse of
    :func:`block_inverse`).

    Args:
        D: ``(..., b, b)`` matrices.

    Returns:
        ``(..., b, b)`` inverses (not finite where a matrix is exactly singular).
    """
    b = D.shape[-1]
    flat = np.ascontiguousarray(np.reshape(D, (-1, b, b)), dtype=float)
    out = np.empty_like(flat)
    closed_loop_kernels.inverses(flat, out)
    return out.reshape(D.shape)
