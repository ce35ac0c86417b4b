"""The projected regressor from Pinocchio: the tree's joint-torque regressor through the loops.

At a state of the tree that closes every constraint, ``pin.computeJointTorqueRegressor`` gives
``Y_tree (nv, 10 n_joints)`` with ``M a + h = Y_tree pi_tree``. With ``N = dv / dq_EE_dot``
(the null space of the constraint Jacobian, task columns ``PX, PY, RX, RY``) the constrained
dynamics projects to ``(S N)^T tau = N^T (Y_tree pi_tree - J_bite^T f)`` with
``S N = J_theta1``. The columns of the massless links are dropped; per coupler ``m``, ``mc_x``
and ``I_t`` (the sum of the ``I_yy`` and ``I_zz`` columns) are kept; the other coupler
parameters are fixed at zero (``parameters.py``). Independent of the DeNOC construction on
purpose: the kinematics, the body Jacobians and the dynamics all come from Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import WorkspaceError
from ..mechanism import Mechanism
from ..pinocchio_model import POSITION_TOL, PinocchioRAPM
from .parameters import friction_speeds, parameter_layout
from .regressor import ProjectedRegressor, friction_columns


@dataclass(frozen=True)
class TreeStates:
    """Completed states of the tree for ``N`` task samples.

    Attributes:
        model: the tree (gravity set from the mechanism file).
        q, v, a: ``(N, nq)``, ``(N, nv)``, ``(N, nv)`` that satisfy every constraint.
        null_space: ``(N, nv, 4)``, ``N = dv / dq_EE_dot``.
        crank_v: ``(6,)`` velocity indices of the cranks (chain order of the file).
        bite_frame: frame id of the bite point.
    """

    model: pin.Model
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    null_space: np.ndarray
    crank_v: np.ndarray
    bite_frame: int


def complete_tree_states(
    rapm: PinocchioRAPM, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> TreeStates:
    """Tree states ``q, v, a`` and ``N = dv / dq_EE_dot`` from task samples ``(N, 4)``.

    The one place that uses the Pinocchio layer's internals (seed, state completion and the
    null-space basis of the constrained model); everything else here is plain Pinocchio.

    Args:
        rapm: the Pinocchio layer of the mechanism.
        q: task poses ``(N, 4)`` (m, rad).
        qd: their rates ``(N, 4)``.
        qdd: their accelerations ``(N, 4)``.

    Returns:
        ``TreeStates``: ``q (N, nq)``, ``v, a (N, nv)``, ``null_space (N, nv, 4)``, the tree.

    Raises:
        WorkspaceError: a pose outside the workspace.
    """
    cm = rapm.rapm
    seeds = rapm.seed_configuration(q, check=True)  # the workspace checks, same messages
    n = seeds.shape[0]
    nv = rapm.model.nv
    Q, V, A = np.empty_like(seeds), np.empty((n, nv)), np.empty((n, nv))
    Nb = np.empty((n, nv, 4))
    for k in range(n):
        st = cm.complete_state(seeds[k], qd[k], qdd[k])
        if not st.residuals["position"] <= POSITION_TOL:
            raise WorkspaceError(
                f"sample {k}: all chains: the Pinocchio constraints do not close "
                f"(residual {st.residuals['position']:.3e} m)",
                k,
            )
        Q[k], V[k], A[k] = st.q, st.v, st.a
        Nb[k] = cm.null_space_basis(st.J)
    return TreeStates(rapm.model, Q, V, A, Nb, np.asarray(rapm.crank_v), rapm.bite_frame)


def _tree_columns(mech: Mechanism, model: pin.Model) -> tuple[list[int], list[np.ndarray], int]:
    """Where each body's parameters sit among the tree regressor's columns.

    Returns the column blocks of the cranks, couplers (``m, mc_x, I_yy, I_zz``) and of the
    mandible, as ``(crank starts, coupler column lists, mandible start)``.
    """
    start = lambda joint: 10 * (model.getJointId(joint) - 1)  # noqa: E731 (universe has no column)
    cranks = [start(f"{c.name}_crank") for c in mech.chains]
    couplers = [start(f"{c.name}_u2") + np.array([0, 1, 6, 9]) for c in mech.chains]
    return cranks, couplers, start("RZ")


def pinocchio_regressor(
    mech: Mechanism,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    bite_force: ArrayLike | None = None,
    *,
    w: ArrayLike | None = None,
    rapm: PinocchioRAPM | None = None,
) -> ProjectedRegressor:
    """The projected regressor from ``pin.computeJointTorqueRegressor`` on the tree.

    Args:
        mech: the mechanism (geometry; its inertial values are not used).
        q: ``(N, 4)`` task poses ``q_EE = [X, Y, alpha, beta]`` (m, rad).
        qd: ``(N, 4)`` their rates.
        qdd: ``(N, 4)`` their accelerations.
        bite_force: ``(N, 3)`` force of the food on the mandible (N, in ``{S}``), default none.
        w: regularisation speeds of the Coulomb friction (scalar or ``(6,)``, rad/s).
        rapm: the Pinocchio model of ``mech`` (built when None).

    Returns:
        ``ProjectedRegressor`` with ``J_theta1^T tau = Y pi + known``.
    """
    w = friction_speeds(mech, w)
    q, qd, qdd = (np.atleast_2d(np.asarray(a, float)) for a in (q, qd, qdd))
    rapm = PinocchioRAPM.from_mechanism(mech) if rapm is None else rapm
    st = complete_tree_states(rapm, q, qd, qdd)
    model = st.model
    data = model.createData()
    lay = parameter_layout(mech)
    cranks, couplers, mandible = _tree_columns(mech, model)
    n = q.shape[0]
    f = np.zeros((n, 3)) if bite_force is None else np.atleast_2d(np.asarray(bite_force, float))
    Y = np.zeros((n, 4, lay.viscous[0]))
    known = np.empty((n, 4))
    for k in range(n):
        Nk = st.null_space[k]
        Yp = Nk.T @ pin.computeJointTorqueRegressor(model, data, st.q[k], st.v[k], st.a[k])
        for i in range(mech.n_chains):
            Y[k, :, lay.crank[i]] = Yp[:, cranks[i] : cranks[i] + 10].T
            c = Yp[:, couplers[i]]
            Y[k, :, lay.coupler[i]] = np.stack([c[:, 0], c[:, 1], c[:, 2] + c[:, 3]])
        Y[k, :, lay.mandible] = Yp[:, mandible : mandible + 10].T
        pin.computeJointJacobians(model, data, st.q[k])
        pin.updateFramePlacements(model, data)
        J_bite = pin.getFrameJacobian(model, data, st.bite_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        known[k] = -(Nk.T @ (J_bite.T @ f[k]))
    J_theta1 = st.null_space[:, st.crank_v]
    theta_d = st.v[:, st.crank_v]
    Y = np.concatenate([Y, friction_columns(J_theta1, theta_d, w)], -1)
    return ProjectedRegressor(Y, known, J_theta1, theta_d)
