"""The projected regressor: what both constructions (DeNOC, Pinocchio) return.

Projected on the task rates, the dynamics of the RAPM reads (four equations per sample)

    J_theta1^T tau = Y pi + known,

with ``pi`` the parameters of ``parameters.py``: ``Y = [Y_inertial, J_theta1^T diag(theta_d),
J_theta1^T diag(tanh(theta_d / w))]`` and ``known = -A^T w_bite`` the bite force's generalised
force (``A`` maps ``q_EE_dot`` to the end-effector twist). The projection removes the frictionless
HKP reactions, which do no work along the motion, and the internal (null-space) torques.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ProjectedRegressor:
    """``Y (N, 4, P)``, ``known (N, 4)`` and the joint motion they were evaluated on.

    Attributes:
        Y: regressor, ``J_theta1^T tau = Y pi + known``.
        known: the parameter-free part (the bite force).
        J_theta1: ``(N, 6, 4)``, ``theta_d = J_theta1 q_EE_dot`` (Eq. 25).
        theta_d: ``(N, 6)`` crank rates (rad/s).
    """

    Y: np.ndarray
    known: np.ndarray
    J_theta1: np.ndarray
    theta_d: np.ndarray

    @property
    def n_samples(self) -> int:
        """Number of samples ``N``."""
        return self.Y.shape[0]

    def project(self, tau: np.ndarray) -> np.ndarray:
        """Project motor torques on the task (the left side of the regression).

        Args:
            tau: motor torques ``(N, 6)`` (N*m).

        Returns:
            ``J_theta1^T tau`` ``(N, 4)`` (N, N*m).
        """
        return np.einsum("nki,nk->ni", self.J_theta1, np.asarray(tau, float))

    def predict(self, pi: np.ndarray) -> np.ndarray:
        """The projected torques of a parameter vector.

        Args:
            pi: the full parameter vector ``(P,)``.

        Returns:
            ``Y pi + known`` ``(N, 4)`` (N, N*m).
        """
        return self.Y @ np.asarray(pi, float) + self.known


def friction_columns(J_theta1: np.ndarray, theta_d: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``(N, 4, 12)``: the columns of ``b`` and ``c``.

    ``[J_theta1^T diag(theta_d), J_theta1^T diag(tanh(theta_d / w))]`` for the motor friction
    ``b theta_d + c tanh(theta_d / w)``.

    Args:
        J_theta1: ``(N, 6, 4)``, ``theta_d = J_theta1 q_EE_dot`` (Eq. 25).
        theta_d: crank rates ``(N, 6)`` (rad/s).
        w: regularisation speeds ``(6,)`` (rad/s).

    Returns:
        The columns ``(N, 4, 12)`` of ``b`` (first six) and ``c``.
    """
    Jt = np.swapaxes(J_theta1, 1, 2)
    return np.concatenate([Jt * theta_d[:, None, :], Jt * np.tanh(theta_d / w)[:, None, :]], -1)
