"""End-effector motion: the parasitic motions (Eq. 5), the 6-D pose and the twist Jacobian.

The vectorised face of ``kernels.task``: it allocates the arrays, runs the kernel over the
samples (``kernels.batch``) and wraps the result in ``EEMotion``. Points fixed on the end
effector (condyles, incisor, bite point) get their positions and velocity Jacobians here too.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import WorkspaceError
from ..kernels import batch
from ..kernels.params import pack
from ..spatial import skew
from .samples import as_batch, unbatch

if TYPE_CHECKING:  # the type only: mechanism imports nothing from here, and no cycle forms
    from ..mechanism import Mechanism


# ---------------------------------------------------------------------------------------
# Parasitic motions (Eq. 5) and the 6-D pose
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Parasitic:
    """``Z(q), gamma(q)`` of Eq. (5), analytic gradients ``(N, 4)`` and Hessians ``(N, 4, 4)``."""

    Z: np.ndarray
    gamma: np.ndarray
    Z_q: np.ndarray
    gamma_q: np.ndarray
    Z_qq: np.ndarray
    gamma_qq: np.ndarray


def parasitic_derivatives(mech: Mechanism, q: np.ndarray, order: int = 2) -> Parasitic:
    """Eq. (5) and its first and (``order=2``) second derivatives with respect to ``q``.

    Args:
        mech: the mechanism (HKP planes and condyle points).
        q: ``(N, 4)`` task poses ``[X, Y, alpha, beta]`` (m, rad).
        order: 1 for the gradients only, 2 for the Hessians too.

    Returns:
        ``Parasitic`` with ``Z, gamma (N,)``, ``Z_q, gamma_q (N, 4)`` and
        ``Z_qq, gamma_qq (N, 4, 4)`` (None with ``order=1``).

    Raises:
        WorkspaceError: the Newton solve on second-order HKP surfaces fails at a sample.
    """
    q = np.ascontiguousarray(q, dtype=float)
    N = q.shape[0]
    Z, gamma = np.empty(N), np.empty(N)
    Z_q, gamma_q = np.empty((N, 4)), np.empty((N, 4))
    Z_qq, gamma_qq = np.empty((N, 4, 4)), np.empty((N, 4, 4))
    batch.parasitic(pack(mech).P, q, order, Z, gamma, Z_q, gamma_q, Z_qq, gamma_qq)
    if mech.hkp.curved:
        check_parasitic_solved(Z, q)
    if order < 2:
        return Parasitic(Z, gamma, Z_q, gamma_q, None, None)
    return Parasitic(Z, gamma, Z_q, gamma_q, Z_qq, gamma_qq)


def check_parasitic_solved(Z: np.ndarray, q: np.ndarray) -> None:
    """Raise at the first sample where the Newton solve on the HKP surfaces failed (issue 26).

    Args:
        Z: ``(N,)`` parasitic ``Z`` of the kernels (NaN where the solve failed).
        q: ``(N, 4)`` the task poses.

    Raises:
        WorkspaceError: the first such sample (local index) and its pose.
    """
    bad = ~np.isfinite(Z)
    if np.any(bad):
        n = int(np.argmax(bad))
        X, Y, alpha, beta = (float(v) for v in q[n])
        raise WorkspaceError(
            f"sample {n}: no regular solution Z, gamma of the HKP surface equations at X = "
            f"{X:.6g} m, Y = {Y:.6g} m, alpha = {alpha:.6g}, beta = {beta:.6g} rad (Newton "
            "did not converge or dF/d(Z, gamma) is singular)",
            n,
        )


def parasitic(mech: Mechanism, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The parasitic motions ``Z, gamma`` of Eq. (5).

    Args:
        mech: the mechanism.
        q: task pose(s) ``[X, Y, alpha, beta]`` (m, rad), ``(4,)`` or ``(N, 4)``.

    Returns:
        ``(Z, gamma)`` (m, rad): scalars for one pose, ``(N,)`` arrays for ``N``.

    Raises:
        ValueError: ``q`` has the wrong shape.
    """
    qb, single = as_batch(q, 4, "q")
    par = parasitic_derivatives(mech, qb, order=1)
    return unbatch(par.Z, single), unbatch(par.gamma, single)


def full_pose(mech: Mechanism, q: ArrayLike) -> np.ndarray:
    """The 6-D pose ``x6 = [X, Y, Z, alpha, beta, gamma]`` of task pose(s) ``q`` (Eqs. 5-6).

    Args:
        mech: the mechanism.
        q: task pose(s) ``[X, Y, alpha, beta]`` (m, rad), ``(4,)`` or ``(N, 4)``.

    Returns:
        ``x6`` (m, rad), ``(6,)`` or ``(N, 6)``.

    Raises:
        ValueError: ``q`` has the wrong shape.
    """
    qb, single = as_batch(q, 4, "q")
    Z, gamma = parasitic(mech, qb)
    return unbatch(np.column_stack([qb[:, 0], qb[:, 1], Z, qb[:, 2], qb[:, 3], gamma]), single)


# ---------------------------------------------------------------------------------------
# End-effector motion in either coordinate set
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class EEMotion:
    """End-effector pose, twist Jacobian and motion for ``n`` generalised coordinates.

    ``A`` maps the coordinate rates to ``t_EE`` (the paper's ``J_EE^-1 Q_GS T_d J_theta1`` for the
    RAPM); ``A_dot`` is its time derivative along the motion, so ``t_EE_dot = A qdd + A_dot qd``.
    """

    x6: np.ndarray  # (N, 6)
    p: np.ndarray  # (N, 3)
    R: np.ndarray  # (N, 3, 3)
    A: np.ndarray  # (N, 6, n)
    Phi_q: np.ndarray  # (N, 6, n): d x6 / d coordinates
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    x6_d: np.ndarray | None = None
    x6_dd: np.ndarray | None = None
    t_EE: np.ndarray | None = None
    t_EE_dot: np.ndarray | None = None
    E: np.ndarray | None = None  # (N, 3, 3) angular velocity map
    E_dot: np.ndarray | None = None
    Phi_q_dot: np.ndarray | None = None

    @cached_property
    def A_dot(self) -> np.ndarray | None:
        """``(N, 6, n)``: time derivative of ``A``.

        Computed on first use; the DeNOC needs only ``t_EE_dot``.
        """
        if self.E_dot is None:
            return None
        A_dot = np.zeros(self.A.shape)
        if self.Phi_q_dot is None:  # 6-D coordinates
            A_dot[:, :3, 3:] = self.E_dot
        else:
            A_dot[:, :3] = self.E_dot @ self.Phi_q[:, 3:] + self.E @ self.Phi_q_dot[:, 3:]
            A_dot[:, 3:] = self.Phi_q_dot[:, :3]
        return A_dot

    @property
    def n(self) -> int:
        """Number of generalised coordinates: 4 (RAPM task coordinates) or 6 (6RSS ``x6``)."""
        return self.A.shape[2]


def ee_motion(
    mech: Mechanism,
    q: ArrayLike,
    qd: ArrayLike | None = None,
    qdd: ArrayLike | None = None,
    *,
    counterpart: bool = False,
) -> EEMotion:
    """End-effector motion for the RAPM task coordinates ``q`` or the 6RSS coordinates ``x6``.

    ``A = [[E Phi_ang], [Phi_pos]]`` with ``Phi = d x6/dq`` and ``E`` the angular velocity map
    (Eqs. 5-6, 20; kernel ``kernels.task.ee_motion``).

    Args:
        mech: the mechanism.
        q: ``(N, n)`` or ``(n,)`` coordinates (m, rad): ``q = [X, Y, alpha, beta]`` (``n = 4``)
            or, with ``counterpart``, ``x6 = [X, Y, Z, alpha, beta, gamma]`` (``n = 6``).
        qd: their rates (m/s, rad/s), same shape, or None for the pose alone.
        qdd: their accelerations (m/s^2, rad/s^2), or None (ignored without ``qd``).
        counterpart: the coordinates are the 6RSS counterpart's ``x6`` (else the RAPM's ``q``).

    Returns:
        ``EEMotion`` with the pose (``x6, p, R, A, Phi_q, E``), with ``qd`` also ``x6_d``,
        ``t_EE (N, 6)`` and ``E_dot``, with ``qdd`` also ``x6_dd`` and ``t_EE_dot (N, 6)``.
        The arrays are ``(N, ...)`` whatever the input's shape.

    Raises:
        ValueError: an input has the wrong shape.
        WorkspaceError: the Newton solve on second-order HKP surfaces fails at a sample.
    """
    n = 6 if counterpart else 4
    q, _ = as_batch(q, n, "x6" if counterpart else "q")
    q = np.ascontiguousarray(q)
    N = q.shape[0]
    level = 0
    if qd is not None:
        qd = np.ascontiguousarray(as_batch(qd, n, "qd")[0])
        level = 1
        if qdd is not None:
            qdd = np.ascontiguousarray(as_batch(qdd, n, "qdd")[0])
            level = 2
    N1 = N if level >= 1 else 1
    N2 = N if level >= 2 else 1
    qd_in = qd if level >= 1 else np.zeros((1, n))
    qdd_in = qdd if level >= 2 else np.zeros((1, n))
    x6, R, E = np.empty((N, 6)), np.empty((N, 3, 3)), np.empty((N, 3, 3))
    A, Phi_q = np.empty((N, 6, n)), np.empty((N, 6, n))
    x6_d, t_EE = np.empty((N1, 6)), np.empty((N1, 6))
    E_dot, Phi_q_dot = np.empty((N1, 3, 3)), np.empty((N1, 6, n))
    x6_dd, t_EE_dot = np.empty((N2, 6)), np.empty((N2, 6))
    batch.ee_motion(
        pack(mech).P,
        q,
        qd_in,
        qdd_in,
        level,
        x6,
        R,
        E,
        A,
        Phi_q,
        x6_d,
        x6_dd,
        t_EE,
        t_EE_dot,
        E_dot,
        Phi_q_dot,
    )
    if not counterpart and mech.hkp.curved:
        check_parasitic_solved(x6[:, 2], q)
    pose = dict(x6=x6, p=x6[:, :3].copy(), R=R, A=A, Phi_q=Phi_q, E=E)
    if level == 0:
        return EEMotion(**pose)
    rates = dict(
        qd=qd, x6_d=x6_d, t_EE=t_EE, E_dot=E_dot, Phi_q_dot=None if counterpart else Phi_q_dot
    )
    if level == 1:
        return EEMotion(**pose, **rates)
    return EEMotion(**pose, **rates, qdd=qdd, x6_dd=x6_dd, t_EE_dot=t_EE_dot)


# ---------------------------------------------------------------------------------------
# Points fixed on the end effector
# ---------------------------------------------------------------------------------------
def point_jacobian(motion: EEMotion, r_local: ArrayLike) -> np.ndarray:
    """Velocity Jacobian of a point fixed on the end effector: ``v_P = J qd``.

    Args:
        motion: the end-effector motion (its pose and ``A``).
        r_local: ``(3,)`` the point from ``O_M`` in {M} (m).

    Returns:
        ``(N, 3, n)``: ``[-[R r_local]x, E_3] A``, in {S}.
    """
    r = np.einsum("nij,j->ni", motion.R, r_local)
    # v_P = v + omega x r = [-[r]x, I] t_EE
    return -skew(r) @ motion.A[:, :3] + motion.A[:, 3:]


def point_position(motion: EEMotion, r_local: ArrayLike) -> np.ndarray:
    """Position of a point fixed on the end effector.

    Args:
        motion: the end-effector motion (its pose).
        r_local: ``(3,)`` the point from ``O_M`` in {M} (m).

    Returns:
        ``(N, 3)``: ``p + R r_local`` (m, in {S}).
    """
    return motion.p + np.einsum("nij,j->ni", motion.R, r_local)


def incisor_position(mech: Mechanism, q: ArrayLike) -> np.ndarray:
    """Incisor position of task pose(s) ``q``.

    Args:
        mech: the mechanism (``end_effector.incisor`` in {M}).
        q: task pose(s) ``[X, Y, alpha, beta]`` (m, rad), ``(4,)`` or ``(N, 4)``.

    Returns:
        The incisor (m, in {S}): ``(3,)`` for one pose, ``(N, 3)`` for ``N``.

    Raises:
        ValueError: ``q`` has the wrong shape.
    """
    qb, single = as_batch(q, 4, "q")
    return unbatch(point_position(ee_motion(mech, qb), mech.end_effector.incisor), single)
