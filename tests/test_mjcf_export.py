"""``rapm mjcf``: the closed-loop RAPM in MuJoCo, driven by the DeNOC torques, replays the chew."""

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import rapm_pin as rp
from rapm_pin.mjcf_export import mandible_joint_values, mjcf_string, plane_frame
from rapm_pin.pinocchio_model import PinocchioRAPM

RAPM = str(Path(sys.executable).parent / "rapm")
SAMPLES = (0, 700, 1000, 2345, 3100, 4000)


@pytest.fixture(scope="module")
def mj(mech):
    model = mujoco.MjModel.from_xml_string(mjcf_string(mech))
    return model, mujoco.MjData(model)


@pytest.fixture(scope="module")
def chew(mech, traj):
    return rp.inverse_dynamics(mech, traj, method="denoc")  # the package's torques


@pytest.fixture(scope="module")
def state(mech, traj, mj):
    """MuJoCo qpos, qvel, qacc of chew sample k, through Pinocchio's state completion."""
    model_mj = mj[0]
    pr = PinocchioRAPM.from_mechanism(mech)
    model, data = pr.model, pr.model.createData()
    C, (u, w, n) = plane_frame(mech)
    frame = model.getFrameId("mandible")

    def at(k):
        seed = pr.seed_configuration(traj.q[k : k + 1])[0]
        s = pr.rapm.complete_state(seed, traj.qd[k], traj.qdd[k])
        qpos, qvel, qacc = np.zeros(model_mj.nq), np.zeros(model_mj.nv), np.zeros(model_mj.nv)
        for j in range(1, model.njoints):
            if model.names[j] in ("PX", "PY", "PZ", "RX", "RY", "RZ"):
                continue  # the MJCF's mandible has its four plane joints instead
            joint = model_mj.joint(model.names[j])
            qpos[joint.qposadr[0]] = s.q[model.joints[j].idx_q]
            qvel[joint.dofadr[0]] = s.v[model.joints[j].idx_v]
            qacc[joint.dofadr[0]] = s.a[model.joints[j].idx_v]
        pin.forwardKinematics(model, data, s.q, s.v, s.a)
        pin.updateFramePlacements(model, data)
        R, p = data.oMf[frame].rotation, data.oMf[frame].translation
        lwa = pin.LOCAL_WORLD_ALIGNED
        twist = pin.getFrameVelocity(model, data, frame, lwa)
        omega, alpha = twist.angular, pin.getFrameAcceleration(model, data, frame, lwa).angular
        r = R @ C
        C_d = twist.linear + np.cross(omega, r)
        C_dd = (
            pin.getFrameClassicalAcceleration(model, data, frame, lwa).linear
            + np.cross(alpha, r)
            + np.cross(omega, np.cross(omega, r))
        )
        # omega = phi_d n + psi_d a, a = R e_y the condyle axis (turning about n)
        B = np.column_stack([n, R[:, 1]])
        rates = np.linalg.lstsq(B, omega, rcond=None)[0]
        accs = np.linalg.lstsq(B, alpha - rates[0] * rates[1] * np.cross(n, R[:, 1]), rcond=None)[0]
        values = mandible_joint_values(mech, p[None], R[None])[0]
        for k_, name in enumerate(("hkp_u", "hkp_w", "hkp_n", "hkp_axis")):
            joint = model_mj.joint(name)
            qpos[joint.qposadr[0]] = values[k_]
            qvel[joint.dofadr[0]] = (u @ C_d, w @ C_d, *rates)[k_]
            qacc[joint.dofadr[0]] = (u @ C_dd, w @ C_dd, *accs)[k_]
        return qpos, qvel, qacc

    return at


def _load(mj, qpos, qvel, tau, bite):
    """Set the state and the motor torques; the bite force as a body wrench on the mandible."""
    model, data = mj
    data.qpos[:], data.qvel[:], data.ctrl[:] = qpos, qvel, tau
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mandible = model.body("mandible").id
    data.xfrc_applied[:] = 0.0
    r = data.site("bite_point").xpos - data.xipos[mandible]
    data.xfrc_applied[mandible] = np.concatenate([bite, np.cross(r, bite)])
    mujoco.mj_forward(model, data)


def _bite_generalised_force(mj):
    """The bite's wrench on the mandible (``_load``) as joint forces ``(nv,)``."""
    model, data = mj
    out = np.zeros(model.nv)
    mandible = model.body("mandible").id
    force, moment = np.split(data.xfrc_applied[mandible], 2)
    mujoco.mj_applyFT(model, data, force, moment, data.xipos[mandible], mandible, out)
    return out


def test_the_mjcf_is_the_closed_mechanism(mech, mj, state, traj):
    model, data = mj
    assert (model.nq, model.nv, model.nu, model.neq) == (22, 22, 6, 6)  # 4 + 6 x 3 joints
    assert [model.actuator(i).name for i in range(6)] == list(mech.chain_names)
    assert [model.equality(i).name for i in range(6)] == [f"loop_{c}" for c in mech.chain_names]
    total = mech.end_effector.mass + sum(c.crank_mass + c.coupler_mass for c in mech.chains)
    assert model.body_subtreemass[0] == pytest.approx(total, rel=1e-15)
    for k in SAMPLES:  # the chew's states close the six loops, both condyles on the plane
        _load(mj, *state(k)[:2], np.zeros(6), np.zeros(3))
        assert np.abs(data.efc_pos).max() < 1e-14
        J = data.efc_J.reshape(data.nefc, model.nv)
        assert np.abs(J @ data.qvel).max() < 1e-13
        for side in ("L", "R"):
            point = data.site(f"condyle_{side}").xpos
            assert point[2] == pytest.approx(mech.hkp.p1 * point[0] + mech.hkp.p2, abs=1e-15)
        for c in mech.chains:  # the loop's two ends, as sites
            tip, on_ee = data.site(f"{c.name}_M_coupler").xpos, data.site(f"{c.name}_M_ee").xpos
            assert np.abs(tip - on_ee).max() < 1e-15
        incisor = data.site("incisor").xpos
        want = rp.kinematics.incisor_position(mech, traj.q[k : k + 1])[0]
        np.testing.assert_allclose(incisor, want, atol=1e-15)


def test_rigid_dynamics_of_the_mjcf_gives_the_chews_accelerations(mech, mj, state, traj, chew):
    """MuJoCo's M, bias, motors and constraint rows, solved rigid, give the chew's accelerations.

    The KKT system with the drift from mj_jacDot, driven by the DeNOC torques.
    """
    model, data = mj
    task = [model.joint(j).dofadr[0] for j in ("hkp_u", "hkp_w", "hkp_n", "hkp_axis")]
    for k in SAMPLES:
        qpos, qvel, qacc = state(k)
        _load(mj, qpos, qvel, chew.tau[k], traj.bite_force[k])
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        J = data.efc_J.reshape(data.nefc, model.nv)
        drift = []
        for c in mech.chains:  # the loops' drift: the two ends' Jacobian rates, mj_jacDot
            rows = []
            for end in (f"{c.name}_M_coupler", f"{c.name}_M_ee"):
                jac_dot = np.zeros((3, model.nv))
                body = model.site(end).bodyid[0]
                mujoco.mj_jacDot(model, data, jac_dot, None, data.site(end).xpos, body)
                rows.append(jac_dot @ qvel)
            drift.append(rows[0] - rows[1])
        external = _bite_generalised_force(mj)
        rhs = data.qfrc_actuator + external + data.qfrc_passive - data.qfrc_bias
        K = np.block([[M, -J.T], [J, np.zeros((J.shape[0],) * 2)]])
        a = np.linalg.solve(K, np.concatenate([rhs, -np.concatenate(drift)]))[: model.nv]
        scale = np.abs(qacc).max() + 1.0
        assert np.abs(a - qacc).max() < 1e-9 * scale, k  # every joint, not only the task
        np.testing.assert_allclose(a[task], qacc[task], atol=1e-9 * scale)


def test_inverse_inverts_forward(mech, mj, state, traj, chew):
    model, data = mj
    for k in SAMPLES:
        _load(mj, *state(k)[:2], chew.tau[k], traj.bite_force[k])
        applied = data.qfrc_actuator + _bite_generalised_force(mj)
        scale = np.abs(applied).max() + np.abs(data.qfrc_bias).max()  # gravity: about 3 N
        mujoco.mj_inverse(model, data)  # at mj_forward's qacc: the forces that caused it
        np.testing.assert_allclose(data.qfrc_inverse, applied, atol=1e-11 * scale)


def test_a_short_simulation_follows_the_chew(mech, mj, state, traj, chew):
    """0.3 s of mj_step (RK4, 1 ms, torques held per step) follow the chew.

    MuJoCo's soft loops stretch by micrometres, so the replay stays within a fraction of a mm.
    """
    model, data = mj
    _load(mj, *state(0)[:2], chew.tau[0], traj.bite_force[0])
    mandible = model.body("mandible").id
    worst = 0.0
    for k in range(300):
        data.ctrl[:] = chew.tau[k]
        mujoco.mj_kinematics(model, data)
        r = data.site("bite_point").xpos - data.xipos[mandible]
        data.xfrc_applied[mandible] = np.concatenate(
            [traj.bite_force[k], np.cross(r, traj.bite_force[k])]
        )
        mujoco.mj_step(model, data)
        if (k + 1) % 50 == 0:
            mujoco.mj_kinematics(model, data)
            want = rp.kinematics.incisor_position(mech, traj.q[k + 1 : k + 2])[0]
            worst = max(worst, np.abs(data.site("incisor").xpos - want).max())
    print(f"largest incisor deviation over 0.3 s: {worst:.2e} m")
    assert worst < 2e-4  # the incisor travels 16 mm vertically


def test_the_packages_own_mjcf_reader_gives_the_denoc_torques(
    tmp_path, mech, mj, state, traj, chew
):
    """Another route: the generic layer's MJCF loader (MuJoCo's compiler, rp.load_closed_loop)."""
    path = tmp_path / "rapm.xml"
    path.write_text(mjcf_string(mech))
    cm = rp.load_closed_loop(path)
    assert (cm.n_rows, cm.n_independent_rows, cm.mobility) == (18, 18, 4)
    assert list(cm.actuated) == [f"{c}_crank" for c in mech.chain_names]
    model = cm.model
    bite = model.getFrameId("bite_point")
    for k in SAMPLES:
        qpos, qvel, qacc = state(k)
        # MuJoCo's coordinates -> Pinocchio's (the loader's map: qvel = T v, qacc = T a + T_dot v)
        q = cm.mujoco.q(qpos)
        T = cm.mujoco.velocity_map(q)
        v = np.linalg.solve(T, qvel)
        a = np.linalg.solve(T, qacc - cm.mujoco.qacc(q, v, np.zeros(model.nv)))
        r = cm.inverse_dynamics(q, v, a, forces=[(bite, traj.bite_force[k])])
        scale = np.abs(chew.tau[k]).max()
        np.testing.assert_allclose(r.tau, chew.tau[k], atol=1e-10 * scale)  # minimum norm both


def test_cli_writes_the_file_once(tmp_path):
    out = tmp_path / "rapm.xml"
    toml = rp.mechanism.reference_mechanism_path()
    r = subprocess.run([RAPM, "mjcf", str(toml), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert mujoco.MjModel.from_xml_path(str(out)).nu == 6
    assert out.read_text() == mjcf_string(rp.load_mechanism(toml))
    r = subprocess.run([RAPM, "mjcf", str(toml), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--force" in r.stderr


def test_a_model_mujoco_refuses_is_not_written(tmp_path, mech, monkeypatch):
    from rapm_pin import mjcf_export

    broken = mjcf_string(mech).replace('mass="0.3"', 'mass="-0.3"', 1)
    assert broken != mjcf_string(mech)
    monkeypatch.setattr(mjcf_export, "mjcf_string", lambda m: broken)
    with pytest.raises(rp.MechanismError, match=r"rapm_reference\.toml: MuJoCo refuses its MJCF"):
        mjcf_export.write_mjcf(mech, tmp_path / "rapm.xml")
    assert list(tmp_path.iterdir()) == []
