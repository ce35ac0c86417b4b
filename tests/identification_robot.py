"""An independent test robot for identification: not the package's excitation, not its model.

- ``asymmetric_robot``: the reference mechanism with every chain's inertial values perturbed
  on its own (crank, coupler and motor friction differ left/right), full crank and mandible
  inertia tensors (products of inertia from a random rotation of the principal axes);
- ``multisine_motion``: sums of sines at incommensurate random frequencies with random phases,
  scaled into the reference chew's range (no ``rapm excite``, no rest at the ends needed);
- ``robot_measurements``: the torques of the true robot by the Pinocchio method (the URDF tree
  and its constraint models, independent of the DeNOC regressor the identification uses) plus
  the motor friction, 17-bit quantised crank angles without rates, 1 % torque noise.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import rapm_pin as rp
from rapm_pin import kinematics
from rapm_pin.identification import motor_friction
from rapm_pin.identification.parameters import friction_speeds

ENCODER_BITS = 17
#: Noise of each motor's torque: this fraction of the motor's largest torque (standard deviation).
TORQUE_NOISE = 0.01
CENTRE = np.array([0.0017, 0.0, 0.0, 0.09])
#: Peak deviation of each task coordinate from the centre (inside the reference workspace).
AMPLITUDE = np.array([0.0017, 0.0024, 0.024, 0.085])


def _rotation(rng, angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def asymmetric_robot(mech, seed=5, spread=0.3):
    """The "true" robot: each chain's bodies and motor friction perturbed independently.

    Args:
        mech: the nominal mechanism.
        seed: random seed.
        spread: relative perturbation of masses and principal moments.

    Returns:
        ``(true_mech, viscous (6,), coulomb (6,))``.
    """
    rng = np.random.default_rng(seed)

    def f(n=None):
        return 1.0 + rng.uniform(-spread, spread, n)

    chains = []
    for c in mech.chains:
        p = np.sort(np.linalg.eigvalsh(np.asarray(c.crank_com_inertia)) * f(3))
        p[2] = min(p[2], 0.95 * (p[0] + p[1]))
        R = _rotation(rng, rng.uniform(0.05, 0.3))
        It = c.coupler_inertia[1] * f()
        chains.append(
            dataclasses.replace(
                c,
                crank_mass=c.crank_mass * f(),
                crank_inertia=R @ np.diag(p) @ R.T,
                coupler_mass=c.coupler_mass * f(),
                coupler_inertia=np.array([0.0, It, It]),
            )
        )
    ee = mech.end_effector
    I0 = np.asarray(ee.com_inertia)
    Sigma = 0.5 * np.trace(I0) * np.eye(3) - I0
    R = _rotation(rng, 0.2)
    Sigma = R @ np.diag(np.linalg.eigvalsh(Sigma) * f(3)) @ R.T
    I = np.trace(Sigma) * np.eye(3) - Sigma
    ee = dataclasses.replace(ee, mass=ee.mass * f(), com_inertia=0.5 * (I + I.T))
    true = dataclasses.replace(mech, chains=tuple(chains), end_effector=ee, sha256="")
    viscous = rng.uniform(1e-3, 6e-3, 6)
    coulomb = rng.uniform(1e-3, 6e-3, 6)
    return true, viscous, coulomb


def multisine_motion(duration, rate, seed, n_sines=6, f_lo=0.3, f_hi=2.5, bite=True):
    """Sums of sines with random frequencies and phases per task coordinate.

    Args:
        duration: s.
        rate: Hz.
        seed: random seed.
        n_sines: sines per coordinate.
        f_lo: lowest frequency (Hz).
        f_hi: highest frequency (Hz).
        bite: with the reference chew's bite force pattern (else none).

    Returns:
        An ``rp.Trajectory`` with analytic derivatives.
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, int(round(duration * rate)) + 1)
    w = 2 * np.pi * rng.uniform(f_lo, f_hi, size=(4, n_sines))
    a = rng.uniform(0.3, 1.0, size=(4, n_sines))
    a *= (AMPLITUDE / a.sum(axis=1))[:, None]  # the peak never exceeds AMPLITUDE
    arg = t[:, None, None] * w + rng.uniform(0, 2 * np.pi, size=(4, n_sines))
    q = CENTRE + np.einsum("jk,njk->nj", a, np.sin(arg))
    qd = np.einsum("jk,njk->nj", a * w, np.cos(arg))
    qdd = -np.einsum("jk,njk->nj", a * w**2, np.sin(arg))
    f = rp.trajectory.reference_bite_force(t) if bite else np.zeros((t.size, 3))
    return rp.Trajectory(t, q, qd, qdd, f)


def robot_torques(true, viscous, coulomb, traj):
    """Exact motor torques of the true robot (Pinocchio method plus motor friction).

    Returns:
        ``tau (N, 6)`` and the ``Solution``.
    """
    sol = rp.inverse_dynamics(true, traj, method="pinocchio")
    w = friction_speeds(true)
    return sol.tau + motor_friction(sol.theta_d, viscous, coulomb, w), sol


def robot_measurements(true, viscous, coulomb, traj, seed=1):
    """What the robot's encoders and current sensors give: quantised angles, noisy torques.

    Returns:
        ``theta (N, 6)`` (17-bit), ``tau (N, 6)`` (1 % noise) and the exact ``Solution``.
    """
    tau, sol = robot_torques(true, viscous, coulomb, traj)
    step = 2 * np.pi / 2**ENCODER_BITS
    theta = np.round(sol.theta / step) * step
    rng = np.random.default_rng(seed)
    noisy = tau + rng.normal(size=tau.shape) * TORQUE_NOISE * np.abs(tau).max(axis=0)
    return theta, noisy, sol


def projected_truth(true, viscous, coulomb, traj):
    """The true robot's projected torques ``J_theta1^T tau``, total and velocity/acceleration part.

    By the Pinocchio method (independent of the regressor): the total on ``traj`` and the part
    the motion adds to the static one (the same poses and bite force at rest).

    Returns:
        ``(total (N, 4), dynamic (N, 4))``.
    """
    tau, sol = robot_torques(true, viscous, coulomb, traj)
    rest = rp.Trajectory(traj.t, traj.q, 0 * traj.qd, 0 * traj.qdd, traj.bite_force)
    tau_s, _ = robot_torques(true, viscous, coulomb, rest)
    J = kinematics.chain_kinematics(true, kinematics.ee_motion(true, traj.q, traj.qd)).J_theta1
    total = np.einsum("nki,nk->ni", J, tau)
    return total, total - np.einsum("nki,nk->ni", J, tau_s)


def projected_errors(mech, pi_model, truth, traj):
    """Per task coordinate, RMS error over RMS truth of a model's projected torques.

    Args:
        mech: the nominal mechanism (geometry).
        pi_model: the model's full parameter vector.
        truth: ``projected_truth`` of the motion.
        traj: the motion.

    Returns:
        ``{"total": (4,), "dynamic": (4,)}``.
    """
    from rapm_pin.identification import denoc_regressor

    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, traj.bite_force)
    static = denoc_regressor(mech, traj.q, 0 * traj.qd, 0 * traj.qdd, traj.bite_force)
    model_total = reg.predict(pi_model)
    model = {"total": model_total, "dynamic": model_total - static.predict(pi_model)}
    return {
        k: np.sqrt(np.mean((model[k] - tr) ** 2, 0) / np.mean(tr**2, 0))
        for k, tr in zip(("total", "dynamic"), truth)
    }
