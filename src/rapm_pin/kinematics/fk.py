"""Forward kinematics: task poses from crank angles (the vectorised face of ``kernels.fk``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import WorkspaceError
from ..kernels import batch
from ..kernels.params import pack
from .samples import as_batch, unbatch

if TYPE_CHECKING:  # the type only: mechanism imports nothing from here, and no cycle forms
    from ..mechanism import Mechanism

#: Largest loop residual (m) accepted from the forward kinematics: measured (quantised, noisy)
#: encoder angles make the six loop equations slightly inconsistent, so the solution is a
#: least-squares one; a residual beyond this means the angles do not fit the mechanism.
FK_RESIDUAL_LIMIT = 1e-5


def forward_kinematics(
    mech: Mechanism,
    theta: ArrayLike,
    q0: ArrayLike | None = None,
    *,
    step_tol: float = 1e-9,
    max_iter: int = 30,
    residual_limit: float = FK_RESIDUAL_LIMIT,
    return_info: bool = False,
) -> np.ndarray | tuple[np.ndarray, dict[str, np.ndarray]]:
    """Task pose(s) ``q_EE`` from crank angles.

    Gauss-Newton on the six loop equations in four unknowns (least squares), all samples at
    once, warm-started from ``q0`` (default home). A sample has converged when its step is below
    ``step_tol`` (Gauss-Newton converges quadratically on exact data, so the pose after that step
    is accurate to ~``step_tol**2`` times the curvature: 5e-16 on the reference chew).

    Args:
        mech: the mechanism.
        theta: crank angles (rad), ``(6,)`` or ``(N, 6)``.
        q0: warm start(s) ``(4,)`` or ``(N, 4)`` (m, rad); default home.
        step_tol: convergence threshold on the Gauss-Newton step.
        max_iter: iterations allowed per sample.
        residual_limit: largest loop residual (m) accepted.
        return_info: also return the iterations and residuals.

    Returns:
        ``q`` ``(4,)`` or ``(N, 4)`` (m, rad); with ``return_info``, ``(q, info)`` where
        ``info = {"iterations": ..., "residual": ...}`` (per sample; residual in m).

    Raises:
        ValueError: ``theta`` or ``q0`` has the wrong shape.
        WorkspaceError: the first sample (local index) that did not converge or leaves a loop
            residual above ``residual_limit``.
    """
    th, single = as_batch(theta, 6, "theta")
    th = np.ascontiguousarray(th)
    N = th.shape[0]
    q = (
        np.zeros((N, 4))
        if q0 is None
        else np.array(np.broadcast_to(as_batch(q0, 4, "q0")[0], (N, 4)))
    )
    iters = np.empty(N, dtype=np.int64)
    res_norm = np.empty(N)
    pk = pack(mech)
    batch.forward_kinematics(pk.P, pk.C, th, q, step_tol, max_iter, iters, res_norm)
    bad = (res_norm > residual_limit) | (iters >= max_iter)
    if np.any(bad):
        n = int(np.argmax(bad))
        why = "did not converge" if iters[n] >= max_iter else "leaves a loop residual"
        raise WorkspaceError(
            f"sample {n}: forward kinematics {why} (loop residual {res_norm[n]:.3e} m, "
            f"limit {residual_limit:.0e} m, "
            f"after {iters[n]} Gauss-Newton iterations): "
            "the crank angles do not fit the mechanism or are outside "
            f"the workspace",
            n,
        )
    out = unbatch(q, single)
    if return_info:
        return out, {"iterations": unbatch(iters, single), "residual": unbatch(res_norm, single)}
    return out
