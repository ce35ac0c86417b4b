"""Closed-loop simulation: constrained forward dynamics and joint-space controllers.

Plant: the Pinocchio tree with its constraints (``pinocchio_model``). The state is the task
``x, xd`` (``q_EE`` for the RAPM, ``x6`` for the 6RSS); each evaluation completes the tree state
exactly (closed-form seed, Newton on the Pinocchio constraints, velocities from the constraint
Jacobian), so the constraints hold to rounding at every stage and do not drift. The tree
accelerations come from the KKT system ``[[M, -J^T], [J, 0]]`` (``pin.crba``, the bias by
``pin.rnea`` with ``a = 0``, the 20 constraint rows and their drift). Integration: classical RK4
on ``(x, xd)`` with the torques held over each control period (zero-order hold).

Controllers see only crank encoders (quantised, noisy): the computed-torque law maps joint
errors through ``J_theta1`` (``OnlineInverseDynamics`` on ``theta, theta_d_est,
theta_dd_ref + Kd e_d + Kp e``); the PD-only baseline applies ``Kp e + Kd e_d`` per joint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import friction, kinematics
from .errors import OptionError, SingularDynamicsError, TrajectoryError, WorkspaceError
from .kernels import online as kernel
from .kernels import plant as plant_kernel
from .kernels.params import pack
from .mechanism import Mechanism
from .online import OnlineInverseDynamics
from .pinocchio_model import PinocchioRAPM
from .solve import inverse_dynamics
from .trajectory import Trajectory

#: ``controller(th, thd, th_ref, thd_ref, thdd_ref, f) -> tau`` (``ComputedTorque``, ``PDOnly``):
#: the measured crank angles and rates, the reference angles, rates and accelerations (each
#: ``(6,)``; rad, rad/s, rad/s^2) and the bite force ``(3,)`` (N) -> crank torques ``(6,)`` (N*m).
Controller = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray
]


def rk4_step(
    acceleration: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
    x: np.ndarray,
    xd: np.ndarray,
    t: float,
    h: float,
    xdd0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of ``d/dt (x, xd) = (xd, xdd)`` over ``[t, t + h]``.

    The one integrator of the plants: the torques held over the step (zero-order hold, closed
    loop) or re-evaluated at every stage time (open-loop replay) live in ``acceleration``.

    Args:
        acceleration: ``acceleration(x, xd, t) -> xdd``, each ``(n,)`` (SI; ``t`` in s).
        x: task position ``(n,)`` at ``t``.
        xd: task velocity ``(n,)`` at ``t``.
        t: step start (s).
        h: step length (s).
        xdd0: the first stage's acceleration when the caller already has it (else evaluated).

    Returns:
        ``(x, xd)`` at ``t + h``, each ``(n,)``.
    """
    k1 = (xd, acceleration(x, xd, t) if xdd0 is None else xdd0)
    y, yd = x + 0.5 * h * k1[0], xd + 0.5 * h * k1[1]
    k2 = (yd, acceleration(y, yd, t + 0.5 * h))
    y, yd = x + 0.5 * h * k2[0], xd + 0.5 * h * k2[1]
    k3 = (yd, acceleration(y, yd, t + 0.5 * h))
    y, yd = x + h * k3[0], xd + h * k3[1]
    k4 = (yd, acceleration(y, yd, t + h))
    return (
        x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        xd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
    )


class Plant:
    """Constrained forward dynamics of the RAPM (or the 6RSS) on the Pinocchio tree.

    ``counterpart=True`` simulates the 6RSS. The plant is independent of the DeNOC kernels that
    the controller uses.

    Friction (issue 16, ``rapm_pin.friction``): the chains receive ``tau - b theta_d - c
    tanh(theta_d / w)``; the base exerts ``T_k = -mu |N_k| u_k`` on the mandible at condyle
    ``k`` (an external force at the condyle frame, ``u_k`` from Pinocchio's frame velocity). The
    plane forces ``N`` depend on the accelerations, which depend on ``T``: the constrained
    forward dynamics is affine in the external forces, so ``N = N_0 + mu D |N|`` with ``N_0``
    the plane forces without condyle friction and ``D[:, k]`` their change per unit force
    ``-u_k`` at condyle ``k`` (two more solves). This piecewise-linear equation is solved
    exactly on the sign quadrants (``_coupled_normal_forces``: the linear solution of the
    quadrant whose signs it has), so the coupled problem holds to rounding, no iteration
    tolerance; the solution is unique while ``mu |D|_inf < 1`` (a contraction), which is
    checked.

    Args:
        mech: the simulated robot.
        counterpart: simulate the 6RSS (task ``x6``, 6 coordinates) instead of the RAPM
            (``q_EE``, 4).

    Attributes:
        n: the number of task coordinates (4 or 6).
        max_residual: the largest loop-closure position residual after completion so far (m).
    """

    def __init__(self, mech: Mechanism, counterpart: bool = False):
        """Build the constrained Pinocchio model of ``mech`` (the 6RSS with ``counterpart``)."""
        self.mech = mech
        self.counterpart = counterpart
        self.model = PinocchioRAPM.from_mechanism(mech)
        self.cm = self.model.free if counterpart else self.model.rapm
        self.n = 6 if counterpart else 4
        self.crank_v = self.model.crank_v
        self.max_residual = 0.0  # largest position residual seen after completion (m)
        self._last = (
            None  # (key, q, v): the controller, the HKP record and RK4's first stage share a state
        )

    def complete(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tree configuration and velocity closing every constraint (the last one is reused).

        Args:
            x: task position ``(n,)`` (m, rad).
            xd: task velocity ``(n,)``.

        Returns:
            ``q (nq,)`` and ``v (nv,)`` of the Pinocchio tree.

        Raises:
            WorkspaceError: the state is outside the workspace (names the chain).
        """
        key = (np.asarray(x, float).tobytes(), np.asarray(xd, float).tobytes())
        if self._last is not None and self._last[0] == key:
            return self._last[1], self._last[2]
        seed = self.model.seed_configuration(x[None], counterpart=self.counterpart)[0]
        if not np.all(np.isfinite(seed)):
            kinematics.chain_kinematics(
                self.mech, kinematics.ee_motion(self.mech, x[None], counterpart=self.counterpart)
            )  # names the chain
            raise WorkspaceError(f"the simulated state {x.tolist()} left the workspace")
        st = self.cm.complete_state(seed, xd, np.zeros(self.n))
        self.max_residual = max(self.max_residual, st.residuals["position"])
        self._last = (key, st.q, st.v)
        return st.q, st.v

    def acceleration(
        self, x: np.ndarray, xd: np.ndarray, tau: ArrayLike, bite_force: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """Task accelerations and constraint forces for crank torques ``tau`` (KKT system).

        Args:
            x: task position ``(n,)`` (m, rad).
            xd: task velocity ``(n,)``.
            tau: crank torques ``(6,)`` (N*m), before motor friction.
            bite_force: force of the food on the mandible ``(3,)`` (N, in ``{S}``).

        Returns:
            ``xdd (n,)`` and the constraint forces ``lam`` (one per constraint row; for the
            RAPM the last two are the HKP normal forces ``N`` (N)).

        Raises:
            WorkspaceError: the state is outside the workspace.
            SingularDynamicsError: the HKP friction makes the normal forces ambiguous.
        """
        q, v = self.complete(x, xd)
        mech = self.mech
        forces = [(self.model.bite_frame, np.asarray(bite_force, float))]
        tau = np.asarray(tau, float)
        if mech.has_friction:
            tau = tau - self.motor_friction(v[self.crank_v])
        a, lam = self.cm.forward_dynamics(q, v, tau, forces)
        mu = mech.hkp.friction
        if self.counterpart or mu == 0.0:
            return a[self.cm.task_v], lam
        u = self.slip_directions(q, v)
        unit = [
            self.cm.forward_dynamics(q, v, tau, forces + [(frame, -u[k])])
            for k, frame in enumerate(self.model.condyle_frames)
        ]
        dA = np.stack([ak - a for ak, _ in unit], axis=1)  # per unit force -u_k
        dL = np.stack([lk - lam for _, lk in unit], axis=1)
        N = _coupled_normal_forces(lam[-2:], mu * dL[-2:])
        a = a + mu * dA @ np.abs(N)
        lam = lam + mu * dL @ np.abs(N)
        lam[-2:] = N  # equal to rounding; exact on the returned forces
        return a[self.cm.task_v], lam

    def motor_friction(self, theta_d: np.ndarray) -> np.ndarray:
        """Motor friction ``b theta_d + c tanh(theta_d / w)`` (``friction``, issue 16).

        Args:
            theta_d: crank rates ``(6,)`` (rad/s).

        Returns:
            The friction torques ``(6,)`` (N*m) that oppose the motors.
        """
        mech, out = self.mech, np.empty(6)
        friction.motor_friction_torque(
            np.ascontiguousarray(theta_d, dtype=float),
            np.ascontiguousarray(mech.viscous_friction, dtype=float),
            np.ascontiguousarray(mech.coulomb_friction, dtype=float),
            np.ascontiguousarray(mech.coulomb_velocity, dtype=float),
            out,
        )
        return out

    def slip_directions(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Regularised slip directions of the two condyles (Pinocchio frame velocities).

        Args:
            q: tree configuration ``(nq,)``.
            v: tree velocity ``(nv,)``.

        Returns:
            ``u (2, 3)``: the condyle velocities ``v_k`` over ``sqrt(|v_k|^2 + v_s^2)``.
        """
        model, data = self.cm.model, self.cm.data
        pin.forwardKinematics(model, data, q, v)
        u = np.empty((2, 3))
        for k, frame in enumerate(self.model.condyle_frames):
            vk = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
            friction.slip_direction(np.ascontiguousarray(vk), self.mech.hkp.friction_velocity, u[k])
        return u

    def friction_record(self, x: np.ndarray, xd: np.ndarray, hkp_force: np.ndarray) -> np.ndarray:
        """Friction powers and forces at a task state.

        Args:
            x: task position ``(n,)`` (m, rad).
            xd: task velocity ``(n,)``.
            hkp_force: the plane forces ``N (2,)`` (N) at this state.

        Returns:
            ``(5,)``: the powers (W, >= 0) dissipated at the left and right HKP,
            ``mu |N_k| u_k . v_k``, and in the motors, ``sum_i b_i theta_d_i^2 + c_i theta_d_i
            tanh(theta_d_i / w_i)``, then the tangential force magnitudes ``|T_L|, |T_R|`` (N).
        """
        q, v = self.complete(x, xd)
        theta_d = v[self.crank_v]
        out = np.zeros(5)
        mech = self.mech
        out[2] = friction.motor_friction_power(
            np.ascontiguousarray(theta_d, dtype=float),
            *(
                np.ascontiguousarray(c, dtype=float)
                for c in (mech.viscous_friction, mech.coulomb_friction, mech.coulomb_velocity)
            ),
        )
        mu = self.mech.hkp.friction
        if self.counterpart or mu == 0.0:
            return out
        model, data = self.cm.model, self.cm.data
        u = self.slip_directions(q, v)
        for k, frame in enumerate(self.model.condyle_frames):
            vk = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
            out[k] = mu * abs(float(hkp_force[k])) * float(u[k] @ vk)
            out[3 + k] = mu * abs(float(hkp_force[k])) * float(np.linalg.norm(u[k]))
        return out

    def dissipated_power(self, x: np.ndarray, xd: np.ndarray, hkp_force: np.ndarray) -> float:
        """All the friction power of ``friction_record``.

        Args:
            x: task position ``(n,)`` (m, rad).
            xd: task velocity ``(n,)``.
            hkp_force: the plane forces ``N (2,)`` (N).

        Returns:
            The dissipated power (W, >= 0).
        """
        return float(self.friction_record(x, xd, hkp_force)[:3].sum())

    def crank_state(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Crank angles and rates at a task state (what the encoders see).

        Args:
            x: task position ``(n,)`` (m, rad).
            xd: task velocity ``(n,)``.

        Returns:
            ``theta (6,)`` (rad) and ``theta_d (6,)`` (rad/s).
        """
        q, v = self.complete(x, xd)
        crank_q = [self.model._q_index[f"{c.name}_crank"] for c in self.mech.chains]
        return q[crank_q], v[self.crank_v]

    def energy(self, x: np.ndarray, xd: np.ndarray) -> tuple[float, float]:
        """Energy of the tree at a task state.

        Args:
            x: task position ``(n,)`` (m, rad).
            xd: task velocity ``(n,)``.

        Returns:
            The kinetic ``1/2 v^T M v`` and potential energy (J).
        """
        q, v = self.complete(x, xd)
        model, data = self.cm.model, self.cm.data
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        return 0.5 * v @ M @ v, pin.computePotentialEnergy(model, data, q)


def _coupled_normal_forces(N0: np.ndarray, D: np.ndarray) -> np.ndarray:
    """The exact solution ``N (2,)`` of ``N = N0 + D |N|`` (``D (2, 2)``: ``mu`` included).

    On the sign quadrant ``s`` the equation is linear, ``(I - D diag(s)) N = N0``; the answer is
    the solution that has its quadrant's signs (searched from the signs of ``N0``). With
    ``|D|_inf < 1`` the map ``N -> N0 + D |N|`` is a contraction, so exactly one exists.

    Raises:
        SingularDynamicsError: ``|D|_inf >= 1`` (friction too large for a unique solution).
    """
    if not np.abs(D).sum(axis=1).max() < 1.0:  # friction.coupled_normal_forces refuses it too
        raise SingularDynamicsError(
            f"simulation plant: the HKP friction makes the normal forces ambiguous "
            f"(mu |dN/dT|_inf = {np.abs(D).sum(axis=1).max():.3g} >= 1); lower hkp.friction"
        )
    N = np.empty(2)
    friction.coupled_normal_forces(
        np.ascontiguousarray(N0, dtype=float), np.ascontiguousarray(D, dtype=float), N
    )
    return N


class LeanPlant:
    """Forward dynamics of the RAPM from the compiled DeNOC.

    Kernel ``kernels.online.forward_dynamics``: ``J_theta1^T tau = M(q) qdd + b(q, qd)`` in the
    four task coordinates, ``M`` and ``b`` from the inverse dynamics at probe accelerations; the
    loops are closed by construction (closed-form inverse kinematics). About 100x faster than
    ``Plant``, which stays the independent check (tests compare the two). RAPM only.

    With friction (issue 25): ``kernels.plant.forward_dynamics_friction``, the HKP Coulomb and
    motor friction of ``Plant`` (the same model, the same exact sign-quadrant solve of
    ``N = N0 + mu D |N|`` and its uniqueness check) on the DeNOC.

    Args:
        mech: the simulated robot.

    Attributes:
        n: the number of task coordinates (4).
        max_residual: the largest loop residual of the crank states handed out so far (m).

    """

    counterpart = False
    n = 4

    def __init__(self, mech: Mechanism):
        """Pack the parameters of ``mech`` and allocate the kernel's workspace."""
        self.mech = mech
        self._friction = mech.has_friction
        self._packed = pack(mech)
        self._opts = np.zeros(kernel.N_OPT)
        self._opts[kernel.OPT_COND_LIMIT] = kinematics.COND_LIMIT
        self._work = kernel.new_workspace(
            self._packed.P, self._packed.C, self._opts, np.zeros(6, dtype=np.int64)
        )
        self.max_residual = 0.0  # largest loop residual of the crank states handed out (m)

    def acceleration(
        self, x: ArrayLike, xd: ArrayLike, tau: ArrayLike, bite_force: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """Task accelerations and HKP normal forces for crank torques ``tau``.

        Args:
            x: task pose ``q_EE (4,)`` (m, rad).
            xd: its rate ``(4,)``.
            tau: crank torques ``(6,)`` (N*m).
            bite_force: force of the food on the mandible ``(3,)`` (N, in ``{S}``).

        Returns:
            ``qdd (4,)`` and the HKP normal forces ``N (2,)`` (N).

        Raises:
            WorkspaceError: the state is outside the workspace (names the chain).
            SingularDynamicsError: the HKP friction makes the normal forces ambiguous.
        """
        x, xd = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(xd, dtype=float)
        xdd, lam = np.empty(4), np.empty(2)
        tau = np.ascontiguousarray(tau, dtype=float)
        bite_force = np.ascontiguousarray(bite_force, dtype=float)
        if self._friction:
            status = plant_kernel.forward_dynamics_friction(
                self._work, x, xd, tau, bite_force, xdd, lam
            )
            if status == plant_kernel.FRICTION_AMBIGUOUS:
                D = self._work.arrays["plant_D"]
                raise SingularDynamicsError(
                    f"lean simulation plant: the HKP friction makes the normal forces ambiguous "
                    f"(mu |dN/dT|_inf = {np.abs(D).sum(axis=1).max():.3g} >= 1); lower "
                    f"hkp.friction"
                )
        else:
            status = kernel.forward_dynamics(self._work, x, xd, tau, bite_force, xdd, lam)
        if status != kernel.OK:
            self._left_workspace(x)
        return xdd, lam

    def friction_record(self, x: ArrayLike, xd: ArrayLike, hkp_force: ArrayLike) -> np.ndarray:
        """Friction powers and forces at a task state (as ``Plant.friction_record``).

        Args:
            x: task pose ``q_EE (4,)`` (m, rad).
            xd: its rate ``(4,)``.
            hkp_force: the plane forces ``N (2,)`` (N) at this state.

        Returns:
            ``(5,)``: the powers (W, >= 0) dissipated at the left and right HKP and in the
            motors, then the tangential force magnitudes ``|T_L|, |T_R|`` (N).

        Raises:
            WorkspaceError: the state is outside the workspace (names the chain).
        """
        out = np.empty(5)
        res = plant_kernel.friction_record(
            self._work,
            np.ascontiguousarray(x, dtype=float),
            np.ascontiguousarray(xd, dtype=float),
            np.ascontiguousarray(hkp_force, dtype=float),
            out,
        )
        if not res <= 1e-9:
            self._left_workspace(x)
        return out

    def crank_state(self, x: ArrayLike, xd: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Crank angles and rates at a task state (closed-form IK, Eq. 25).

        Args:
            x: task pose ``q_EE (4,)`` (m, rad).
            xd: its rate ``(4,)``.

        Returns:
            ``theta (6,)`` (rad) and ``theta_d (6,)`` (rad/s).

        Raises:
            WorkspaceError: the state is outside the workspace (names the chain).
        """
        theta, theta_d = np.empty(6), np.empty(6)
        res = kernel.crank_state(
            self._work,
            np.ascontiguousarray(x, dtype=float),
            np.ascontiguousarray(xd, dtype=float),
            theta,
            theta_d,
        )
        if not res <= 1e-9:
            self._left_workspace(x)
        self.max_residual = max(self.max_residual, res)
        return theta, theta_d

    def _left_workspace(self, x):
        kinematics.chain_kinematics(
            self.mech, kinematics.ee_motion(self.mech, np.asarray(x, float)[None])
        )  # names the chain
        raise WorkspaceError(f"the simulated state {np.asarray(x).tolist()} left the workspace")


@dataclass(frozen=True)
class Encoders:
    """Crank encoders: quantisation ``2 pi / 2^bits`` and Gaussian noise ``sigma`` (rad)."""

    bits: int | None = 17
    sigma: float = 0.0
    seed: int = 0

    def sampler(self) -> Callable[[np.ndarray], np.ndarray]:
        """A seeded reader of these encoders.

        Returns:
            ``measure(theta) -> readings``: quantised, noisy readings (rad) of the crank angles
            ``theta (6,)``.
        """
        rng = np.random.default_rng(self.seed)
        quantum = None if self.bits is None else 2 * np.pi / 2**self.bits

        def measure(theta):
            th = theta + (self.sigma * rng.standard_normal(theta.shape) if self.sigma else 0.0)
            return th if quantum is None else np.round(th / quantum) * quantum

        return measure


@dataclass
class ComputedTorque:
    """Computed torque in the joint space: ``theta_dd_cmd = theta_dd_ref + Kd e_d + Kp e``.

    The command is mapped to the task through ``J_theta1`` and solved with the (possibly wrong)
    model ``mech`` (``OnlineInverseDynamics``).

    Attributes:
        mech: the controller's model.
        kp: position gain (1/s^2).
        kd: rate gain (1/s).
        distribution: torque distribution (``rapm_pin.distribution``).
        distribution_options: its options.
        hold: control period (s): the model is evaluated mid-period (see ``__call__``).
        name: the label of the reports.
    """

    mech: Mechanism
    kp: float = (2 * np.pi * 15) ** 2
    kd: float = 2 * 2 * np.pi * 15
    distribution: str = "min-norm"
    distribution_options: dict = field(default_factory=dict)
    hold: float = 1e-3
    name: str = "computed torque"

    def __post_init__(self):
        """Build the online inverse dynamics of the model ``mech``."""
        self.online = OnlineInverseDynamics(
            self.mech,
            distribution=self.distribution,
            distribution_options=self.distribution_options,
        )

    def __call__(
        self,
        th: np.ndarray,
        thd: np.ndarray,
        th_ref: np.ndarray,
        thd_ref: np.ndarray,
        thdd_ref: np.ndarray,
        f: np.ndarray,
    ) -> np.ndarray:
        """Crank torques from measured and reference crank states and the bite force.

        Args:
            th: measured crank angles ``(6,)`` (rad).
            thd: estimated crank rates ``(6,)`` (rad/s).
            th_ref: reference crank angles ``(6,)`` (rad).
            thd_ref: reference crank rates ``(6,)`` (rad/s).
            thdd_ref: reference crank accelerations ``(6,)`` (rad/s^2), feed-forward.
            f: bite force ``(3,)`` (N, in ``{S}``).

        Returns:
            The crank torques ``(6,)`` (N*m).

        Raises:
            WorkspaceError: the model's inverse dynamics fails at the predicted state.
        """
        cmd = thdd_ref + self.kd * (thd_ref - thd) + self.kp * (th_ref - th)
        # the torque is held for one period: evaluate the model at the period's middle (state
        # predicted with the commanded acceleration), so the hold applies the mean torque
        h = 0.5 * self.hold
        th, thd = th + h * thd + 0.5 * h * h * cmd, thd + h * cmd
        return self.online(th, thd, cmd, f).tau


@dataclass
class PDOnly:
    """Independent joint PD: ``tau = Kp e + Kd e_d`` (no model)."""

    kp: float = 5.0  # N*m/rad; 10 already destabilises the loop at 1 kHz with the filtered rates
    kd: float = 0.02  # N*m*s/rad
    name: str = "PD only"

    def __call__(
        self,
        th: np.ndarray,
        thd: np.ndarray,
        th_ref: np.ndarray,
        thd_ref: np.ndarray,
        thdd_ref: np.ndarray,
        f: np.ndarray,
    ) -> np.ndarray:
        """Crank torques from the crank errors (``thdd_ref`` and ``f`` are unused).

        Args:
            th: measured crank angles ``(6,)`` (rad).
            thd: estimated crank rates ``(6,)`` (rad/s).
            th_ref: reference crank angles ``(6,)`` (rad).
            thd_ref: reference crank rates ``(6,)`` (rad/s).
            thdd_ref: reference crank accelerations ``(6,)`` (rad/s^2), feed-forward.
            f: bite force ``(3,)`` (N, in ``{S}``).

        Returns:
            The crank torques ``(6,)`` (N*m).
        """
        return self.kp * (th_ref - th) + self.kd * (thd_ref - thd)


@dataclass(frozen=True)
class SimulationResult:
    """A simulated run of ``N`` control periods beside its reference (SI units).

    Attributes:
        t: ``(N,)`` sample times (s).
        x: ``(N, n)`` simulated task motion (m, rad).
        x_ref: ``(N, n)`` the reference.
        tau: ``(N, 6)`` applied crank torques (N*m).
        hkp_force: ``(N, 2)`` HKP normal forces (N), None for the 6RSS.
        incisor: ``(N, 3)`` simulated incisor path (m, in ``{S}``).
        incisor_ref: ``(N, 3)`` the reference's.
        max_constraint_residual: largest loop-closure residual of the run (m).
        controller: the controller's name.
        friction: ``(N, 5)`` with friction (``Plant.friction_record`` at each period's start),
            else None.
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    tau: np.ndarray
    hkp_force: np.ndarray | None
    incisor: np.ndarray
    incisor_ref: np.ndarray
    max_constraint_residual: float
    controller: str
    friction: np.ndarray | None = None

    def tracking(self) -> dict:
        """Tracking errors of the run.

        Returns:
            ``q_rms``, ``q_max`` (per task coordinate, m or rad) and ``incisor_rms_m``,
            ``incisor_max_m`` (the incisor position error, m).
        """
        e = self.x - self.x_ref
        ei = np.linalg.norm(self.incisor - self.incisor_ref, axis=1)
        return {
            "q_rms": np.sqrt(np.mean(e**2, axis=0)).tolist(),
            "q_max": np.max(np.abs(e), axis=0).tolist(),
            "incisor_rms_m": float(np.sqrt(np.mean(ei**2))),
            "incisor_max_m": float(np.max(ei)),
        }


def simulate(
    plant: Plant | LeanPlant,
    controller: Controller | None,
    reference: Trajectory,
    *,
    dt: float = 1e-3,
    encoders: Encoders | None = None,
    velocity_cutoff: float | None = 40.0,
    x0: ArrayLike | None = None,
    xd0: ArrayLike | None = None,
    progress: Callable[[int, int], None] | None = None,
    reference_at: Callable[[np.ndarray], Trajectory] | None = None,
) -> SimulationResult:
    """Track ``reference`` (a ``Trajectory``) at ``1/dt`` Hz.

    Each period: measure the cranks, command torques, integrate one period (``rk4_step``, torques
    held). Joint rates come from differenced encoder angles, low-pass filtered at
    ``velocity_cutoff`` Hz (first order). ``controller=None`` replays the motion open loop with
    the exact inverse-dynamics torques of the plant's own mechanism at every RK4 stage.

    Args:
        plant: ``Plant`` or ``LeanPlant``.
        controller: ``controller(th, thd, th_ref, thd_ref, thdd_ref, f) -> tau (6,)`` (e.g.
            ``ComputedTorque``, ``PDOnly``), or None for the open-loop replay.
        reference: the ``Trajectory`` to track, ``N`` samples.
        dt: the control period (s), used for the rate filter.
        encoders: crank encoders (default: ideal sensing, exact rates).
        velocity_cutoff: the rate filter's cut-off (Hz); None: the raw differences (no filter).
        x0: initial task position (default the reference's first).
        xd0: initial task velocity (default the reference's first).
        progress: ``progress(done, total)``, called every 100 periods.
        reference_at: ``reference_at(t (k,)) -> Trajectory``, the motion between samples
            (needed by the open-loop replay).

    Returns:
        A ``SimulationResult`` of ``N`` periods.

    Raises:
        ValueError: an open-loop replay without ``reference_at``.
        WorkspaceError: the reference, or the simulated state, leaves the workspace.
    """
    if controller is None and reference_at is None:
        raise ValueError("open-loop replay needs reference_at(t), the motion between samples")

    mech = plant.mech
    t = reference.t
    N = t.size
    ref_sol = inverse_dynamics(mech, reference, counterpart=plant.counterpart)
    if plant.counterpart:
        motion = kinematics.ee_motion(mech, reference.q, reference.qd, reference.qdd)
        x_ref, xd_ref = motion.x6, motion.x6_d
    else:
        x_ref, xd_ref = reference.q, reference.qd
    x = np.array(x_ref[0] if x0 is None else x0, float)
    xd = np.array(xd_ref[0] if xd0 is None else xd0, float)
    measure = (encoders or Encoders(bits=None)).sampler()
    X = np.empty((N, plant.n))
    TAU = np.zeros((N, 6))
    HKP = np.zeros((N, 2)) if not plant.counterpart else None
    FRICTION = np.zeros((N, 5)) if mech.has_friction else None
    alpha = 1.0 if velocity_cutoff is None else 1.0 - np.exp(-2 * np.pi * velocity_cutoff * dt)
    th_prev, thd_est = None, None
    for k in range(N):
        X[k] = x
        f = reference.bite_force[k]
        if controller is None:
            tau = ref_sol.tau[k]
        else:
            th_true, thd_true = plant.crank_state(x, xd)
            th = measure(th_true)
            if encoders is None:
                thd_est = thd_true  # ideal sensing: exact rates
            elif th_prev is None:
                thd_est = ref_sol.theta_d[k].copy()
            else:
                thd_est = thd_est + alpha * ((th - th_prev) / dt - thd_est)
            th_prev = th
            # feed-forward at the middle of the hold period: the zero-order hold then applies the
            # period's mean torque to second order (errors use the reference at the sample time)
            thdd_mid = 0.5 * (ref_sol.theta_dd[k] + ref_sol.theta_dd[min(k + 1, N - 1)])
            tau = controller(th, thd_est, ref_sol.theta[k], ref_sol.theta_d[k], thdd_mid, f)
        TAU[k] = tau
        xdd0 = None
        if HKP is not None:
            xdd0, lam = plant.acceleration(x, xd, tau, f)
            HKP[k] = lam[-2:]
        if FRICTION is not None:
            FRICTION[k] = plant.friction_record(x, xd, HKP[k] if HKP is not None else np.zeros(2))
        if k + 1 < N:
            h = t[k + 1] - t[k]
            if controller is None:  # exact feed-forward at every RK4 stage time
                x, xd = _rk4_replay(plant, x, xd, t[k], h, reference_at)
            else:
                x, xd = rk4_step(
                    lambda y, yd, _t: plant.acceleration(y, yd, tau, f)[0], x, xd, t[k], h, xdd0
                )
        if progress is not None and (k + 1) % 100 == 0:
            progress(k + 1, N)
    if plant.counterpart:
        inc = kinematics.point_position(
            kinematics.ee_motion(mech, X, counterpart=True), mech.end_effector.incisor
        )
        inc_ref = kinematics.point_position(
            kinematics.ee_motion(mech, x_ref, counterpart=True), mech.end_effector.incisor
        )
    else:
        inc = kinematics.incisor_position(mech, X)
        inc_ref = kinematics.incisor_position(mech, x_ref)
    name = "open loop" if controller is None else controller.name
    return SimulationResult(t, X, x_ref, TAU, HKP, inc, inc_ref, plant.max_residual, name, FRICTION)


def _rk4_replay(plant, x, xd, t0, h, ref_at):
    """RK4 with the torques of the reference motion at each stage time (open-loop replay)."""

    def acceleration(y, yd, t):
        ref = ref_at(np.array([t]))
        tau = inverse_dynamics(plant.mech, ref, counterpart=plant.counterpart).tau[0]
        return plant.acceleration(y, yd, tau, ref.bite_force[0])[0]

    return rk4_step(acceleration, x, xd, t0, h)


def with_model_error(mech: Mechanism, mass: float = 0.0) -> Mechanism:
    """A model with a wrong mandible (the computed-torque controller's model error).

    Args:
        mech: the true mechanism.
        mass: the relative error (``0.1``: 10 % heavier).

    Returns:
        A copy of ``mech`` whose mandible mass and inertia are scaled by ``1 + mass``.
    """
    ee = mech.end_effector
    scaled = replace(ee, mass=ee.mass * (1 + mass), com_inertia=ee.com_inertia * (1 + mass))
    return replace(mech, end_effector=scaled, source=f"{mech.source} (mandible mass {mass:+.0%})")


@dataclass(frozen=True)
class Gains:
    """The gains of ``run_chew``'s controllers (``rapm simulate --kp --kd --pd-kp --pd-kd``).

    Attributes:
        kp: computed torque's position gain (1/s^2); default ``(2 pi 15 Hz)^2``.
        kd: computed torque's rate gain (1/s); default ``2 * 2 pi 15 Hz`` (critically damped).
        pd_kp: PD only's position gain (N*m/rad).
        pd_kd: PD only's rate gain (N*m*s/rad).

    Raises:
        OptionError: a gain that is not a finite number >= 0.
    """

    kp: float = ComputedTorque.kp
    kd: float = ComputedTorque.kd
    pd_kp: float = PDOnly.kp
    pd_kd: float = PDOnly.kd

    def __post_init__(self):
        """Refuse negative or non-finite gains."""
        for name in ("kp", "kd", "pd_kp", "pd_kd"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise OptionError(f"gain {name} must be a finite number >= 0, got {v!r}")

    def as_dict(self) -> dict:
        """The gains by name (JSON-ready).

        Returns:
            ``{"computed-torque": {"kp", "kd"}, "pd": {"kp", "kd"}}``.
        """
        return {
            "computed-torque": {"kp": float(self.kp), "kd": float(self.kd)},
            "pd": {"kp": float(self.pd_kp), "kd": float(self.pd_kd)},
        }


def reference_window(reference: Trajectory, duration: float | None) -> Trajectory:
    """The first ``duration`` seconds of ``reference`` (``rapm simulate --duration``).

    Args:
        reference: the trajectory.
        duration: seconds from its first sample (> 0), or None for all of it.

    Returns:
        The samples with ``t <= t[0] + duration`` (at least two).

    Raises:
        OptionError: ``duration`` is not positive or reaches past the trajectory's end (a
            simulation never runs shorter than asked without saying so).
    """
    if duration is None:
        return reference
    if not (np.isfinite(duration) and duration > 0):
        raise OptionError(f"duration must be a positive number of seconds, got {duration!r}")
    length = float(reference.t[-1] - reference.t[0])
    step = float(np.median(np.diff(reference.t))) if reference.n_samples > 1 else 0.0
    if duration > length + 0.5 * step:
        raise OptionError(
            f"--duration {duration:g} s is past the end of {reference.source} "
            f"({length:g} s long): give at most {length:g} s"
        )
    n = int(np.searchsorted(reference.t, reference.t[0] + duration, side="right"))
    return reference.slice(0, max(n, 2))


#: The controllers ``run_chew`` can compare, by the names the CLI and the reports use.
CONTROLLERS = ("computed-torque", "pd")
#: The plants: ``auto`` is the lean one (with or without friction, issue 25); the Pinocchio one
#: is the independent check.
PLANTS = ("auto", "lean", "pinocchio")


def plant_name(mech: Mechanism, plant: str = "auto") -> str:
    """The plant ``run_chew`` uses.

    Args:
        mech: the simulated robot.
        plant: one of ``PLANTS``.

    Returns:
        ``"lean"`` or ``"pinocchio"`` (``auto``: the lean plant, which models friction too).

    Raises:
        OptionError: an unknown plant.
    """
    if plant not in PLANTS:
        raise OptionError(f"unknown plant {plant!r}; choose one of {', '.join(PLANTS)}")
    if plant == "auto":
        return "lean"
    return plant


def run_chew(
    mech: Mechanism,
    reference: Trajectory,
    *,
    controllers: tuple[str, ...] = CONTROLLERS,
    plant: str = "auto",
    model_error: float = 0.0,
    encoders: Encoders | None = None,
    distribution: str = "min-norm",
    distribution_options: dict | None = None,
    progress: Callable[[str], Callable[[int, int], None] | None] | None = None,
    gains: Gains | None = None,
    velocity_cutoff: float | None = 40.0,
) -> dict[str, SimulationResult]:
    """Closed-loop runs of ``reference`` on ``mech``, one per controller (``rapm simulate``).

    Args:
        mech: the robot (the plant).
        reference: a uniformly sampled ``Trajectory``; its step is the control period.
        controllers: names from ``CONTROLLERS``.
        plant: ``"lean"`` (``LeanPlant``), ``"pinocchio"`` (``Plant``) or ``"auto"``
            (``plant_name``).
        model_error: relative mandible mass error of the computed-torque controller's model.
        encoders: crank encoders (default: ideal sensing).
        distribution: torque distribution of the computed-torque controller.
        distribution_options: its options.
        progress: ``progress(name)`` returns the ``simulate`` progress callback of a controller.
        gains: the controllers' gains (default ``Gains()``: 15 Hz critically damped computed
            torque, the PD's 5 N*m/rad and 0.02 N*m*s/rad).
        velocity_cutoff: the encoder-rate filter (Hz), None: raw differences.

    Returns:
        Controller name -> ``SimulationResult``.

    Raises:
        TrajectoryError: fewer than two samples, or a non-uniform time step.
    """
    gains = gains or Gains()
    if reference.n_samples < 2:
        raise TrajectoryError(
            f"{reference.source}: simulate needs at least 2 samples (the control period), "
            f"got {reference.n_samples}"
        )
    dt = float(np.median(np.diff(reference.t)))
    if not np.allclose(np.diff(reference.t), dt, rtol=1e-6, atol=1e-12):
        raise TrajectoryError(
            f"{reference.source}: simulate needs a uniformly sampled trajectory "
            "(the control period)"
        )
    model = with_model_error(mech, model_error) if model_error else mech
    the_plant = LeanPlant(mech) if plant_name(mech, plant) == "lean" else Plant(mech)
    make = {
        "computed-torque": lambda: ComputedTorque(
            model,
            distribution=distribution,
            distribution_options=dict(distribution_options or {}),
            hold=dt,
            kp=gains.kp,
            kd=gains.kd,
        ),
        "pd": lambda: PDOnly(kp=gains.pd_kp, kd=gains.pd_kd),
    }
    return {
        name: simulate(
            the_plant,
            make[name](),
            reference,
            dt=dt,
            encoders=encoders,
            velocity_cutoff=velocity_cutoff,
            progress=None if progress is None else progress(name),
        )
        for name in controllers
    }
