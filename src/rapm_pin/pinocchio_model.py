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

from . import kinematics
from .closed_loop import ConstrainedModel, PlaneContact
from .errors import WorkspaceError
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
    ) -> PinocchioResult:
        """Torques, HKP and loop forces along samples of the task motion (``x = q_EE``).

        For the counterpart, ``x`` is the 6-D motion ``x6``.
        """
        x, xd, xdd = (np.atleast_2d(np.asarray(a, float)) for a in (x, xd, xdd))
        f = np.atleast_2d(np.asarray(bite_force, float))
        cm = self.free if counterpart else self.rapm
        # the same workspace checks (and messages) as the other methods, on the seed's kinematics
        seeds = self.seed_configuration(
            x,
            six_dof=counterpart,
            check=check,
            sample_offset=sample_offset,
            allow_near_singular=allow_near_singular,
        )
        tau, lam, Q, V, A, residuals = cm.batch_inverse_dynamics(
            seeds, xd, xdd, [(self.bite_frame, f)]
        )
        if residuals["position"] > POSITION_TOL:
            n = int(np.argmax([np.max(np.abs(cm.residual(q))) for q in Q]))
            raise WorkspaceError(
                f"sample {n + sample_offset}: all chains: the Pinocchio constraints do not close "
                f"(residual {residuals['position']:.3e} m)",
                n + sample_offset,
            )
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
