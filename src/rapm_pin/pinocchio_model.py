"""The RAPM as a Pinocchio model: URDF tree, six loop closures at ``M_i`` and two HKP planes.

The loops are ``RigidConstraintModel(CONTACT_3D, LOCAL_WORLD_ALIGNED)`` between the coupler tip
(joint ``<name>_u2``) and the point ``M_i`` of the mandible (joint ``RZ``); the HKPs are bilateral
plane contacts of the condyle frames (the slot holds the ball both ways). The task joints are
``PX, PY, RX, RY`` (Eq. 6) for the RAPM and ``PX..RZ`` for the 6RSS counterpart.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import friction, kinematics
from .closed_loop import ConstrainedModel, PlaneContact
from .closed_loop.arguments import point_forces
from .closed_loop.batch import CompletedSamples, complete_samples, solve_samples, sub_samples
from .closed_loop.constraints import SurfaceContact
from .closed_loop.rank import single_blas_thread
from .distribution import (
    distribute,
    distribute_with_friction,
    null_space_basis,
)
from .errors import ConstraintModelError, NearSingularWarning, SampleError, WorkspaceError
from .kernels import batch
from .kernels.params import pack
from .kinematics import workspace
from .mechanism import Mechanism
from .methods import ChunkSolver, MethodResult
from .urdf import EE_JOINTS, reference_urdf_path, urdf_string

RAPM_TASK = ("PX", "PY", "RX", "RY")
#: rank tolerance of the RAPM's constrained models (exact geometry; the generic default is 1e-5)
EXACT_RANK_RTOL = 1e-9
#: Largest loop/plane residual (m) accepted from the state completion.
POSITION_TOL = 1e-12
#: Samples per block of :meth:`PinocchioRAPM.inverse_dynamics`: a longer chunk is solved block by
#: block (the same numbers; the batch's temporaries of ~500 samples stay in cache: ~10 % faster
#: than one block of the solve layer's 2000)
BLOCK_SAMPLES = 500


def build_model(mech: Mechanism, urdf_path: str | Path | None = None) -> pin.Model:
    """Build the ``pin.Model`` of the tree, with the mechanism's gravity.

    From ``urdf_path``, the checked-in reference URDF when ``mech`` generates exactly that file,
    or else the URDF generated from ``mech``.

    Args:
        mech: the mechanism (its gravity; its URDF unless ``urdf_path`` is given).
        urdf_path: a URDF file of the tree, or None.

    Returns:
        The tree model: cranks, couplers (``u1``, ``u2`` joints) and the end effector on the
        joints ``PX..RZ``, gravity ``mech.gravity`` (m/s^2).
    """
    if urdf_path is not None:
        model = pin.buildModelFromUrdf(str(urdf_path))
    else:
        model = _generated_tree(mech).copy()
    model.gravity.linear = np.asarray(
        mech.gravity, float
    )  # URDF has no gravity; the mechanism file does
    return model


#: id(mechanism) -> (a weak reference to it, its tree as parsed): a Mechanism is frozen (its
#: arrays read-only), so its URDF never changes; the text and the parse cost ~4 ms a solve call
_TREES: dict[int, tuple[weakref.ref, pin.Model]] = {}


def _generated_tree(mech: Mechanism) -> pin.Model:
    """The tree of ``mech``'s URDF (the reference file when it is the same text), parsed once.

    The caller copies it (``pin.Model.copy``, ~25 us): the cached model is never handed out.
    """
    key = id(mech)
    entry = _TREES.get(key)
    if entry is None or entry[0]() is not mech:
        text = urdf_string(mech)
        ref = reference_urdf_path()
        model = (
            pin.buildModelFromUrdf(str(ref))
            if ref.is_file() and ref.read_text() == text
            else pin.buildModelFromXML(text)
        )
        entry = (weakref.ref(mech, lambda _: _TREES.pop(key, None)), model)
        _TREES[key] = entry
    return entry[1]


class PinocchioRAPM:
    """Constrained Pinocchio models of the RAPM and of its 6RSS counterpart."""

    def __init__(self, mech: Mechanism, model: pin.Model) -> None:
        """Close the six loops (3-D contacts) and the two HKP planes on the tree ``model``.

        Args:
            mech: the mechanism (chain names, HKP plane ``Z = p1 X + p2``).
            model: its tree (``build_model``), with the frames ``<chain>_M_coupler``,
                ``<chain>_M_ee``, ``condyle_L``, ``condyle_R`` and ``bite_point``.
        """
        self.mech = mech
        self.model = model
        fid = lambda name: model.getFrameId(name, pin.BODY)  # noqa: E731
        loops = loop_constraints(mech, model)
        if mech.hkp.curved:  # issue 26: point-on-surface rows Z - f(X, Y)
            planes = [
                SurfaceContact(f"hkp_{side}", fid(f"condyle_{side}"), c)
                for side, c in zip(("L", "R"), mech.hkp.coefficients)
            ]
        else:
            n = mech.hkp.normal
            offset = mech.hkp.p2 / np.sqrt(1.0 + mech.hkp.p1**2)  # Z = p1 X + p2 <=> n.p = offset
            planes = [
                PlaneContact(f"hkp_{side}", fid(f"condyle_{side}"), n, offset)
                for side in ("L", "R")
            ]
        cranks = [f"{c.name}_crank" for c in mech.chains]
        # The tree is the mechanism file's exact geometry (no CAD rounding to class as dependent):
        # the rank test keeps the tight 1e-9 of before the generic default (1e-5), so the
        # batches' rank certificates hold and no sample falls back to the SVD path.
        self.rapm = ConstrainedModel(
            model, loops, cranks, list(RAPM_TASK), planes, rank_rtol=EXACT_RANK_RTOL
        )
        self._loops, self._cranks = loops, cranks  # the 6RSS model: built on first use
        self.bite_frame = fid("bite_point")
        self.condyle_frames = (fid("condyle_L"), fid("condyle_R"))
        self._q_index = {model.names[j]: model.joints[j].idx_q for j in range(1, model.njoints)}
        self.crank_v = self.rapm.actuated_v

    @functools.cached_property
    def free(self) -> ConstrainedModel:
        """The 6RSS counterpart's constrained model: the six loops, task joints ``PX..RZ``.

        Built on first use (~3 ms: the RAPM's minimum-norm solve never needs it).
        """
        return ConstrainedModel(
            self.model, self._loops, self._cranks, list(EE_JOINTS), rank_rtol=EXACT_RANK_RTOL
        )

    def _condyle_normals(self, x6: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
        """``(S, 2, 3)``: the HKP normals at the condyles of the 6-D poses (a plane's: constant).

        ``R``: the poses' ``(S, 3, 3)`` rotations if known (the chunk's ``ee_motion``).
        """
        hkp = self.mech.hkp
        if not hkp.curved:
            return np.broadcast_to(np.asarray(hkp.normal, float), (x6.shape[0], 2, 3)).copy()
        if R is None:
            R = kinematics.ee_motion(self.mech, x6, counterpart=True).R
        return hkp.normals_at(x6[:, None, :3] + np.einsum("nij,kj->nki", R, hkp.condyles))

    @classmethod
    def from_mechanism(
        cls, mech: Mechanism, urdf_path: str | Path | None = None
    ) -> "PinocchioRAPM":
        """Constrained models of ``mech`` on its tree (``urdf_path``: see :func:`build_model`).

        Args:
            mech: the mechanism.
            urdf_path: a URDF file of the tree, or None (generated from ``mech``).

        Returns:
            The ``PinocchioRAPM`` (tens of ms to build).
        """
        return cls(mech, build_model(mech, urdf_path))

    def seed_configuration(
        self, x: np.ndarray, counterpart: bool = False, **checks: bool
    ) -> np.ndarray:
        """Tree configurations ``(N, nq)`` from the closed-form inverse kinematics.

        A Newton seed; the state completion then closes the Pinocchio constraints. ``checks``
        (``check``, ``allow_near_singular``) run the workspace checks on the way.

        Args:
            x: ``(N, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(N, 6)`` ``x6`` (Eq. 5).
            counterpart: ``x`` is the 6-D motion of the 6RSS.
            **checks: ``check`` and ``allow_near_singular`` of the workspace checks (default:
                no checks).

        Returns:
            ``(N, nq)`` tree configurations (rad, m).

        Raises:
            WorkspaceError: with ``check=True``, a pose outside the workspace.
        """
        return self._seeded(x, counterpart, **({"check": False} | checks), chains=False)[1]

    def _seeded(
        self,
        x: np.ndarray,
        counterpart: bool,
        check: bool,
        allow_near_singular: bool = False,
        motion: kinematics.EEMotion | None = None,
        chains: bool = True,
    ) -> tuple[kinematics.ChainKinematics | None, np.ndarray]:
        """The closed-form chain kinematics of the poses (checked) and the seeds built on them.

        ``motion``: the poses' ``ee_motion`` if already computed (its pose is the same with or
        without the rates: one evaluation per chunk). Without ``chains`` the seeds come from
        one compiled pass that keeps nothing else (``kernels.batch.tree_seeds``; the chain
        kinematics are then None), unless a sample needs a message: then from the path below,
        which names it (the same seeds).
        """
        if motion is None:
            motion = kinematics.ee_motion(self.mech, x, counterpart=counterpart)
        Q = np.zeros((motion.x6.shape[0], self.model.nq))
        if not chains:
            first = batch.tree_seeds(
                *pack(self.mech),
                np.ascontiguousarray(motion.x6),
                np.ascontiguousarray(motion.R),
                np.ascontiguousarray(motion.A),
                check,
                float(workspace.COND_LIMIT),
                self._seed_columns,
                Q,
            )
            if first < 0:
                return None, Q
        if motion.qd is not None:  # the seeds and checks need the poses only, not the rates
            motion = dataclasses.replace(motion, qd=None, qdd=None)
        ck = kinematics.chain_kinematics(
            self.mech, motion, check=check, allow_near_singular=allow_near_singular
        )
        for name, v in kinematics.chain_joint_values(self.mech, ck).items():
            Q[:, self._q_index[name]] = v
        return ck, Q

    @functools.cached_property
    def _seed_columns(self) -> np.ndarray:
        """``(4, 6)`` int64: the ``q`` indices of ``PX..RZ`` and of each chain's crank, u1, u2."""
        names = [list(EE_JOINTS)] + [
            [f"{c.name}_{joint}" for c in self.mech.chains] for joint in ("crank", "u1", "u2")
        ]
        return np.array([[self._q_index[n] for n in row] for row in names], dtype=np.int64)

    def inverse_dynamics(
        self,
        x: ArrayLike,
        xd: ArrayLike,
        xdd: ArrayLike,
        bite_force: ArrayLike,
        *,
        counterpart: bool = False,
        check: bool = True,
        allow_near_singular: bool = False,
        distribution: str = "min-norm",
        weights: ArrayLike | None = None,
        torque_limit: ArrayLike | None = None,
        margin: float = 0.0,
        solver: str = "exact",
    ) -> MethodResult:
        """Torques, HKP and loop forces along samples of the task motion (``x = q_EE``).

        The chunk solver of the method contract (``rapm_pin.methods``, ``prepare``); for the
        counterpart, ``x`` is the 6-D motion ``x6``. The RAPM model (loops and HKP planes) gives
        the minimum-norm torques and its constraint forces. A ``distribution`` other than
        ``min-norm`` moves the torques in the null space of the task equations; the HKP and
        loop forces then change by the RAPM's own constraint rows, ``d lambda = -J_o^-T
        (S^T N2)_o`` per unit null-space coordinate (the 6RSS route of the last release, a
        6RSS batch with a unit normal force at each condyle in turn, agreed to 9e-14 and cost
        3.3 rnea units a sample). With friction in the mechanism see
        :meth:`_inverse_dynamics_with_friction`.

        Args:
            x: ``(n, 4)`` task poses ``q_EE = [X, Y, alpha, beta]`` (m, rad; Eq. 6), or
                ``(n, 6)`` ``x6`` (Eq. 5) for the counterpart.
            xd: their rates (m/s, rad/s), same shape.
            xdd: their accelerations (m/s^2, rad/s^2), same shape.
            bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
            counterpart: the 6RSS on the 6-D motion (no HKP planes).
            check: run the workspace checks (on the closed-form seed's kinematics).
            allow_near_singular: warn instead of raising near singularities.
            distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
            weights: ``weighted``: 6 positive numbers or an SPD ``(6, 6)`` matrix.
            torque_limit: ``(6,)`` or one number (N*m), for ``bounded`` and ``min-hkp-load``.
            margin: HKP margin (N) of ``compressive-hkp``.
            solver: ``"exact"`` or ``"library"`` (``distribution.distribute``).

        Returns:
            ``MethodResult`` with ``loop_forces`` and ``residuals`` (the largest position,
            velocity, acceleration and dynamics residuals of the state completion).

        Raises:
            WorkspaceError: a pose outside the workspace, or constraints that do not close
                (sample index from 0 in the chunk).

        Warns:
            NearSingularWarning: near-singular samples with ``allow_near_singular=True``.
        """
        x, xd, xdd = (np.atleast_2d(np.asarray(a, float)) for a in (x, xd, xdd))
        f = np.atleast_2d(np.asarray(bite_force, float))
        keywords = dict(
            counterpart=counterpart,
            check=check,
            allow_near_singular=allow_near_singular,
            distribution=distribution,
            weights=weights,
            torque_limit=torque_limit,
            margin=margin,
            solver=solver,
        )
        if x.shape[0] > BLOCK_SAMPLES:
            return _by_blocks(self.inverse_dynamics, (x, xd, xdd, f), keywords)
        if self.mech.has_friction:
            return self._inverse_dynamics_with_friction(
                x,
                xd,
                xdd,
                f,
                counterpart=counterpart,
                check=check,
                allow_near_singular=allow_near_singular,
                weights=weights if distribution == "weighted" else None,
                distribution=distribution,
                torque_limit=torque_limit,
                margin=margin,
            )
        cm = self.free if counterpart else self.rapm
        # the same workspace checks (and messages) as the other methods, on the seed's kinematics
        motion = kinematics.ee_motion(self.mech, x, xd, xdd, counterpart=counterpart)
        distributing = not counterpart and distribution != "min-norm"
        ck, seeds = self._seeded(
            x, counterpart, check, allow_near_singular, motion, chains=distributing
        )
        state, tau, lam, residuals = self._completed(cm, seeds, xd, xdd, f, False)
        Q, V, A = state.Q, state.V, state.A
        S = x.shape[0]
        loops = -lam[:, : cm.n_rigid_rows].reshape(S, 6, 3)
        hkp = lam[:, cm.n_rigid_rows :] if cm.planes else None
        z = infeasible = None
        if distributing:
            # torques moved in the null space of the task equations (N2, J_theta1^T N2 = 0)
            # change the constraint forces only: per unit z, d lambda = -J_o^-T (S^T N2)_o, the
            # RAPM's own rows (task_minimum_norm's lambda = J_o^-T (b - S^T tau)_o)
            N2 = null_space_basis(ck.J_theta1)  # the seed's kinematics: J_theta1 of the poses
            d_lam = -np.swapaxes(state.Jo_inv, 1, 2) @ (cm.actuation_matrix @ N2)[:, cm.other_v]
            Lam = d_lam[:, cm.n_rigid_rows :]  # (S, 2, 2): HKP forces per unit z
            dloops = -d_lam[:, : cm.n_rigid_rows].reshape(S, 6, 3, 2)  # loops = -lambda
            d = distribute(
                distribution,
                tau,
                hkp,
                N2,
                Lam,
                weights=weights,
                torque_limit=torque_limit,
                margin=margin,
                fallback=True,
                solver=solver,
            )
            loops = loops + np.einsum("nijk,nk->nij", dloops, d.z)
            tau, hkp, z, infeasible = d.tau, d.hkp_force, d.z, d.infeasible
        return self._result(
            motion,
            Q,
            V,
            A,
            tau,
            hkp,
            np.zeros_like(tau),
            loop_forces=loops,
            residuals=residuals,
            z=z,
            infeasible=infeasible,
        )

    def _completed(self, cm, seeds, xd, xdd, f, condyles: bool):
        """``cm``'s completion of the seeds and its minimum-norm solve with the bite force.

        With ``condyles`` the completion also holds the condyle frames' Jacobians (force
        frames: bite point, left and right condyle), for :meth:`_condyle_state_of`.

        Returns:
            The ``CompletedSamples``, ``tau (S, 6)``, ``lambda (S, n_rows)`` and the residuals.

        Raises:
            WorkspaceError: constraints that do not close (``_check_closed``).
        """
        where = "batch_inverse_dynamics"
        ((_, f),) = point_forces(where, cm, [(self.bite_frame, f)], seeds.shape[0])
        frames = [self.bite_frame, *self.condyle_frames] if condyles else [self.bite_frame]
        state = complete_samples(cm, seeds, xd, xdd, frames)
        tau, lam, residuals = solve_samples(cm, state, [[f]])  # the bite force only
        _check_closed(cm, state.Q, residuals)
        return state, tau[0], lam[0], residuals

    def _condyle_state_of(self, state: CompletedSamples) -> CompletedSamples:
        """:meth:`condyle_state` from the RAPM's completion (``_completed`` with condyles).

        The 6RSS rows are the RAPM's loop rows on the same states: no second Pinocchio pass.
        """
        rows = np.arange(self.free.n_rows)  # the loops come first in both models
        return sub_samples(self.free, state, rows, state.J_f, self.rapm)

    def condyle_state(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> CompletedSamples:
        """The 6RSS model's completion of RAPM states, forces at the bite point and condyles.

        Args:
            Q: ``(S, nq)`` completed tree configurations.
            V: ``(S, nv)`` completed tree rates.
            A: ``(S, nv)`` completed tree accelerations.

        Returns:
            The ``closed_loop.batch.CompletedSamples`` of the 6RSS model (force frames: bite
            point, left and right condyle).
        """
        ee_v = self.free.task_v
        frames = [self.bite_frame, *self.condyle_frames]
        return complete_samples(self.free, Q, V[:, ee_v], A[:, ee_v], frames)

    def condyle_force_batches(
        self,
        Q: np.ndarray,
        V: np.ndarray,
        A: np.ndarray,
        bite_force: np.ndarray,
        condyle_forces: Sequence[tuple[np.ndarray, np.ndarray]],
        state: CompletedSamples | None = None,
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """The 6RSS model on completed RAPM states with given forces at the condyle frames.

        Torques and loop forces are affine in the condyle forces, so a few force sets (e.g.
        none, a unit normal force at each condyle) give their sensitivities: one completion of
        the states, one stacked right-hand side per set (``closed_loop.batch.solve_samples``).

        Args:
            Q: ``(S, nq)`` completed tree configurations.
            V: ``(S, nv)`` completed tree rates.
            A: ``(S, nv)`` completed tree accelerations.
            bite_force: ``(S, 3)`` (N).
            condyle_forces: ``B`` pairs ``(F_L, F_R)`` of ``(S, 3)`` forces (N, in ``{S}``) on
                the left and right condyle frames.
            state: ``condyle_state(Q, V, A)`` if already computed.

        Returns:
            ``tau (B, S, 6)``, loop forces ``(B, S, 6, 3)`` (of coupler ``i`` on the end
            effector at ``M_i``) and the residuals of the batch.
        """
        state = self.condyle_state(Q, V, A) if state is None else state
        sets = [(bite_force, F_L, F_R) for F_L, F_R in condyle_forces]
        tau, lam, res6 = solve_samples(self.free, state, sets)
        B, S = len(condyle_forces), Q.shape[0]
        loops = -lam[:, :, : self.free.n_rigid_rows].reshape(B, S, 6, 3)
        return tau, loops, res6

    def _result(self, motion, Q, V, A, tau, hkp, tau_friction, **extra) -> MethodResult:
        """The ``MethodResult`` of a solve on the completed tree states ``Q, V, A``."""
        crank_q = np.array([self._q_index[f"{c.name}_crank"] for c in self.mech.chains])
        return MethodResult(
            tau=tau,
            hkp_force=hkp,
            theta=Q[:, crank_q],
            theta_d=V[:, self.crank_v],
            theta_dd=A[:, self.crank_v],
            x6=motion.x6,
            x6_d=motion.x6_d,
            x6_dd=motion.x6_dd,
            tau_friction=tau_friction,
            **extra,
        )

    def forward_dynamics(
        self,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        bite_force: ArrayLike,
        *,
        counterpart: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Tree accelerations and constraint forces for given crank torques (KKT solve).

        Args:
            q: ``(nq,)`` tree configuration on the constraints.
            v: ``(nv,)`` tree velocity on the constraints.
            tau: ``(6,)`` crank torques (N*m).
            bite_force: ``(3,)`` bite force on the end effector in world axes (N).
            counterpart: the 6RSS model (no HKP planes).

        Returns:
            ``a (nv,)`` tree accelerations and ``lambda (n_rows,)`` constraint forces (loops
            ``18``, then the two HKP planes for the RAPM).

        Raises:
            SingularDynamicsError: the constrained mass matrix is singular.
        """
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
        check: bool,
        allow_near_singular: bool,
        weights=None,
        distribution: str = "min-norm",
        torque_limit=None,
        margin: float = 0.0,
    ) -> MethodResult:
        """The friction model of issue 16 (``rapm_pin.friction``) on the Pinocchio models.

        The RAPM's state is completed by its own model (loops and HKP planes). The torques that
        satisfy the dynamics with the normal forces ``N_k n`` and the tangential forces
        ``T_k = -mu |N_k| u_k`` at the condyle frames are those of the 6RSS model (no planes)
        with these as external forces; they are affine in the forces, so one batch of the 6RSS
        model per unit force (``condyle_force_batches``) gives ``a`` (no condyle force), ``G_k``
        (per unit force ``n``) and ``H_k`` (per unit force ``-u_k``), ``tau_dyn = a + sum_k (G_k
        N_k + mu |N_k| H_k)``, and likewise the loop forces. ``u_k = v_k / sqrt(|v_k|^2 +
        v_s^2)`` with ``v_k`` the condyle velocity, Pinocchio's frame Jacobian times ``v`` (all
        samples at once). The normal
        forces then come from the same exact quadrant search and distribution kernels as DeNOC
        and Lagrange (``friction.min_norm``, ``kernels.batch.distribute_friction``). Motors
        deliver ``tau = tau_dyn + b theta_d + c tanh(theta_d / w)``.
        """
        mech = self.mech
        cm = self.free if counterpart else self.rapm
        motion = kinematics.ee_motion(mech, x, xd, xdd, counterpart=counterpart)
        seeds = self._seeded(x, counterpart, check, allow_near_singular, motion, False)[1]
        state, tau, lam, residuals = self._completed(cm, seeds, xd, xdd, f, not counterpart)
        Q, V, A = state.Q, state.V, state.A
        S = x.shape[0]
        theta_d = V[:, self.crank_v]
        tau_friction = friction.motor_friction(
            theta_d, mech.viscous_friction, mech.coulomb_friction, mech.coulomb_velocity
        )
        if counterpart:  # no HKPs: only the motors' friction
            loops = -lam[:, : cm.n_rigid_rows].reshape(S, 6, 3)
            out = (motion, Q, V, A, tau + tau_friction, None, tau_friction)
            return self._result(*out, loop_forces=loops, residuals=residuals)
        normal = self._condyle_normals(motion.x6, motion.R)  # (S, 2, 3)
        state = self._condyle_state_of(state)
        # the condyle velocities in bulk: the frames' linear Jacobians (world axes) times v
        velocity = np.ascontiguousarray((state.J_f[1:] @ V[None, :, :, None])[..., 0])
        u = np.empty((2, S, 3))
        for k in range(2):
            friction.slip_direction_batch(velocity[k], mech.hkp.friction_velocity, u[k])
        # one 6RSS completion, five force sets: none, n at L, n at R, -u_L at L, -u_R at R
        zero = np.zeros((S, 3))
        unit = [(zero, zero), (normal[:, 0], zero), (zero, normal[:, 1])]
        unit += [(-u[0], zero), (zero, -u[1])]
        tau5, loop5, res6 = self.condyle_force_batches(Q, V, A, f, unit, state)
        a = np.ascontiguousarray(tau5[0])
        G = np.ascontiguousarray(np.stack([tau5[1] - a, tau5[2] - a], axis=2))
        H = np.ascontiguousarray(np.stack([tau5[3] - a, tau5[4] - a], axis=2))
        mu = mech.hkp.friction
        tau, N, quadrant, infeasible = distribute_with_friction(
            a,
            G,
            H,
            tau_friction,
            mu,
            distribution,
            weights=weights,
            torque_limit=torque_limit,
            margin=margin,
        )
        loops = loop5[0] + sum(
            (loop5[1 + k] - loop5[0]) * N[:, k, None, None]
            + mu * (loop5[3 + k] - loop5[0]) * np.abs(N[:, k, None, None])
            for k in range(2)
        )
        # the 6RSS batch runs on the completed states: its residuals count as well
        residuals = {k: max(v, res6[k]) for k, v in residuals.items()}
        return self._result(
            motion,
            Q,
            V,
            A,
            tau,
            N,
            tau_friction,
            loop_forces=loops,
            residuals=residuals,
            quadrant=quadrant,
            infeasible=infeasible if distribution != "min-norm" else None,
        )


def loop_constraints(
    mech: Mechanism, model: pin.Model, reference_frame: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED
) -> list[pin.RigidConstraintModel]:
    """The six loop closures: a ``CONTACT_3D`` of ``<chain>_M_coupler`` with ``<chain>_M_ee``.

    Args:
        mech: the mechanism (its chains' names).
        model: its tree (``build_model``).
        reference_frame: of the rows (``WORLD``, which Pinocchio's constructor refuses, is set
            afterwards: the same rows in world axes).

    Returns:
        ``loop_<chain>`` per chain, in the mechanism's order.
    """
    loops = []
    for c in mech.chains:
        tip = model.frames[model.getFrameId(f"{c.name}_M_coupler", pin.BODY)]
        on_ee = model.frames[model.getFrameId(f"{c.name}_M_ee", pin.BODY)]
        loop = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D,
            model,
            tip.parentJoint,
            tip.placement,
            on_ee.parentJoint,
            on_ee.placement,
            pin.LOCAL_WORLD_ALIGNED,
        )
        loop.reference_frame = reference_frame
        loop.name = f"loop_{c.name}"
        loops.append(loop)
    return loops


def _by_blocks(solver: ChunkSolver, arrays: tuple, keywords: dict) -> MethodResult:
    """``solver`` on blocks of at most ``BLOCK_SAMPLES`` samples, their results joined.

    The blocks are of equal size (to one sample): no short last block (5001 samples: eleven of
    455, not ten of 500 and one of 1, whose fixed costs would weigh on one sample).

    Errors and warnings name samples from 0 in the whole chunk, as one call would: a
    ``SampleError`` and a ``NearSingularWarning`` are shifted, and so is the ``"sample n: "`` of
    a ``ConstraintModelError`` (a singular ``J_o``).
    """
    from .solve import _rewarn  # the solve layer's own shift of the warnings' indices

    S, parts = arrays[0].shape[0], []
    bounds = np.linspace(0, S, -(-S // BLOCK_SAMPLES) + 1).round().astype(int)
    with single_blas_thread():  # one limit for all the blocks (each costs up to 0.2 ms)
        for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
            block = tuple(v[a:b] for v in arrays)
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", NearSingularWarning)
                    parts.append(solver(*block, **keywords))
            except SampleError as exc:
                raise exc.shifted(a) from None
            except ConstraintModelError as exc:
                head, sep, rest = str(exc).partition(": ")
                number = head.removeprefix("sample ")
                if a == 0 or not sep or not number.isdigit():
                    raise
                raise ConstraintModelError(f"sample {int(number) + a}: {rest}") from None
            _rewarn(caught, a)
    joined = {}
    for field in dataclasses.fields(MethodResult):
        values = [getattr(part, field.name) for part in parts]
        if values[0] is None:
            joined[field.name] = None
        elif isinstance(values[0], dict):  # the residuals: the largest of the blocks
            joined[field.name] = {k: max(v[k] for v in values) for k in values[0]}
        else:
            joined[field.name] = np.concatenate(values)
    return MethodResult(**joined)


def prepare(mech: Mechanism) -> ChunkSolver:
    """The chunk solver of the method contract (``rapm_pin.methods``).

    Builds the Pinocchio models of ``mech`` once (tree, loops, planes: tens of ms) and returns
    their :meth:`PinocchioRAPM.inverse_dynamics`.

    Args:
        mech: the mechanism.

    Returns:
        The bound :meth:`PinocchioRAPM.inverse_dynamics` of ``mech``'s models.
    """
    return PinocchioRAPM.from_mechanism(mech).inverse_dynamics


def solve(
    mech: Mechanism,
    x: ArrayLike,
    xd: ArrayLike,
    xdd: ArrayLike,
    bite_force: ArrayLike,
    **keywords: Any,
) -> MethodResult:
    """One call of the method contract: ``prepare(mech)(x, xd, xdd, bite_force, **keywords)``.

    Builds the models each call (use ``prepare`` for many chunks).

    Args:
        mech: the mechanism.
        x: ``(n, 4)`` task poses ``q_EE`` (m, rad; Eq. 6), or ``(n, 6)`` ``x6`` (Eq. 5) with
            ``counterpart=True``.
        xd: their rates, same shape.
        xdd: their accelerations, same shape.
        bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
        **keywords: those of :meth:`PinocchioRAPM.inverse_dynamics` (as ``denoc.solve``).

    Returns:
        The chunk's ``MethodResult``.

    Raises:
        WorkspaceError: a pose outside the workspace (sample index from 0 in the chunk).
    """
    return prepare(mech)(x, xd, xdd, bite_force, **keywords)


def _check_closed(cm: ConstrainedModel, Q: np.ndarray, residuals: dict):
    """Raise ``WorkspaceError`` naming the first sample (from 0) whose constraints do not close."""
    if residuals["position"] > POSITION_TOL:
        n = int(np.argmax([np.max(np.abs(cm.residual(q))) for q in Q]))
        raise WorkspaceError(
            f"sample {n}: all chains: the Pinocchio constraints do not close "
            f"(residual {residuals['position']:.3e} m)",
            n,
        )
