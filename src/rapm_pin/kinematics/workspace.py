"""The workspace: limits, and the flags of ``kernels.checks`` turned into ``WorkspaceError``.

The kernels flag each sample (no real crank solution, condyle out of range, dead point,
universal-joint lock) and estimate condition numbers; this module names the first bad sample,
the chain and the quantity in one message, or warns about near-singular samples on request.
Sample indices are local: 0 is the first row given (``WorkspaceError.shifted`` moves them).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import NearSingularWarning, WorkspaceError
from ..kernels import batch, checks

if TYPE_CHECKING:  # the type only: mechanism imports nothing from here, and no cycle forms
    from ..mechanism import Mechanism

#: ``cond(J_EE)`` or ``cond(J_theta1)`` at or above this is near-singular: a WorkspaceError, or a
#: NearSingularWarning with ``allow_near_singular`` (torque errors grow like cond * data errors).
COND_LIMIT = 1e4
#: At or above this (or where the factorisation fails) the Jacobian is singular: always an error.
COND_HARD_LIMIT = 1e12
#: ``|cos|`` of the crank-coupler transmission angle above this is a dead point.
DEAD_POINT_COS = checks.DEAD_POINT_COS
#: ``|cos|`` of the angle between a coupler and the first universal-joint axis of the URDF tree
#: below which the tree's universal joint is at gimbal lock.
UJOINT_MIN_SIN = checks.UJOINT_MIN_SIN


def raise_workspace_flags(
    mech: Mechanism,
    flags: np.ndarray,
    ujoint_sin: np.ndarray,
    condyle_flags: np.ndarray,
    condyles: np.ndarray | None,
    ratio: np.ndarray | None,
    q_GS: np.ndarray | None,
) -> None:
    """Raise ``WorkspaceError`` for the first sample flagged by ``kernels.checks``.

    The earliest flagged sample over all checks is reported (issue 24); at one sample the order
    is: no real crank solution, condyle out of range, dead point, universal-joint lock.

    Args:
        mech: the mechanism (chain names, HKP ranges for the messages).
        flags: ``(N, 6)`` per-chain bits (``checks.NO_CRANK_SOLUTION``, ``DEAD_POINT``,
            ``UJOINT_LOCK``).
        ujoint_sin: ``(N, 6)`` sine of the coupler's angle to the universal-joint axis.
        condyle_flags: ``(N,)`` bits ``checks.CONDYLE_LEFT``/``CONDYLE_RIGHT``.
        condyles: ``(N, 2, 3)`` condyle positions (m, {S}); may be None where no condyle is
            flagged.
        ratio: ``(N, 6)`` crank closure ratios ``c / rho`` (None where none is flagged).
        q_GS: ``(N, 6)`` diagonal of ``Q_GS T_d`` (Eq. 19; None where no dead point is flagged).

    Raises:
        WorkspaceError: the first flagged sample (local index), its chain and the reason.
    """
    err = first_workspace_error(mech, flags, ujoint_sin, condyle_flags, condyles, ratio, q_GS)
    if err is not None:
        raise err


def first_workspace_error(
    mech: Mechanism,
    flags: np.ndarray,
    ujoint_sin: np.ndarray,
    condyle_flags: np.ndarray,
    condyles: np.ndarray | None,
    ratio: np.ndarray | None,
    q_GS: np.ndarray | None,
) -> WorkspaceError | None:
    """The ``WorkspaceError`` of the earliest sample flagged by any check, or None.

    Args:
        mech: the mechanism.
        flags: ``(N, 6)`` per-chain bits, as in ``raise_workspace_flags``.
        ujoint_sin: ``(N, 6)`` sine of the coupler's angle to the universal-joint axis.
        condyle_flags: ``(N,)`` condyle bits.
        condyles: ``(N, 2, 3)`` condyle positions (m).
        ratio: ``(N, 6)`` crank closure ratios.
        q_GS: ``(N, 6)`` diagonal of ``Q_GS T_d``.

    Returns:
        The error (not raised) naming the earliest sample, ties broken in the order of
        ``raise_workspace_flags``; None when nothing is flagged.
    """
    found = [
        _first_chain(
            mech,
            (flags & checks.NO_CRANK_SOLUTION) != 0,
            lambda n, k: (
                "no real crank solution (the coupler cannot reach the crank circle, "
                f"|c/rho| = {abs(ratio[n, k]):.6g} > 1)"
            ),
        )
    ]
    for side, bit, s in (("left", checks.CONDYLE_LEFT, 0), ("right", checks.CONDYLE_RIGHT, 1)):
        bad = (condyle_flags & bit) != 0
        if np.any(bad):
            n = int(np.argmax(bad))
            P = condyles[:, s]
            found.append(
                WorkspaceError(
                    f"sample {n}: {side} condyle at X = {P[n, 0]:.6g} m, "
                    f"Y = {P[n, 1]:.6g} m is outside "
                    f"hkp.x_range {list(mech.hkp.x_range)} / "
                    f"hkp.y_abs_range {list(mech.hkp.y_abs_range)}",
                    n,
                )
            )
    found.append(
        _first_chain(
            mech,
            (flags & checks.DEAD_POINT) != 0,
            lambda n, k: (
                "dead point, the coupler is in the plane of the crank shaft "
                f"(Q_GS = {q_GS[n, k]:.3e}), theta_d is unbounded"
            ),
        )
    )
    found.append(
        _first_chain(
            mech,
            (flags & checks.UJOINT_LOCK) != 0,
            lambda n, k: (
                "coupler aligned with the universal-joint axis Y_N at S "
                f"(angle {np.degrees(np.arcsin(ujoint_sin[n, k])):.3g} "
                f"deg): the URDF tree is at gimbal lock"
            ),
        )
    )
    found = [e for e in found if e is not None]
    return min(found, key=lambda e: e.sample) if found else None  # min is stable: check order


def _first_chain(
    mech: Mechanism, bad: np.ndarray, reason: Callable[[int, int], str]
) -> WorkspaceError | None:
    """``WorkspaceError`` for the first ``(sample, chain)`` flagged in ``bad (N, 6)``, or None."""
    if np.any(bad):
        n, k = np.argwhere(bad)[0]
        return WorkspaceError(
            f"sample {n}: chain {mech.chain_names[k]}: {reason(n, k)}",
            int(n),
        )
    return None


def check_conditioning(
    mech: Mechanism,
    J_EE: np.ndarray | None,
    J_theta1: np.ndarray,
    *,
    limit: float | None = None,
    allow_near_singular: bool = False,
) -> np.ndarray:
    """Raise ``WorkspaceError`` where ``J_EE`` is singular or ``J_theta1`` rank deficient.

    ``J_theta1`` (the RAPM's ``theta_d = J_theta1 q_EE_dot``, Eq. 25) is always checked;
    ``J_EE`` (Eq. 19) only where it is inverted (the 6RSS, ``J_EE`` given; pass None to skip):
    a singular ``J_EE`` in a direction the HKPs forbid does not affect the RAPM, and one they
    allow shows in ``J_theta1``. ``cond(J)`` is estimated from the extreme eigenvalues of
    ``J^T J`` (``kernels.checks.spd_cond``; no SVD per sample).

    Args:
        mech: the mechanism.
        J_EE: ``(N, 6, 6)`` or None.
        J_theta1: ``(N, 6, n)``.
        limit: the near-singular limit on ``cond`` (default ``COND_LIMIT``).
        allow_near_singular: warn (``NearSingularWarning``, listing the samples) instead of
            raising for ``limit <= cond < COND_HARD_LIMIT``.

    Returns:
        ``(N, n, n)``: the Cholesky factor of ``J_theta1^T J_theta1``, for reuse by the
        minimum-norm solve (Eq. 38).

    Raises:
        WorkspaceError: the first sample (local index) at or above the limit.

    Warns:
        NearSingularWarning: with ``allow_near_singular``, the near-singular samples.
    """
    conds = []
    L_t = None
    for name, J in (("J_EE", J_EE), ("J_theta1", J_theta1)):
        if J is None:
            continue
        J = np.ascontiguousarray(J, dtype=float)
        N, n = J.shape[0], J.shape[2]
        G, L, cond = np.empty((N, n, n)), np.empty((N, n, n)), np.empty(N)
        batch.conditioning(J, G, L, cond)
        conds.append((name, cond))
        L_t = L
    check_condition_numbers(conds, limit=limit, allow_near_singular=allow_near_singular)
    return L_t


def check_condition_numbers(
    conds: Sequence[tuple[str, np.ndarray]],
    *,
    limit: float | None = None,
    allow_near_singular: bool = False,
) -> None:
    """Raise or warn for condition numbers at or above the limits.

    Args:
        conds: ``(name, cond (N,))`` pairs, checked in order.
        limit: the near-singular limit (default ``COND_LIMIT``, read at call time).
        allow_near_singular: warn instead of raising below ``COND_HARD_LIMIT``.

    Raises:
        WorkspaceError: the first sample (local index) of the first matrix at or above the limit
            (``COND_HARD_LIMIT`` with ``allow_near_singular``).

    Warns:
        NearSingularWarning: with ``allow_near_singular``, the samples above ``limit``.
    """
    limit = COND_LIMIT if limit is None else limit
    for name, cond in conds:
        hard = ~(cond < COND_HARD_LIMIT)
        near = ~(cond < limit)
        bad = hard if allow_near_singular else near
        if np.any(bad):
            n = int(np.argmax(bad))
            what = "singular" if hard[n] else "near-singular"
            lim = COND_HARD_LIMIT if hard[n] else limit
            hint = (
                ""
                if hard[n]
                else " (allow_near_singular / --allow-near-singular accepts it with a warning)"
            )
            raise WorkspaceError(
                f"sample {n}: all chains: {name} is {what} "
                f"(cond = {cond[n]:.3e} >= {lim:.0e}){hint}",
                n,
            )
        if np.any(near):
            idx = np.nonzero(near)[0]
            listed = ", ".join(map(str, idx[:20])) + (" ..." if idx.size > 20 else "")
            warnings.warn(
                f"{name} near-singular (cond >= {limit:.0e}, max {np.nanmax(cond):.3e}) "
                f"at {idx.size} samples: {listed}",
                NearSingularWarning,
                stacklevel=4,
            )
