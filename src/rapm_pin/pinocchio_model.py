"""The RAPM as a Pinocchio model: URDF tree, six loop closures at ``M_i`` and two HKP planes.

The loops are ``RigidConstraintModel(CONTACT_3D, LOCAL_WORLD_ALIGNED)`` between the coupler tip
(joint ``<name>_u2``) and the point ``M_i`` of the mandible (joint ``RZ``); the HKPs are bilateral
plane contacts of the condyle frames (the slot holds the ball both ways). The task joints are
``PX, PY, RX, RY`` (Eq. 6) for the RAPM and ``PX..RZ`` for the 6RSS counterpart.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import friction, kinematics
from .closed_loop import ConstrainedModel, PlaneContact
from .distribution import STRATEGIES
from .errors import WorkspaceError
from .kernels import batch
from .mechanism import Mechanism
from .urdf import EE_JOINTS, reference_urdf_path, urdf_string

RAPM_TASK = ("PX", "PY", "RX", "RY")
#: Largest loop/plane residual (m) accepted from the state completion.
POSITION_TOL = 1e-12


def build_model(mech: Mechanism, urdf_path: str | Path | None = None) -> pin.Model:
    """Build the ``pin.Model`` of the tree, with the mechanism's gravity.

    From ``urdf_path``, the checked-in reference URDF when ``mech`` generates exactly that file,
    or else the URDF generated from ``mech``.
    """
    if urdf_path is not None:
        model = pin.buildModelFromUrdf(str(urdf_path))
    else:
        text = urdf_string(mech)
        ref = reference_urdf_path()
        model = (
            pin.buildModelFromUrdf(str(ref))
            if ref.is_file() and ref.read_text() == text
            else pin.buildModelFromXML(text)
        )
    model.gravity.linear = np.asarray(
        mech.gravity, float
    )  # URDF has no gravity; the mechanism file does
    return model


@dataclass(frozen=True)
class PinocchioResult:
    """Inverse dynamics of ``N`` samples by the Pinocchio layer: torques, forces and cranks."""

    tau: np.ndarray  # (N, 6)
    hkp_force: np.ndarray | None  # (N, 2)
    loop_forces: np.ndarray  # (N, 6, 3): force of coupler i on the end effector at M_i, {S}
    theta: np.ndarray
    theta_d: np.ndarray
    theta_dd: np.ndarray
    residuals: dict  # max over samples: position, velocity, acceleration, dynamics
    tau_friction: np.ndarray | None = None  # (N, 6): motor friction part of tau (issue 16)
    infeasible: np.ndarray | None = None  # (N,) bool: distribution infeasible (kept min-norm)


class PinocchioRAPM:
    """Constrained Pinocchio models of the RAPM and of its 6RSS counterpart."""

    def __init__(self, mech: Mechanism, model: pin.Model):
        """Close the six loops (3-D contacts) and the two HKP planes on the tree ``model``."""
        self.mech = mech
        self.model = model
        fid = lambda name: model.getFrameId(name, pin.BODY)  # noqa: E731
        loops = []
        for c in mech.chains:
            tip = model.frames[fid(f"{c.name}_M_coupler")]
            on_ee = model.frames[fid(f"{c.name}_M_ee")]
            cm = pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D,
                model,
                tip.parentJoint,
                tip.placement,
                on_ee.parentJoint,
                on_ee.placement,
                pin.LOCAL_WORLD_ALIGNED,
            )
            cm.name = f"loop_{c.name}"
            loops.append(cm)
        n = mech.hkp.normal
        offset = mech.hkp.p2 / np.sqrt(1.0 + mech.hkp.p1**2)  # Z = p1 X + p2  <=>  n . p = offset
        planes = [
            PlaneContact(f"hkp_{side}", fid(f"condyle_{side}"), n, offset) for side in ("L", "R")
        ]
        cranks = [f"{c.name}_crank" for c in mech.chains]
        self.rapm = ConstrainedModel(model, loops, cranks, list(RAPM_TASK), planes)
        self.free = ConstrainedModel(model, loops, cranks, list(EE_JOINTS))
        self.bite_frame = fid("bite_point")
        self.condyle_frames = (fid("condyle_L"), fid("condyle_R"))
        self._q_index = {model.names[j]: model.joints[j].idx_q for j in range(1, model.njoints)}
        self.crank_v = self.rapm.actuated_v

    @classmethod
    def from_mechanism(
        cls, mech: Mechanism, urdf_path: str | Path | None = None
    ) -> "PinocchioRAPM":
        """Constrained models of ``mech`` on its tree (``urdf_path``: see :func:`build_model`)."""
        return cls(mech, build_model(mech, urdf_path))

    def seed_configuration(self, x: np.ndarray, six_dof: bool = False, **checks) -> np.ndarray:
        """Tree configurations ``(N, nq)`` from the closed-form inverse kinematics.

        A Newton seed; the state completion then closes the Pinocchio constraints. ``checks``
        (``check``, ``sample_offset``, ``allow_near_singular``) run the workspace checks on the
        way.
        """
        values = kinematics.tree_joint_values(
            self.mech, x, six_dof=six_dof, **({"check": False} | checks)
        )
        Q = np.zeros((np.atleast_2d(x).shape[0], self.model.nq))
        for name, v in values.items():
            Q[:, self._q_index[name]] = v
        return Q

    def inverse_dynamics(
        self,
        x,
        xd,
        xdd,
        bite_force,
        *,
        counterpart: bool = False,
        sample_offset: int = 0,
        check: bool = True,
        allow_near_singular: bool = False,
        **friction_options,
    ) -> PinocchioResult:
        """Torques, HKP and loop forces along samples of the task motion (``x = q_EE``).

        For the counterpart, ``x`` is the 6-D motion ``x6``. With friction in the mechanism
        (or ``friction_options``: ``weights``, or ``distribution``, ``torque_limit``, ``margin``)
        see :meth:`_inverse_dynamics_with_friction`.
        """
        x, xd, xdd = (np.atleast_2d(np.asarray(a, float)) for a in (x, xd, xdd))
        f = np.atleast_2d(np.asarray(bite_force, float))
        if self.mech.has_friction or friction_options:
            return self._inverse_dynamics_with_friction(
                x,
                xd,
                xdd,
                f,
                counterpart=counterpart,
                sample_offset=sample_offset,
                check=check,
                allow_near_singular=allow_near_singular,
                **friction_options,
            )
        cm = self.free if counterpart else self.rapm
        # the same workspace checks (and messages) as the other methods, on the seed's kinematics
        seeds = self.seed_configuration(
            x,
            six_dof=counterpart,
            check=check,
            allow_near_singular=allow_near_singular,
        )
        tau, lam, Q, V, A, residuals = cm.batch_inverse_dynamics(
            seeds, xd, xdd, [(self.bite_frame, f)]
        )
        _check_closed(cm, Q, residuals, sample_offset)
        crank_q = np.array([self._q_index[f"{c.name}_crank"] for c in self.mech.chains])
        N = x.shape[0]
        loops = -lam[:, : cm.n_rigid_rows].reshape(N, 6, 3)
        hkp = lam[:, cm.n_rigid_rows :] if cm.planes else None
        return PinocchioResult(
            tau, hkp, loops, Q[:, crank_q], V[:, self.crank_v], A[:, self.crank_v], residuals
        )

    def forward_dynamics(self, q, v, tau, bite_force, *, counterpart: bool = False):
        """Tree accelerations and constraint forces for given crank torques (KKT solve)."""
        cm = self.free if counterpart else self.rapm
        return cm.forward_dynamics(q, v, tau, [(self.bite_frame, np.asarray(bite_force, float))])

    def _inverse_dynamics_with_friction(
        self,
        x,
        xd,
        xdd,
        f,
        *,
        counterpart: bool,
        sample_offset: int,
        check: bool,
        allow_near_singular: bool,
        weights=None,
        distribution: str | None = None,
        torque_limit=None,
        margin: float = 0.0,
    ) -> PinocchioResult:
        """The friction model of issue 16 (``rapm_pin.friction``) on the Pinocchio models.

        The RAPM's state is completed by its own model (loops and HKP planes). The torques that
        satisfy the dynamics with the normal forces ``N_k n`` and the tangential forces
        ``T_k = -mu |N_k| u_k`` at the condyle frames are those of the 6RSS model (no planes)
        with these as external forces; they are affine in the forces, so one batch of the 6RSS
        model per unit force gives ``a`` (no condyle force), ``G_k`` (per unit force ``n``) and
        ``H_k`` (per unit force ``-u_k``), ``tau_dyn = a + sum_k (G_k N_k + mu |N_k| H_k)``, and
        likewise the loop forces. ``u_k = v_k / sqrt(|v_k|^2 + v_s^2)`` with ``v_k`` the
        condyle velocity from Pinocchio's frame velocity. The normal forces then come from the
        same exact quadrant search and distribution kernels as DeNOC and Lagrange
        (``friction.min_norm``, ``kernels.batch.distribute_friction``). Motors deliver
        ``tau = tau_dyn + b theta_d + c tanh(theta_d / w)``.
        """
        mech, model = self.mech, self.model
        cm = self.free if counterpart else self.rapm
        seeds = self.seed_configuration(
            x,
            six_dof=counterpart,
            check=check,
            allow_near_singular=allow_near_singular,
        )
        bite = (self.bite_frame, f)
        tau, lam, Q, V, A, residuals = cm.batch_inverse_dynamics(seeds, xd, xdd, [bite])
        _check_closed(cm, Q, residuals, sample_offset)
        S = x.shape[0]
        crank_q = np.array([self._q_index[f"{c.name}_crank"] for c in mech.chains])
        theta_d = V[:, self.crank_v]
        tau_friction = np.empty((S, 6))
        b, c, w = (
            np.ascontiguousarray(v, dtype=float)
            for v in (mech.viscous_friction, mech.coulomb_friction, mech.coulomb_velocity)
        )
        for n in range(S):
            friction.motor_friction_torque(theta_d[n], b, c, w, tau_friction[n])
        infeasible = np.zeros(S, dtype=np.bool_)
        if counterpart:  # no HKPs: only the motors' friction
            loops = -lam[:, : cm.n_rigid_rows].reshape(S, 6, 3)
            out = (tau + tau_friction, None, loops, Q[:, crank_q], theta_d, A[:, self.crank_v])
            return PinocchioResult(*out, residuals, tau_friction, infeasible)
        ee_v = self.free.task_v
        normal = np.asarray(mech.hkp.normal, float)
        u = np.empty((2, S, 3))
        data, v_s = cm.data, mech.hkp.friction_velocity
        for n in range(S):
            pin.forwardKinematics(model, data, Q[n], V[n])
            for k, frame in enumerate(self.condyle_frames):
                v = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
                friction.slip_direction(np.ascontiguousarray(v), v_s, u[k, n])
        # one 6RSS batch: no condyle force, n at L, n at R, -u_L at L, -u_R at R
        zero = np.zeros((S, 3))
        unit = [(zero, zero), (np.tile(normal, (S, 1)), zero), (zero, np.tile(normal, (S, 1)))]
        unit += [(-u[0], zero), (zero, -u[1])]
        forces = [
            (self.bite_frame, np.tile(f, (5, 1))),
            (self.condyle_frames[0], np.concatenate([p[0] for p in unit])),
            (self.condyle_frames[1], np.concatenate([p[1] for p in unit])),
        ]
        rep = lambda X: np.tile(X, (5, 1))  # noqa: E731
        tau5, lam5, _, _, _, res6 = self.free.batch_inverse_dynamics(
            rep(Q), rep(V[:, ee_v]), rep(A[:, ee_v]), forces
        )
        tau5 = tau5.reshape(5, S, 6)
        loop5 = -lam5[:, : self.free.n_rigid_rows].reshape(5, S, 6, 3)
        a = np.ascontiguousarray(tau5[0])
        G = np.ascontiguousarray(np.stack([tau5[1] - a, tau5[2] - a], axis=2))
        H = np.ascontiguousarray(np.stack([tau5[3] - a, tau5[4] - a], axis=2))
        mu = mech.hkp.friction
        tau_dyn, N, quadrant = friction.min_norm(a, G, H, mu, weights)
        tau = tau_dyn + tau_friction
        if distribution not in (None, "min-norm", "weighted"):
            limit = (
                np.zeros(6)
                if torque_limit is None
                else np.broadcast_to(np.asarray(torque_limit, dtype=float), (6,)).copy()
            )
            batch.distribute_friction(
                STRATEGIES.index(distribution),
                limit,
                float(margin),
                a,
                tau_friction,
                G,
                H,
                mu,
                tau,
                tau_dyn,
                N,
                quadrant,
                infeasible,
            )
        loops = loop5[0] + sum(
            (loop5[1 + k] - loop5[0]) * N[:, k, None, None]
            + mu * (loop5[3 + k] - loop5[0]) * np.abs(N[:, k, None, None])
            for k in range(2)
        )
        # the 6RSS batch runs on the completed states: its residuals count as well
        residuals = {k: max(v, res6[k]) for k, v in residuals.items()}
        out = (tau, N, loops, Q[:, crank_q], theta_d, A[:, self.crank_v])
        return PinocchioResult(*out, residuals, tau_friction, infeasible)


def _check_closed(cm: ConstrainedModel, Q: np.ndarray, residuals: dict, sample_offset: int):
    """Raise ``WorkspaceError`` naming the first sample whose constraints do not close."""
    if residuals["position"] > POSITION_TOL:
        n = int(np.argmax([np.max(np.abs(cm.residual(q))) for q in Q]))
        raise WorkspaceError(
            f"sample {n + sample_offset}: all chains: the Pinocchio constraints do not close "
            f"(residual {residuals['position']:.3e} m)",
            n + sample_offset,
        )
