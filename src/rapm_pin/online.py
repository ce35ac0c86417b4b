"""Single-sample calls for a controller: encoder angles in, torques out.

``OnlineInverseDynamics`` keeps the last task pose to warm-start the forward kinematics, so each
call is: Gauss-Newton on the six loop equations (usually one iteration), the task rates from
``theta_d = J_theta1 qd`` and ``theta_dd = J_theta1 qdd + J_theta1_dot qd`` (Eq. 25 and its
derivative, least squares: six equations, four unknowns), then the DeNOC (Eq. 38).
"""

from __future__ import annotations

import numpy as np

from . import denoc
from . import kinematics as K
from .mechanism import Mechanism


class OnlineInverseDynamics:
    """Joint-space inverse dynamics one state at a time (the paper's use: encoders only)."""

    def __init__(self, mech: Mechanism, q0=None):
        self.mech = mech
        self.q = np.zeros((1, 4)) if q0 is None else np.asarray(q0, float).reshape(1, 4)

    def task_state(self, theta, theta_d, theta_dd):
        """``q, qd, qdd`` (each ``(1, 4)``) from crank angles, rates and accelerations."""
        th = np.asarray(theta, float).reshape(1, 6)
        q = K.forward_kinematics(self.mech, th, q0=self.q)
        self.q = q
        J = K.chain_kinematics(self.mech, K.ee_motion(self.mech, q), check=False).J_theta1[0]
        pinv = np.linalg.pinv(J)
        qd = (pinv @ np.asarray(theta_d, float))[None]
        # theta_dd at qdd = 0 is the velocity-product term J_theta1_dot qd
        zero = np.zeros((1, 4))
        bias = K.chain_kinematics(self.mech, K.ee_motion(self.mech, q, qd, zero), check=False).theta_dd[0]
        qdd = (pinv @ (np.asarray(theta_dd, float) - bias))[None]
        return q, qd, qdd

    def __call__(self, theta, theta_d, theta_dd, bite_force=None) -> np.ndarray:
        """Six minimum-norm torques (N*m) for one joint-space state."""
        q, qd, qdd = self.task_state(theta, theta_d, theta_dd)
        f = np.zeros((1, 3)) if bite_force is None else np.asarray(bite_force, float).reshape(1, 3)
        return denoc.solve(self.mech, q, qd, qdd, f).tau[0]
