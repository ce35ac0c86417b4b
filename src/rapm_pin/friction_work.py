"""Friction forces and work along a solved trajectory (issue 16): what the friction costs.

``tangential_forces`` gives the condyle friction ``T_k = -mu |N_k| u_k`` of a solution, with the
condyle velocities ``v_k`` from the task-space point Jacobians; ``friction_work`` the energy
dissipated over the trajectory at each HKP and in the motors (trapezoidal rule over the samples)
and the peak tangential forces; ``friction_comparison`` the RAPM against its 6RSS counterpart
with and without friction (the table of docs/methods.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kinematics
from .mechanism import Mechanism
from .solve import Solution, inverse_dynamics
from .trajectory import Trajectory


def tangential_forces(
    mech: Mechanism, traj: Trajectory, hkp_force: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """HKP friction forces and condyle velocities along the task motion.

    Args:
        mech: the mechanism (``hkp.friction``, ``hkp.friction_velocity``, the condyles).
        traj: the task motion (``q``, ``qd``).
        hkp_force: ``(N, 2)`` signed normal forces (N), e.g. ``sol.hkp_force``.

    Returns:
        ``T (N, 2, 3)``: force of the base on the mandible at each condyle, tangential (N, in
        ``{S}``; zeros without friction), and ``v (N, 2, 3)``: the condyle points' velocities
        (m/s).
    """
    motion = kinematics.ee_motion(mech, traj.q, traj.qd)
    v = np.stack(
        [
            np.einsum("nij,nj->ni", kinematics.point_jacobian(motion, T), traj.qd)
            for T in mech.hkp.condyles
        ],
        1,
    )
    mu = mech.hkp.friction
    if mu == 0.0:
        return np.zeros_like(v), v
    u = v / np.sqrt(np.sum(v * v, -1, keepdims=True) + mech.hkp.friction_velocity**2)
    return -mu * np.abs(np.asarray(hkp_force))[..., None] * u, v


def _integral(t: np.ndarray, p: np.ndarray) -> float:
    """Trapezoidal ``int p dt`` over the samples."""
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


@dataclass(frozen=True)
class FrictionWork:
    """Energy dissipated by friction over a trajectory and the peak HKP friction forces."""

    hkp_work: np.ndarray  # (2,) J dissipated at the left and right HKP (>= 0)
    motor_work: float  # J dissipated in the six motors together (>= 0 for b_i, c_i >= 0)
    peak_tangential: np.ndarray  # (2,) N: largest |T_k| at the left and right HKP

    @property
    def total(self) -> float:
        """All the friction work (J)."""
        return float(self.hkp_work.sum() + self.motor_work)


def friction_work(mech: Mechanism, traj: Trajectory, sol: Solution) -> FrictionWork:
    """Energy dissipated at each HKP and in the motors over ``traj`` (trapezoidal rule).

    HKP ``k``: ``-int T_k . v_k dt``; motors: ``int tau_friction . theta_d dt``. The 6RSS has no
    HKPs (zero HKP work).

    Args:
        mech: the mechanism of ``sol``.
        traj: the trajectory ``sol`` was solved on.
        sol: ``rp.inverse_dynamics(mech, traj, ...)``.

    Returns:
        ``FrictionWork``.
    """
    motor = _integral(traj.t, np.einsum("ni,ni->n", sol.tau_friction, sol.theta_d))
    if sol.hkp_force is None:
        return FrictionWork(np.zeros(2), motor, np.zeros(2))
    T, v = tangential_forces(mech, traj, sol.hkp_force)
    hkp = np.array([-_integral(traj.t, np.einsum("ni,ni->n", T[:, k], v[:, k])) for k in range(2)])
    hkp += 0.0  # no -0.0 without friction
    return FrictionWork(hkp, motor, np.linalg.norm(T, axis=-1).max(0))


@dataclass(frozen=True)
class FrictionCase:
    """One row of ``friction_comparison``."""

    label: str
    F_rapm: float  # N*m, Eq. (39) of the delivered torques
    F_6rss: float
    rapm: FrictionWork
    rss: FrictionWork  # the 6RSS counterpart (motor work only)

    @property
    def ratio(self) -> float:
        """``F_6RSS / F_RAPM``."""
        return self.F_6rss / self.F_rapm


def friction_comparison(
    mech: Mechanism, traj: Trajectory, cases: dict[str, dict], method: str = "denoc"
) -> list[FrictionCase]:
    """The RAPM and its 6RSS counterpart under several friction settings.

    Args:
        mech: the base mechanism.
        traj: the task motion.
        cases: label -> keyword arguments of ``Mechanism.with_friction`` (``{}``: ``mech``).
        method: ``denoc`` or ``lagrange``.

    Returns:
        One ``FrictionCase`` per entry of ``cases``, in order.
    """
    rows = []
    for label, kw in cases.items():
        m = mech.with_friction(**kw) if kw else mech
        rapm = inverse_dynamics(m, traj, method)
        rss = inverse_dynamics(m, traj, method, counterpart=True)
        rows.append(
            FrictionCase(
                label, rapm.F, rss.F, friction_work(m, traj, rapm), friction_work(m, traj, rss)
            )
        )
    return rows


def frictionless(mech: Mechanism) -> Mechanism:
    """The paper's frictionless model of a mechanism.

    Args:
        mech: any mechanism.

    Returns:
        A copy with every friction coefficient at zero.
    """
    return mech.with_friction(friction=0.0, viscous_friction=0.0, coulomb_friction=0.0)


def integrate_record(t: np.ndarray, record: np.ndarray) -> FrictionWork:
    """``FrictionWork`` of a simulated run from its friction record (trapezoidal rule).

    Args:
        t: ``(N,)`` times (s).
        record: ``(N, 5)``: the powers dissipated at the left and right HKP and in the motors
            (W) and ``|T_L|, |T_R|`` (N), as ``simulation.Plant.friction_record`` gives them.

    Returns:
        ``FrictionWork``.
    """
    hkp = np.array([_integral(t, record[:, k]) for k in range(2)]) + 0.0
    return FrictionWork(hkp, _integral(t, record[:, 2]), record[:, 3:5].max(0) + 0.0)


def work_summary(work: FrictionWork) -> dict:
    """``FrictionWork`` as a JSON-ready dict.

    Args:
        work: the friction work of one run.

    Returns:
        ``hkp_work_J`` (left, right), ``motor_work_J``, ``total_J`` (J dissipated) and
        ``peak_tangential_force_N`` (left, right; peak ``|T_k|``).
    """
    return {
        "hkp_work_J": {"left": float(work.hkp_work[0]), "right": float(work.hkp_work[1])},
        "motor_work_J": float(work.motor_work),
        "total_J": work.total,
        "peak_tangential_force_N": {
            "left": float(work.peak_tangential[0]),
            "right": float(work.peak_tangential[1]),
        },
    }


def work_line(label: str, work: FrictionWork) -> str:
    """``FrictionWork`` as one printed line.

    Args:
        label: the line's prefix (e.g. ``"RAPM: "``).
        work: the friction work of one run.

    Returns:
        The line (mJ and N).
    """
    w = work.hkp_work * 1e3
    T = work.peak_tangential
    return (
        f"{label}friction work: HKP left {w[0]:.4g} mJ, right {w[1]:.4g} mJ, motors "
        f"{work.motor_work * 1e3:.4g} mJ (total {work.total * 1e3:.4g} mJ); peak |T| left "
        f"{T[0]:.3g} N, right {T[1]:.3g} N"
    )
