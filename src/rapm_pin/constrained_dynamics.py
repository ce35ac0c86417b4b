"""Redundant inverse dynamics of a closed-loop Pinocchio model (generic, not tied to the RAPM).

A kinematic tree (``pin.Model``) is closed by constraints: Pinocchio ``RigidConstraintModel``s
(``CONTACT_3D`` in ``LOCAL_WORLD_ALIGNED``, or ``CONTACT_6D`` in ``LOCAL`` welding a frame to the
world) and one-dimensional bilateral plane contacts ``n^T p_frame = offset`` (Pinocchio 4.1 has no
1-D bilateral constraint model; each row is ``n^T J_frame`` from the frame's
``LOCAL_WORLD_ALIGNED`` Jacobian, its drift ``n^T`` times the frame's classical acceleration at
zero joint acceleration). With actuated joints ``S`` and external point forces ``f`` the dynamics are

    S^T tau + J_c^T lambda = M a + h - J_f^T f.                         (*)

Projected on a basis ``N`` of the null space of ``J_c`` they give ``(S N)^T tau = N^T (M a + h -
J_f^T f)``: fewer equations than actuators for a redundantly actuated mechanism, solved with the
minimum norm; ``lambda`` then follows from (*). The task selection (a set of joints whose rates
are independent) both completes the state and gives ``N = dv/dv_task``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin



@dataclass(frozen=True)
class PlaneContact:
    """Bilateral contact keeping the origin of ``frame_id`` on the plane ``normal . p = offset``;
    its force is positive along ``normal`` (pushing the frame's body)."""

    name: str
    frame_id: int
    normal: np.ndarray
    offset: float


@dataclass
class CompletedState:
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    J: np.ndarray  # constraint Jacobian at q
    residuals: dict = field(default_factory=dict)  # position (m), velocity (m/s), acceleration (m/s^2)


class ConstrainedModel:
    """A tree, its closing constraints, the actuated joints and (optionally) the task joints."""

    def __init__(
        self,
        model: pin.Model,
        rigid: list[pin.RigidConstraintModel] | tuple = (),
        planes: list[PlaneContact] | tuple = (),
        actuated: list[str] | tuple = (),
        task: list[str] | None = None,
    ):
        # a copy of the model, with a frame at each constrained point (for its acceleration)
        self.model = model = pin.Model(model)
        self.rigid = list(rigid)
        self._rigid_frames = []
        for k, c in enumerate(self.rigid):
            ids = []
            for side, (jid, M) in enumerate(((c.joint1_id, c.joint1_placement), (c.joint2_id, c.joint2_placement))):
                if jid == 0:
                    ids.append(None)
                    continue
                parent_frame = model.getFrameId(model.names[jid], pin.JOINT)
                ids.append(model.addFrame(pin.Frame(f"_constraint{k}_{side}", jid, parent_frame, M, pin.OP_FRAME)))
            self._rigid_frames.append(tuple(ids))
        self.data = model.createData()
        self.rigid_data = [c.createData() for c in self.rigid]
        for c in self.rigid:
            ok3 = c.type == pin.ContactType.CONTACT_3D and c.reference_frame == pin.LOCAL_WORLD_ALIGNED
            ok6 = c.type == pin.ContactType.CONTACT_6D and c.reference_frame == pin.LOCAL and c.joint2_id == 0
            if not (ok3 or ok6):
                raise ValueError(
                    f"constraint {c.name!r}: supported are CONTACT_3D in LOCAL_WORLD_ALIGNED and CONTACT_6D in LOCAL to the world"
                )
        self.planes = list(planes)
        self.actuated_v = np.array([self._v_index(j) for j in actuated], dtype=int)
        self.task_v = None if task is None else np.array([self._v_index(j) for j in task], dtype=int)
        self.n_rigid_rows = sum(3 if c.type == pin.ContactType.CONTACT_3D else 6 for c in self.rigid)
        self.n_rows = self.n_rigid_rows + len(self.planes)
        if self.task_v is not None:
            self.other_v = np.setdiff1d(np.arange(model.nv), self.task_v)
            if self.other_v.size != self.n_rows:
                raise ValueError(
                    f"task selection leaves {self.other_v.size} dependent joint rates for {self.n_rows} constraint rows"
                )
        # one frame Jacobian buffer per plane contact, reused
        self._zero = np.zeros(model.nv)

    def _v_index(self, joint_name: str) -> int:
        if not self.model.existJointName(joint_name):
            raise ValueError(f"no joint named {joint_name!r} in the model")
        j = self.model.joints[self.model.getJointId(joint_name)]
        if j.nv != 1:
            raise ValueError(f"joint {joint_name!r} has {j.nv} DOF; only 1-DOF joints can be selected")
        return j.idx_v

    # ---- constraint level quantities from Pinocchio --------------------------------------
    def residual(self, q: np.ndarray) -> np.ndarray:
        """Position-level constraint residual (m; rad for the rotation part of 6-D welds)."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        for c, cd in zip(self.rigid, self.rigid_data):
            c.calc(self.model, self.data, cd)
        return self._residual_from_data()

    def _residual_from_data(self) -> np.ndarray:
        """The residual at the placements in ``data`` (after the constraints' ``calc``)."""
        out = np.empty(self.n_rows)
        r = 0
        for c, cd in zip(self.rigid, self.rigid_data):
            if c.type == pin.ContactType.CONTACT_3D:
                out[r : r + 3] = cd.oMc1.translation - cd.oMc2.translation
                r += 3
            else:
                out[r : r + 6] = pin.log6(c.joint2_placement.inverse() * cd.oMc1).vector
                r += 6
        for p in self.planes:
            out[r] = p.normal @ self.data.oMf[p.frame_id].translation - p.offset
            r += 1
        return out

    def jacobian(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``J_c (m, nv)`` from Pinocchio. Order matters in Pinocchio 4.1:
        ``computeJointJacobians`` (which also places the joints) and each constraint's ``calc``
        must run before ``getConstraintJacobian``, which otherwise returns a stale matrix.
        Leaves ``data`` placed at ``q`` (``_residual_from_data`` is then valid)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = np.empty((self.n_rows, model.nv)) if out is None else out
        r = 0
        for c, cd in zip(self.rigid, self.rigid_data):
            c.calc(model, data, cd)
            Jc = pin.getConstraintJacobian(model, data, c, cd)
            J[r : r + Jc.shape[0]] = Jc
            r += Jc.shape[0]
        for p in self.planes:
            J[r] = p.normal @ pin.getFrameJacobian(model, data, p.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
            r += 1
        return J

    def drift(self, q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``J_c_dot v (m,)``: the constraint acceleration at zero joint acceleration, from the
        classical accelerations of the constrained points (``J_c a + drift = 0``)."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, self._zero)
        out = np.empty(self.n_rows) if out is None else out
        r = 0
        for c, (f1, f2) in zip(self.rigid, self._rigid_frames):
            if c.type == pin.ContactType.CONTACT_3D:
                a = pin.getFrameClassicalAcceleration(model, data, f1, pin.LOCAL_WORLD_ALIGNED).linear
                if f2 is not None:
                    a = a - pin.getFrameClassicalAcceleration(model, data, f2, pin.LOCAL_WORLD_ALIGNED).linear
                out[r : r + 3] = a
                r += 3
            else:  # welded frame: body-fixed spatial acceleration at a = 0
                out[r : r + 6] = pin.getFrameAcceleration(model, data, f1, pin.LOCAL).vector
                r += 6
        for p in self.planes:
            out[r] = p.normal @ pin.getFrameClassicalAcceleration(model, data, p.frame_id, pin.LOCAL_WORLD_ALIGNED).linear
            r += 1
        return out

    def jacobian_and_drift(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.jacobian(q), self.drift(q, v)

    # ---- state completion -----------------------------------------------------------------
    def complete_state(self, q_guess, v_task, a_task, *, tol: float = 1e-13, max_iter: int = 20) -> CompletedState:
        """Full ``q, v, a`` with the task joints at ``q_guess[task], v_task, a_task`` that satisfy
        every constraint: Newton on the dependent joints at position level, then the linear
        velocity and acceleration constraints."""
        if self.task_v is None:
            raise ValueError("complete_state needs a task selection")
        q = np.array(q_guess, dtype=float)
        t, o = self.task_v, self.other_v
        for _ in range(max_iter):
            res = self.residual(q)
            if np.max(np.abs(res), initial=0.0) < tol:
                break
            q[o] -= np.linalg.solve(self.jacobian(q)[:, o], res)
        else:
            res = self.residual(q)
        pos_res = float(np.max(np.abs(res), initial=0.0))
        J = self.jacobian(q)
        v = np.zeros(self.model.nv)
        v[t] = v_task
        v[o] = -np.linalg.solve(J[:, o], J[:, t] @ v_task)
        drift = self.drift(q, v)
        a = np.zeros(self.model.nv)
        a[t] = a_task
        a[o] = -np.linalg.solve(J[:, o], J[:, t] @ a_task + drift)
        return CompletedState(
            q, v, a, J,
            dict(position=pos_res, velocity=float(np.max(np.abs(J @ v), initial=0.0)),
                 acceleration=float(np.max(np.abs(J @ a + drift), initial=0.0))),
        )

    def null_space_basis(self, J: np.ndarray) -> np.ndarray:
        """``N (nv, k)`` with ``J N = 0``: ``dv/dv_task`` for a task selection, else from the SVD."""
        if self.task_v is not None:
            N = np.zeros((self.model.nv, self.task_v.size))
            N[self.task_v] = np.eye(self.task_v.size)
            N[self.other_v] = -np.linalg.solve(J[:, self.other_v], J[:, self.task_v])
            return N
        if J.shape[0] == 0:
            return np.eye(self.model.nv)
        u, s, vt = np.linalg.svd(J)
        rank = int(np.sum(s > 1e-10 * s[0]))
        return vt[rank:].T

    # ---- dynamics -------------------------------------------------------------------------
    def external_joint_forces(self, q: np.ndarray, forces: list[tuple[int, np.ndarray]]) -> list:
        """Point forces (world frame, at frame origins) as Pinocchio joint-local ``Force``s."""
        fext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for frame_id, f in forces:
            fext[self.model.frames[frame_id].parentJoint] += self._joint_force(frame_id, f)
        return fext

    def bias(self, q, v, a, forces=()) -> np.ndarray:
        """``M a + h - J_f^T f`` by ``pin.rnea`` with external forces."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        fext = self.external_joint_forces(q, list(forces))
        return pin.rnea(self.model, self.data, q, v, a, fext).copy()

    def inverse_dynamics(self, q, v, a, forces=(), J=None):
        """Minimum-norm actuator torques and constraint forces at a consistent state.

        Returns ``tau (na,)``, ``lambda (m,)`` and the residual of (*) (N or N*m).
        """
        if J is None:
            J, _ = self.jacobian_and_drift(q, v)
        b = self.bias(q, v, a, forces)
        N = self.null_space_basis(J)
        SN = N[self.actuated_v]  # (na, k): the analogue of J_theta1
        tau = np.linalg.pinv(SN.T) @ (N.T @ b)
        rhs = b.copy()
        rhs[self.actuated_v] -= tau
        if J.shape[0]:
            lam = np.linalg.lstsq(J.T, rhs, rcond=None)[0]
            resid = rhs - J.T @ lam
        else:
            lam, resid = np.zeros(0), rhs
        return tau, lam, float(np.max(np.abs(resid)))

    def forward_dynamics(self, q, v, tau, forces=()):
        """Accelerations and constraint forces from the KKT system
        ``[[M, -J^T], [J, 0]] [a; lambda] = [S^T tau - h + J_f^T f; -drift]``. Dependent
        constraint rows (e.g. the out-of-plane row of a planar loop) are reduced first; their
        forces are then the minimum-norm ones."""
        model, data = self.model, self.data
        J, drift = self.jacobian_and_drift(q, v)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        rhs_dyn = -self.bias(q, v, self._zero, forces)
        rhs_dyn[self.actuated_v] += tau
        U = None
        if J.shape[0]:
            u, sv, vt = np.linalg.svd(J, full_matrices=False)
            rank = int(np.sum(sv > 1e-12 * sv[0]))
            if rank < J.shape[0]:
                U = u[:, :rank]
                J, drift = sv[:rank, None] * vt[:rank], U.T @ drift
        m = J.shape[0]
        kkt = np.block([[M, -J.T], [J, np.zeros((m, m))]])
        sol = np.linalg.solve(kkt, np.concatenate([rhs_dyn, -drift]))
        lam = sol[model.nv :]
        return sol[: model.nv], (lam if U is None else U @ lam)


    # ---- many samples: Pinocchio per sample, linear algebra batched -----------------------
    def batch_inverse_dynamics(self, Q_seed, V_task, A_task, forces=(), *, tol: float = 1e-13):
        """State completion and minimum-norm inverse dynamics for ``N`` samples.

        ``Q_seed (N, nq)`` are configurations near the constraint manifold (Newton-corrected
        where their residual exceeds ``tol``), ``V_task, A_task (N, k)`` the task rates;
        ``forces`` a list of ``(frame_id, F (N, 3))``. Pinocchio is called once per sample and
        quantity (kinematics + Jacobians, drift, ``rnea``); the solves run on all samples at once.
        Returns ``tau (N, na)``, ``lambda (N, m)``, the completed ``Q, V, A`` and the residuals.
        """
        if self.task_v is None:
            raise ValueError("batch_inverse_dynamics needs a task selection")
        model, data = self.model, self.data
        Q = np.array(Q_seed, dtype=float)
        N, nv, m = Q.shape[0], model.nv, self.n_rows
        t, o = self.task_v, self.other_v
        J = np.empty((N, m, nv))
        J_f = np.empty((len(forces), N, 3, nv))  # point-force Jacobians (LOCAL_WORLD_ALIGNED)
        pos_res = np.empty(N)
        for n in range(N):
            self.jacobian(Q[n], out=J[n])
            res = self._residual_from_data()
            if np.max(np.abs(res), initial=0.0) > tol:  # rare: the seed is off the manifold
                st = self.complete_state(Q[n], V_task[n], A_task[n], tol=tol)
                Q[n], J[n] = st.q, st.J
                res = self.residual(Q[n])
                self.jacobian(Q[n])
            pos_res[n] = np.max(np.abs(res), initial=0.0)
            for i, (frame_id, _) in enumerate(forces):
                J_f[i, n] = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        Jo, Jt = J[:, :, o], J[:, :, t]
        Jo_inv = np.linalg.inv(Jo)
        X = Jo_inv @ Jt  # dv_o / dv_t
        V = np.empty((N, nv))
        V[:, t] = V_task
        V[:, o] = -(X @ V_task[..., None])[..., 0]
        drift = np.empty((N, m))
        for n in range(N):
            self.drift(Q[n], V[n], out=drift[n])
        A = np.empty((N, nv))
        A[:, t] = A_task
        A[:, o] = -(X @ A_task[..., None])[..., 0] - (Jo_inv @ drift[..., None])[..., 0]
        B = np.empty((N, nv))
        for n in range(N):
            B[n] = pin.rnea(model, data, Q[n], V[n], A[n])
        for i, (_, F) in enumerate(forces):  # M a + h - J_f^T f
            B -= (np.swapaxes(J_f[i], 1, 2) @ np.asarray(F, float)[..., None])[..., 0]
        # N = [I; -X] (task rows, other rows); (S N)^T tau = N^T b
        k = t.size
        Nb = np.zeros((N, nv, k))
        Nb[:, t] = np.eye(k)
        Nb[:, o] = -X
        SN = Nb[:, self.actuated_v]
        rhs = (np.swapaxes(Nb, 1, 2) @ B[..., None])[..., 0]
        G = np.swapaxes(SN, 1, 2) @ SN
        tau = (SN @ np.linalg.solve(G, rhs[..., None]))[..., 0]
        R = B.copy()
        R[:, self.actuated_v] -= tau
        lam = (np.swapaxes(Jo_inv, 1, 2) @ R[:, o, None])[..., 0]  # J_o^T lambda = R_o
        dyn = R - (np.swapaxes(J, 1, 2) @ lam[..., None])[..., 0]
        residuals = dict(
            position=float(pos_res.max(initial=0.0)),
            velocity=float(np.abs((J @ V[..., None])[..., 0]).max(initial=0.0)),
            acceleration=float(np.abs((J @ A[..., None])[..., 0] + drift).max(initial=0.0)),
            dynamics=float(np.abs(dyn).max(initial=0.0)),
        )
        return tau, lam, Q, V, A, residuals

    def _joint_force(self, frame_id: int, f: np.ndarray) -> pin.Force:
        """A world-frame point force at a frame origin as the parent joint's local ``Force``
        (``data`` must hold the placements)."""
        frame = self.model.frames[frame_id]
        oMi = self.data.oMi[frame.parentJoint]
        R = oMi.rotation
        f_local = R.T @ f
        r_local = R.T @ (self.data.oMf[frame_id].translation - oMi.translation)
        return pin.Force(f_local, np.cross(r_local, f_local))
