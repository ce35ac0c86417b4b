"""Numerical rank of constraint rows: the tolerances, the SVD test and a cheaper certificate.

Every tolerance of the layer is a field of :class:`Tolerances` (defined here, once); a
:class:`~.model.ConstrainedModel` holds its own (constructor options) and every algorithm reads
them from it. A row of ``J_c`` is dependent when its singular value is below ``rank_rtol *
s_max`` (a planar loop closed in 3-D or 6-D has such rows; so has a CAD model whose axes meet
only to the precision of its exported coordinates). The SVD decides; where a square block
``J_o`` of the columns is invertible, ``s_min(J) >= s_min(J_o) >= 1 / |J_o^-1|_F`` and ``s_max(J)
<= |J|_F`` certify full row rank without it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ConstraintModelError
from ..kernels import closed_loop as closed_loop_kernels


@dataclass(frozen=True)
class Tolerances:
    """The numerical tolerances of a constrained model (SI units: m, rad, s).

    ``None`` fields take their scale-aware default from the model's ``length_scale`` ``L``
    (:func:`length_scale`) in :meth:`resolved`.

    Attributes:
        rank_rtol: singular values of ``J_c`` (and of ``P S^T``) below ``rank_rtol * s_max``
            count as dependent. 1e-5: rows that a geometric error of about ``1e-5 L`` (CAD
            coordinates rounded to micrometres) makes independent stay dependent, while a
            mechanism is still called regular 1e-5 (relative) from a singularity.
        closure_tol: largest position residual (max abs, m and rad) accepted in the directions
            of the independent rows by ``project_configuration``; default ``1e-12 max(1, L)``.
        dependent_tol: largest residual accepted in the directions of the dependent rows (what
            the data's precision leaves open and no motion closes); default ``10 rank_rtol L``.
        state_tol: a state given to the dynamics must satisfy the independent rows to
            ``state_tol (1 + |x|)`` at each level (position, velocity, acceleration).
        feasibility_rtol: the actuators must balance ``N^T b`` to this fraction of ``1 + |b|``.
        mass_rtol: ``N^T M N`` is singular when its smallest eigenvalue is below this fraction
            of its largest.
        length_scale: ``L`` (m); default: the model's size (:func:`length_scale`).

    """

    rank_rtol: float = 1e-5
    closure_tol: float | None = None
    dependent_tol: float | None = None
    state_tol: float = 1e-8
    feasibility_rtol: float = 1e-8
    mass_rtol: float = 1e-11
    length_scale: float | None = None

    def resolved(self, model: pin.Model) -> Tolerances:
        """These tolerances with the defaults of ``model`` filled in, checked.

        Args:
            model: the tree (with the constraint frames) whose size sets the defaults.

        Returns:
            Tolerances with no ``None`` field.

        Raises:
            ConstraintModelError: a tolerance that is not a positive finite number (named).

        """
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConstraintModelError(f"tolerance {f.name}={value!r}: not a number")
            if not (math.isfinite(value) and value > 0):
                raise ConstraintModelError(f"tolerance {f.name}={value!r}: not positive and finite")
        L = self.length_scale if self.length_scale is not None else length_scale(model)
        return dataclasses.replace(
            self,
            length_scale=float(L),
            closure_tol=self.closure_tol if self.closure_tol is not None else 1e-12 * max(1.0, L),
            dependent_tol=(
                self.dependent_tol if self.dependent_tol is not None else 10 * self.rank_rtol * L
            ),
        )


#: the default tolerances (one source of the numbers below)
DEFAULT_TOLERANCES = Tolerances()
#: Singular values of ``J_c`` below ``RANK_RTOL * s_max`` count as dependent rows (the default).
RANK_RTOL = DEFAULT_TOLERANCES.rank_rtol


def length_scale(model: pin.Model) -> float:
    """The size ``L`` of a mechanism: the largest distance between two joint or frame origins.

    Taken at the neutral configuration; 1 m for a model whose origins all coincide.

    Args:
        model: the tree.

    Returns:
        ``L`` (m).

    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    points = np.array([data.oMi[j].translation for j in range(model.njoints)])
    points = np.concatenate([points, [f.translation for f in data.oMf]])
    size = float(np.ptp(points, axis=0).max()) if points.size else 0.0
    return size if size > 1e-9 else 1.0


def split_residual(J: np.ndarray, r: np.ndarray, rtol: float) -> tuple[float, float]:
    """Sizes of ``r`` in the span of the independent rows of ``J`` and outside it.

    Args:
        J: ``(m, n)`` rows whose left singular vectors split ``r``.
        r: ``(m,)`` residual.
        rtol: the rank tolerance.

    Returns:
        ``(max |U_r U_r^T r|, max |r - U_r U_r^T r|)``.

    """
    u, s, _, rank = svd_rank(J, rtol)
    U = u[:, :rank]
    independent = U @ (U.T @ r)
    return (
        float(np.abs(independent).max(initial=0.0)),
        float(np.abs(r - independent).max(initial=0.0)),
    )


def svd_rank(
    J: np.ndarray, rtol: float = RANK_RTOL
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The full SVD ``J = U diag(s) V^T`` and the numerical rank of ``J``.

    Args:
        J: ``(m, n)`` matrix (constraint rows, or some of their columns).
        rtol: the rank tolerance (``Tolerances.rank_rtol``).

    Returns:
        ``U (m, m)``, ``s (min(m, n),)``, ``V^T (n, n)`` and the number of singular values
        above ``rtol * s_max`` (0 for an empty or zero matrix).

    """
    with single_blas_thread():
        u, s, vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0
    return u, s, vt, rank


def certainly_full_row_rank(
    J: np.ndarray, Jo_inv: np.ndarray, rtol: float = RANK_RTOL
) -> np.ndarray:
    """Whether ``J`` has full row rank with a margin of 10 over ``rtol`` (module bound).

    The SVD's rank test keeps every row when ``|J_o^-1|_F |J|_F < 0.1 / rtol``.

    Args:
        J: ``(..., m, nv)`` constraint rows (one sample or a batch).
        Jo_inv: ``(..., m, m)`` inverse of ``m`` of its columns (``J_o``).
        rtol: the rank tolerance (``Tolerances.rank_rtol``).

    Returns:
        ``(...)`` booleans; ``False`` means "not certain", never "rank deficient".

    """
    m, nv = J.shape[-2:]
    flat_J = np.ascontiguousarray(np.reshape(J, (-1, m, nv)), dtype=float)
    flat_inv = np.ascontiguousarray(np.reshape(Jo_inv, (-1, m, m)), dtype=float)
    out = np.empty(flat_J.shape[0], bool)
    closed_loop_kernels.full_row_rank_certificates(flat_J, flat_inv, 0.1 / rtol, out)
    return out.reshape(J.shape[:-2])


def frobenius2(A: np.ndarray) -> np.ndarray:
    """Squared Frobenius norms ``|A|_F^2`` of matrices, one dot product each.

    Args:
        A: ``(..., m, n)`` matrices (one or a batch).

    Returns:
        ``(...)`` the sums of their squared entries.
    """
    flat = A.reshape(*A.shape[:-2], 1, -1)  # ~2x faster than einsum("...ij,...ij->...")
    return (flat @ np.swapaxes(flat, -1, -2))[..., 0, 0]


def task_basis(task_v: np.ndarray, other_v: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The basis ``N = [I; -X]`` of the motions: ``v = N v_task`` with ``v_other = -X v_task``.

    ``X = J_o^-1 J_t`` (or its least-squares value) from the rows split into the other and the
    task columns; ``N^T N = I + X^T X``, so ``cond(N^T N) <= 1 + |X|_F^2``.

    Args:
        task_v: ``(k,)`` velocity indices of the task joints.
        other_v: ``(nv - k,)`` the other velocity indices.
        X: ``(..., nv - k, k)``, one per sample or a batch.

    Returns:
        ``(..., nv, k)`` bases.
    """
    k = task_v.size
    N = np.empty(X.shape[:-2] + (task_v.size + other_v.size, k))
    N[..., task_v, :] = np.eye(k)
    N[..., other_v, :] = -X
    return N


_CONTROLLER = None
_HELD = 0  # the depth of nested single_blas_thread contexts (the BLAS limit is process-wide)


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """A context in which BLAS/LAPACK run on one thread (``threadpoolctl``).

    The layer's matrices are small (at most ~100 x 100) and batched over samples: OpenBLAS's
    threads cost more than they bring there (a 48 x 44 SVD: 2-4 ms on two threads, 0.9 ms on
    one, on the 2-core test machine), and a caller's own threads would be oversubscribed.
    Nested contexts keep the outer one's limit: setting and restoring it cost 16-190 us each
    time (the Pinocchio method holds one context over its blocks).

    Yields:
        None; the BLAS thread count is restored when the outermost context exits.

    """
    global _CONTROLLER, _HELD
    if _HELD:
        yield
        return
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()  # ~0.1 s once
    with _CONTROLLER.limit(limits=1, user_api="blas"):
        _HELD += 1
        try:
            yield
        finally:
            _HELD -= 1
