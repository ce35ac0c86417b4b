"""An independent reference for the torques on curved HKP surfaces (issue 26): MuJoCo.

MuJoCo has no point-on-surface constraint, so the test closes the mechanism itself around
MuJoCo's dynamics of the tree (``mjcf_string(..., hkp_joints=False)``: the URDF tree with the
mandible's six free joints ``PX..RZ``):

- positions: Newton on the loop-closure residuals (MuJoCo's sites ``<chain>_M_coupler``,
  ``<chain>_M_ee``) and the surface residuals ``Z - f(X, Y)`` at MuJoCo's condyle sites, with
  the task joints ``PX, PY, RX, RY`` held at the chew's pose and started from home (no
  kinematics of the package);
- velocities and accelerations: the same rows from ``mj_jacSite`` and their drift from
  ``mj_jacDot`` plus the surface's curvature term, all written out here;
- dynamics: MuJoCo's inverse dynamics of the tree (``mj_rne``: ``M a + bias``), the bite force
  as ``J_bite^T f``, and the minimum-norm motor torques of the null-space projection.

The surface polynomial ``f``, its gradient and Hessian are written out in this file, not taken
from ``rapm_pin.surfaces``. MuJoCo does not know the package's kinematics, DeNOC recursion or
Newton solve of the parasitic motion; what is shared is the mechanism's geometry and inertia
(the MJCF is written from the mechanism file).
"""

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_curved_surfaces import EXAMPLE, mirrored, through_home, with_surfaces

import rapm_pin as rp
from rapm_pin.mjcf_export import mjcf_string

RAPM = str(Path(sys.executable).parent / "rapm")
SAMPLES = (0, 400, 700, 1000, 1500, 2345, 3100, 4000)
TASK_JOINTS = ("PX", "PY", "RX", "RY")  # X, Y, alpha, beta (R = Rx Ry Rz, Eq. 2)


def f_height(c, x, y):
    """The HKP surface ``Z = c0 + c1 X + c2 Y + c3 X^2 + c4 X Y + c5 Y^2`` (written out)."""
    return c[0] + c[1] * x + c[2] * y + c[3] * x**2 + c[4] * x * y + c[5] * y**2


def f_gradient(c, x, y):
    return np.array([c[1] + 2 * c[3] * x + c[4] * y, c[2] + c[4] * x + 2 * c[5] * y])


def f_hessian(c):
    return np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])


class MujocoReference:
    """The rigid closed mechanism around MuJoCo's tree dynamics (see the module docstring)."""

    def __init__(self, mech):
        self.mech = mech
        self.model = mujoco.MjModel.from_xml_string(mjcf_string(mech, hkp_joints=False))
        self.data = mujoco.MjData(self.model)
        m = self.model
        assert m.nq == m.nv == 24 and not m.dof_damping.any() and not m.dof_armature.any()
        self.task = [m.joint(j).dofadr[0] for j in TASK_JOINTS]
        self.free = [k for k in range(m.nv) if k not in self.task]
        self.cranks = [m.joint(f"{c}_crank").dofadr[0] for c in mech.chain_names]
        self.loops = [(f"{c}_M_coupler", f"{c}_M_ee") for c in mech.chain_names]
        self.coefficients = [np.asarray(c, float) for c in mech.hkp.coefficients]

    def _site(self, name):
        jac = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jac, None, self.model.site(name).id)
        return self.data.site(name).xpos.copy(), jac

    def _site_drift(self, name):
        """``Jdot v`` of a site (mj_jacDot; needs mj_forward at the state)."""
        jac_dot = np.zeros((3, self.model.nv))
        site = self.model.site(name)
        mujoco.mj_jacDot(
            self.model, self.data, jac_dot, None, self.data.site(name).xpos, site.bodyid[0]
        )
        return jac_dot @ self.data.qvel

    def rows(self):
        """Residuals ``(20,)``, rows ``(20, nv)``, HKP force rows ``(2, nv)`` (unit normals)."""
        residual, rows, hkp = [], [], []
        for tip, on_ee in self.loops:
            (p_a, J_a), (p_b, J_b) = self._site(tip), self._site(on_ee)
            residual.append(p_a - p_b)
            rows.append(J_a - J_b)
        for c, side in zip(self.coefficients, "LR"):
            p, J = self._site(f"condyle_{side}")
            g = np.array([*-f_gradient(c, p[0], p[1]), 1.0])
            residual.append([p[2] - f_height(c, p[0], p[1])])
            rows.append((g @ J)[None])
            hkp.append(g @ J / np.linalg.norm(g))
        return np.concatenate(residual), np.vstack(rows), np.array(hkp)

    def drift(self, v):
        """``(20,)``: ``d/dt(rows) v``, loops from mj_jacDot, surfaces with ``-v_xy^T H v_xy``."""
        out = [self._site_drift(a) - self._site_drift(b) for a, b in self.loops]
        for c, side in zip(self.coefficients, "LR"):
            p, J = self._site(f"condyle_{side}")
            g = np.array([*-f_gradient(c, p[0], p[1]), 1.0])
            v_xy = (J @ v)[:2]
            out.append([g @ self._site_drift(f"condyle_{side}") - v_xy @ f_hessian(c) @ v_xy])
        return np.concatenate(out)

    def _forward(self, qpos, qvel=None):
        self.data.qpos[:] = qpos
        self.data.qvel[:] = 0.0 if qvel is None else qvel
        mujoco.mj_forward(self.model, self.data)

    def close(self, q, qpos):
        """Newton on the 20 residuals over the non-task joints, the task joints at ``q (4,)``."""
        qpos = qpos.copy()
        qpos[self.task] = q
        for _ in range(30):
            self._forward(qpos)
            residual, A, _ = self.rows()
            if np.abs(residual).max() < 1e-15:
                return qpos
            qpos[self.free] -= np.linalg.solve(A[:, self.free], residual)
        raise AssertionError(f"no closure: residual {np.abs(residual).max():.2e}")

    def balance(self, q, qd, qdd, bite, qpos):
        """The closed state at a chew sample and what the motors and reactions must supply.

        Returns:
            ``(qpos, v, A, hkp_rows, rhs)``: ``rhs = M a + bias - J_bite^T f`` ``(nv,)``,
            to be met by ``B tau + J_loop^T lambda + sum_k J_k^T F_k`` (``F_k`` at condyle k).
        """
        qpos = self.close(q, qpos)
        nv = self.model.nv
        _, A, _ = self.rows()
        v = np.zeros(nv)
        v[self.task] = qd
        v[self.free] = np.linalg.solve(A[:, self.free], -A[:, self.task] @ qd)
        self._forward(qpos, v)
        _, A, hkp_rows = self.rows()
        assert np.abs(A @ v).max() < 1e-14
        a = np.zeros(nv)
        a[self.task] = qdd
        a[self.free] = np.linalg.solve(A[:, self.free], -self.drift(v) - A[:, self.task] @ qdd)
        self.data.qacc[:] = a
        inverse = np.zeros(nv)
        mujoco.mj_rne(self.model, self.data, 1, inverse)  # M a + bias (Coriolis and gravity)
        _, J_bite = self._site("bite_point")
        return qpos, v, A, hkp_rows, inverse - J_bite.T @ bite

    def actuation(self):
        """``B (nv, 6)``: the motors' generalised forces per unit crank torque."""
        B = np.zeros((self.model.nv, 6))
        B[self.cranks, range(6)] = 1.0
        return B

    def torques(self, q, qd, qdd, bite, qpos):
        """Minimum-norm motor torques ``(6,)``, HKP normal forces ``(2,)``, closed ``qpos``."""
        qpos, _, A, hkp_rows, rhs = self.balance(q, qd, qdd, bite, qpos)
        # project on the tangent space (null space of all 20 rows): minimum-norm torques
        null = np.linalg.svd(A)[2][A.shape[0] :].T  # (nv, 4)
        B = self.actuation()
        tau = np.linalg.pinv(null.T @ B) @ (null.T @ rhs)
        reactions = np.vstack([A[:18], hkp_rows]).T
        lam = np.linalg.lstsq(reactions, rhs - B @ tau, rcond=None)[0]
        assert np.abs(reactions @ lam - (rhs - B @ tau)).max() < 1e-12 * np.abs(rhs).max()
        return tau, lam[18:], qpos

    def torques_with_friction(self, q, qd, qdd, bite, qpos, normal_forces):
        """The torques the chains need ``(6,)`` given the HKP normal forces ``N (2,)``.

        At condyle k the base pushes ``N_k n_k`` and rubs ``T_k = -mu |N_k| v_k /
        sqrt(|v_k|^2 + v_s^2)`` (docs/methods.md, written out here); the six crank torques and
        the 18 loop forces then follow uniquely from the 24 balance equations.

        Returns:
            ``(tau_dyn (6,), crank rates (6,), qpos)``.
        """
        qpos, v, A, hkp_rows, rhs = self.balance(q, qd, qdd, bite, qpos)
        mu, v_s = self.mech.hkp.friction, self.mech.hkp.friction_velocity
        for k, side in enumerate("LR"):
            _, J = self._site(f"condyle_{side}")
            v_k = J @ v
            T_k = -mu * abs(normal_forces[k]) * v_k / np.sqrt(v_k @ v_k + v_s**2)
            rhs = rhs - hkp_rows[k] * normal_forces[k] - J.T @ T_k
        x = np.linalg.solve(np.column_stack([self.actuation(), A[:18].T]), rhs)
        return x[:6], v[self.cranks], qpos


def check_against_mujoco(mech, traj, samples, rtol):
    ref = MujocoReference(mech)
    sol = rp.inverse_dynamics(mech, traj, method="denoc")
    qpos = np.zeros(ref.model.nq)  # home: the first closure starts there, the next warm
    tau_scale, hkp_scale = np.abs(sol.tau).max(), np.abs(sol.hkp_force).max()
    worst = [0.0, 0.0]
    for k in samples:
        tau, hkp, qpos = ref.torques(traj.q[k], traj.qd[k], traj.qdd[k], traj.bite_force[k], qpos)
        worst[0] = max(worst[0], np.abs(tau - sol.tau[k]).max() / tau_scale)
        worst[1] = max(worst[1], np.abs(hkp - sol.hkp_force[k]).max() / hkp_scale)
        # the crank angles of MuJoCo's closure are the package's
        crank = qpos[ref.cranks]
        np.testing.assert_allclose(crank, sol.theta[k], rtol=0, atol=1e-12)
    print(f"MuJoCo vs DeNOC: tau {worst[0]:.2e}, HKP forces {worst[1]:.2e} (relative)")
    assert worst[0] <= rtol and worst[1] <= rtol
    return worst


def test_mujoco_gives_the_denoc_torques_on_the_curved_chew():
    """The example eminence (Z'' = 16 /m): every 250th sample of the reference chew."""
    samples = range(0, 5001, 250)
    check_against_mujoco(rp.load_mechanism(EXAMPLE), rp.reference_trajectory(), samples, 1e-9)


def test_mujoco_gives_the_denoc_torques_on_the_plane(mech, traj):
    """The same route on the paper's plane (the reference's HKPs written as a quadric row)."""
    check_against_mujoco(mech, traj, SAMPLES[::2], 1e-9)


def mirrored_surfaces(c3, c4, c5, c2):
    """The reference mechanism on a quadric through the home contact, mirrored left/right."""
    left = through_home(c3, c4, c5, c2)
    return rp.mechanism.mechanism_from_dict(with_surfaces(left, mirrored(left)), "surface")


@pytest.mark.parametrize(
    "c3, c4, c5, c2", [(-15.0, 3.0, -4.0, 0.05), (18.0, -4.5, 2.5, -0.08), (5.0, 0.0, 5.0, 0.0)]
)
def test_mujoco_gives_the_denoc_torques_on_other_surfaces(c3, c4, c5, c2):
    """Surfaces curved in X, Y and across (c4), tilted in Y (c2)."""
    traj = rp.reference_trajectory(duration=0.4)
    check_against_mujoco(mirrored_surfaces(c3, c4, c5, c2), traj, (0, 100, 200, 300, 399), 1e-9)


#: The coefficient ranges of test_curved_surfaces' hypothesis surfaces (1/m, 1/m, 1/m, -).
RANGES = {"c3": (-20.0, 20.0), "c4": (-5.0, 5.0), "c5": (-5.0, 5.0), "c2": (-0.1, 0.1)}


@given(**{name: st.floats(*bounds) for name, bounds in RANGES.items()})
def test_mujoco_gives_the_denoc_torques_on_random_surfaces(c3, c4, c5, c2):
    """Hypothesis-generated surfaces through the home contact."""
    traj = rp.reference_trajectory(duration=0.4)
    check_against_mujoco(mirrored_surfaces(c3, c4, c5, c2), traj, (0, 150, 300, 399), 1e-9)


def test_mujoco_gives_the_denoc_torques_with_friction_on_the_curved_chew():
    """HKP friction (mu 0.1) and motor friction on the curved chew.

    Given the DeNOC's normal forces, MuJoCo's balance with the friction law written out gives
    the torques the chains need (``sol.tau - sol.tau_friction``) and the motors' friction
    ``b theta_d + c tanh(theta_d / w)``; no nearby pair of normal forces needs smaller torques.
    """
    from conftest import FRICTION

    mech = rp.load_mechanism(EXAMPLE).with_friction(**FRICTION)
    ref = MujocoReference(mech)
    traj = rp.reference_trajectory()
    sol = rp.inverse_dynamics(mech, traj, method="denoc")
    scale = np.abs(sol.tau).max()
    qpos, worst = np.zeros(ref.model.nq), 0.0
    b, c, w = (
        FRICTION["viscous_friction"],
        FRICTION["coulomb_friction"],
        FRICTION["coulomb_velocity"],
    )
    for k in range(0, 5001, 500):
        args = (traj.q[k], traj.qd[k], traj.qdd[k], traj.bite_force[k])
        N = sol.hkp_force[k]
        tau_dyn, rates, qpos = ref.torques_with_friction(*args, qpos, N)
        worst = max(worst, np.abs(tau_dyn - (sol.tau[k] - sol.tau_friction[k])).max() / scale)
        np.testing.assert_allclose(
            sol.tau_friction[k], b * rates + c * np.tanh(rates / w), rtol=0, atol=1e-14
        )
        best = np.linalg.norm(tau_dyn)
        for angle in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
            step = 1e-3 * np.abs(sol.hkp_force).max() * np.array([np.cos(angle), np.sin(angle)])
            other = ref.torques_with_friction(*args, qpos, N + step)[0]
            assert np.linalg.norm(other) >= best * (1 - 1e-12), (k, angle)
    print(f"MuJoCo vs DeNOC with friction: tau {worst:.2e} (relative)")
    assert worst <= 1e-9


def test_mjcf_of_curved_surfaces_is_refused_by_name(tmp_path):
    """No MJCF that would not be the mechanism: one line naming the file, why, what instead."""
    out = tmp_path / "curved.xml"
    r = subprocess.run([RAPM, "mjcf", str(EXAMPLE), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("rapm mjcf: error: ")
    assert (
        'rapm_curved_eminence.toml: no MJCF for curved HKP surfaces (hkp.surface = "quadric"): '
        "MuJoCo has no point-on-surface constraint" in r.stderr
    )
    assert "`rapm simulate`" in r.stderr and "`rapm urdf`" in r.stderr
    assert list(tmp_path.iterdir()) == []
    # the tree without the HKPs is MuJoCo's model of the same bodies
    model = mujoco.MjModel.from_xml_string(
        mjcf_string(rp.load_mechanism(EXAMPLE), hkp_joints=False)
    )
    assert (model.nq, model.nu, model.neq) == (24, 6, 6)
    assert [model.joint(k).name for k in range(6)] == ["PX", "PY", "PZ", "RX", "RY", "RZ"]
