"""Forward kinematics kernel for one sample: Gauss-Newton on the six loop equations.

Forward kinematics kernel for one sample: Gauss-Newton on the six loop equations
``(|S_iM_i|^2 - L_i^2) / (2 L_i) = 0`` in the four task coordinates (least squares),
warm-started from the previous pose.
"""

from __future__ import annotations

from .chains import coupler_vectors, crank_vectors, jacobians
from .checks import cholesky, cholesky_solve, gram
from .jit import kernel
from .layout import L
from .task import ee_pose


@kernel
def forward_kinematics(
    P,
    C,
    theta,
    q,
    step_tol,
    max_iter,
    x6,
    R,
    E,
    A,
    Phi_q,
    H,
    trig,
    r_M,
    GS,
    SM,
    lengths,
    res,
    J_EE,
    J,
    G,
    Lf,
    step,
    warm,
):
    """Warm-started Gauss-Newton forward kinematics of one sample.

    Gauss-Newton from ``q (4,)`` (updated in place) to the pose that closes the loops at
    ``theta (6,)``; the Jacobian of the residuals is ``J_EE A / L``. Returns ``(iterations,
    max |residual| before the last step)``; ``iterations == max_iter`` means no convergence. The
    other arguments are scratch (``warm (6,)``: the parasitic solve's warm start, updated).
    """
    crank_vectors(C, theta, GS)
    for k in range(6):
        lengths[k] = C[k, L]
    worst = 0.0
    for it in range(max_iter):
        ee_pose(P, q, False, x6, R, E, A, Phi_q, H, H, trig, warm)
        coupler_vectors(C, x6[:3], R, GS, r_M, SM)
        worst = 0.0
        for k in range(6):
            sm2 = SM[k, 0] ** 2 + SM[k, 1] ** 2 + SM[k, 2] ** 2
            res[k] = (sm2 - lengths[k] ** 2) / (2 * lengths[k])
            worst = max(worst, abs(res[k]))
        jacobians(C, A, r_M, SM, lengths, J_EE, J)
        gram(J, G)
        cholesky(G, Lf)
        for j in range(4):
            s = 0.0
            for k in range(6):
                s += J[k, j] * res[k]
            step[j] = s
        cholesky_solve(Lf, step)
        big = 0.0
        for j in range(4):
            q[j] -= step[j]
            big = max(big, abs(step[j]))
        if big < step_tol:
            return it + 1, worst
    return max_iter, worst
