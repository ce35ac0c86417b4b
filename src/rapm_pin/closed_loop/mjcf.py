"""Closed-loop models from MJCF files, as MuJoCo's own compiler means them.

MuJoCo (the ``mujoco`` package) is the reference implementation of MJCF: it resolves
``<default>`` classes and ``childclass``, degrees or radians, ``euler``/``axisangle``/``xyaxes``
orientations, sites, inertia from (mesh) geoms and keyframes. :func:`load_mjcf` lets it compile
the file and builds the Pinocchio tree from the compiled arrays, body by body:

* body ``b`` sits at ``body_pos, body_quat`` in its parent; each of its joints turns (slides)
  about ``jnt_axis`` through ``jnt_pos`` in the body frame, by ``qpos - qpos0`` (``qpos0``: the
  joint's ``ref``). The Pinocchio joint is placed at the anchor, pre-rotated by ``-ref``, so that
  Pinocchio's ``q`` *is* MuJoCo's ``qpos`` for hinges and slides; ball and free joints differ only
  in the quaternion order (MuJoCo ``w x y z``, Pinocchio ``x y z w``) and, for a free joint, in
  the linear velocity (MuJoCo: world axes, Pinocchio: body axes), see :class:`MujocoReference`;
* a body without joints is welded to its parent (its inertia added there, a ``BODY`` frame kept);
* inertia ``body_mass, body_ipos, body_iquat, body_inertia``; ``dof_armature``,
  ``dof_damping``, ``jnt_stiffness`` and ``qpos_spring``; ``opt.gravity``.

Equality constraints (active at ``qpos0``) become rows: ``connect`` (body or site form) a
``CONTACT_3D`` between the two anchors (``eq_data[0:3]`` on body 1, ``eq_data[3:6]`` on body 2,
computed by the compiler) in ``LOCAL_WORLD_ALIGNED``; ``weld`` a ``CONTACT_6D`` between the frame
``relpose`` on body 1 and the anchor on body 2; ``joint`` a :class:`~.constraints.JointCoupling`
(``polycoef``). MuJoCo's soft-constraint parameters (``solref``, ``solimp``) are not used: the
rows are rigid. Actuators with a joint or fixed-tendon transmission form the actuation matrix
(``gear`` times the tendon coefficients); ``tau`` is the actuator force MuJoCo calls
``actuator_force`` (its gain and bias, ``ctrl`` and ranges are kept in :class:`MujocoReference`).

Then :func:`check_against_mujoco` compares the built model with MuJoCo at ``qpos0``, every
keyframe and random configurations near ``qpos0``: body poses, mass matrix, bias and passive
forces, constraint residuals (and the Jacobians of connect and joint rows), actuation. A
mismatch is a ``ConstraintModelError`` naming the body, joint, constraint or actuator. What has
no rigid-body equivalent (spatial tendons with force, explicit contact pairs, plugins, dry
friction, gravity compensation, fluid forces, tendon equalities, other transmissions) is refused
naming the element, or with ``strict=False`` dropped with a warning that lists it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..errors import ConstraintModelError
from .constraints import JointCoupling
from .model import ConstrainedModel

if TYPE_CHECKING:
    import mujoco

#: the built model agrees with MuJoCo to this, relative to the size of each compared quantity
MUJOCO_RTOL = 1e-9
#: random configurations of the load-time check (besides ``qpos0`` and the keyframes)
N_RANDOM_CHECKS = 2


def _mujoco():
    import mujoco  # the reference compiler of MJCF; only this loader needs it

    return mujoco


@dataclass
class MujocoReference:
    """The compiled MuJoCo model behind a :class:`ConstrainedModel` and the maps between them.

    Attributes:
        model: the ``mujoco.MjModel`` (not modified; each check uses its own ``MjData``).
        path: the file (or ``None``).
        joint_q: per MuJoCo joint, ``(type, qposadr, pinocchio idx_q)``.
        joint_v: per MuJoCo joint, ``(type, dofadr, pinocchio idx_v)``.
        body_frames: per MuJoCo body (from 1), the Pinocchio ``BODY`` frame id.
        equality: per active MuJoCo equality, ``(eq id, constraint name)``.
        actuator_ids: MuJoCo actuator id of each column of the actuation matrix.
        dropped: what ``strict=False`` left out (one line each).
        actuation: ``(nv, n_actuators)`` the compiled actuation matrix (``gear`` times the
            tendon coefficients).
        compared: the ``MjModel`` the check compares with: a copy of ``model`` without what
            ``strict=False`` dropped (``None``: ``model`` itself).
    """

    model: object
    path: Path | None
    joint_q: list = field(default_factory=list)
    joint_v: list = field(default_factory=list)
    body_frames: dict = field(default_factory=dict)
    equality: list = field(default_factory=list)
    actuator_ids: list = field(default_factory=list)
    dropped: list = field(default_factory=list)
    compared: object = None
    actuation: np.ndarray | None = None

    def _reordered(self, x: np.ndarray, to_mujoco: bool) -> np.ndarray:
        """``x`` in the other program's layout: joint blocks moved, quaternions reordered."""
        out = np.empty(self.model.nq)
        for kind, adr, idx in self.joint_q:
            n = _NQ[int(kind)]
            src, dst = (idx, adr) if to_mujoco else (adr, idx)
            block = np.asarray(x[src : src + n], float)
            if n in (4, 7):  # ball, free: w x y z <-> x y z w
                quat = block[-4:] / np.linalg.norm(block[-4:])
                quat = np.roll(quat, 1 if to_mujoco else -1)
                block = np.concatenate([block[:-4], quat])
            out[dst : dst + n] = block
        return out

    def qpos(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's ``qpos`` of a Pinocchio configuration.

        Args:
            q: ``(nq,)`` Pinocchio configuration.

        Returns:
            ``(nq,)`` ``qpos`` (quaternions ``w x y z``, normalised).

        """
        return self._reordered(q, True)

    def q(self, qpos: np.ndarray) -> np.ndarray:
        """The Pinocchio configuration of a MuJoCo ``qpos``.

        Args:
            qpos: ``(nq,)`` MuJoCo configuration.

        Returns:
            ``(nq,)`` Pinocchio configuration (quaternions ``x y z w``, normalised).

        """
        return self._reordered(qpos, False)

    def velocity_map(self, q: np.ndarray) -> np.ndarray:
        """``T (nv, nv)`` with MuJoCo's ``qvel = T v``: the identity but for free joints.

        A free joint's linear velocity is in world axes in MuJoCo, in body axes in Pinocchio
        (``R`` of the body). Generalised forces map back with ``T^T``.

        Args:
            q: ``(nq,)`` Pinocchio configuration.

        Returns:
            ``T`` (MuJoCo rows, Pinocchio columns).

        """
        mj = _mujoco()
        T = np.zeros((self.model.nv, self.model.nv))
        for (kind, _, idx_q), (_, adr, idx) in zip(self.joint_q, self.joint_v):
            n = _NV[int(kind)]
            T[adr : adr + n, idx : idx + n] = np.eye(n)
            if kind == mj.mjtJoint.mjJNT_FREE:
                R = pin.Quaternion(np.asarray(q[idx_q + 3 : idx_q + 7], float)).matrix()
                T[adr : adr + 3, idx : idx + 3] = R
        return T

    def qacc(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """MuJoCo's ``qacc`` of a Pinocchio acceleration: ``T a + T_dot v``.

        Args:
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.
            a: ``(nv,)`` acceleration.

        Returns:
            ``(nv,)`` ``qacc`` (a free joint's: ``R (a_lin + w x v_lin)``).

        """
        mj = _mujoco()
        qacc = self.velocity_map(q) @ a
        for (kind, _, idx_q), (_, adr, idx) in zip(self.joint_q, self.joint_v):
            if kind == mj.mjtJoint.mjJNT_FREE:
                R = pin.Quaternion(np.asarray(q[idx_q + 3 : idx_q + 7], float)).matrix()
                qacc[adr : adr + 3] += R @ np.cross(v[idx + 3 : idx + 6], v[idx : idx + 3])
        return qacc

    def actuator_controls(
        self, cm: ConstrainedModel, tau: np.ndarray, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """The controls ``ctrl`` that make MuJoCo's actuators exert the forces ``tau``.

        MuJoCo's force is ``gain ctrl + b_0 + b_1 L + b_2 L_dot`` (``gainprm[0]``, ``biasprm``,
        actuator length ``L`` and velocity ``L_dot = S v``), before ``forcerange`` clamping.

        Args:
            cm: the model (its actuation matrix).
            tau: ``(n_actuators,)`` actuator forces.
            q: ``(nq,)`` configuration.
            v: ``(nv,)`` velocity.

        Returns:
            ``(n_actuators,)`` controls.

        Raises:
            ConstraintModelError: an actuator with activation dynamics, a non-fixed or zero gain.

        """
        mj = _mujoco()
        m = self.model
        data = mj.MjData(m)
        data.qpos[:] = self.qpos(q)
        data.qvel[:] = self.velocity_map(q) @ v
        mj.mj_fwdPosition(m, data)
        mj.mj_fwdVelocity(m, data)
        ctrl = np.empty(len(self.actuator_ids))
        for k, i in enumerate(self.actuator_ids):
            name = _name(m, mj.mjtObj.mjOBJ_ACTUATOR, i, "actuator")
            if (
                int(m.actuator_dyntype[i]) != mj.mjtDyn.mjDYN_NONE
                or int(m.actuator_gaintype[i]) != 0
            ):
                raise ConstraintModelError(
                    f"actuator {name!r}: the force is not an affine function of ctrl"
                )
            bias = 0.0
            if int(m.actuator_biastype[i]) == mj.mjtBias.mjBIAS_AFFINE:
                b = m.actuator_biasprm[i]
                bias = b[0] + b[1] * data.actuator_length[i] + b[2] * data.actuator_velocity[i]
            if not m.actuator_gainprm[i, 0]:
                raise ConstraintModelError(f"actuator {name!r}: gain 0, no ctrl gives a force")
            ctrl[k] = (tau[k] - bias) / m.actuator_gainprm[i, 0]
        beyond = self.limits_exceeded(tau, ctrl)
        if beyond:
            warnings.warn(
                f"MuJoCo clamps what is beyond its limits: {'; '.join(beyond)}", stacklevel=2
            )
        return ctrl

    def limits_exceeded(self, tau: np.ndarray, ctrl: np.ndarray | None = None) -> list[str]:
        """Forces beyond ``forcerange``, controls beyond ``ctrlrange``, joints' beyond theirs.

        MuJoCo clamps all three (``forcelimited``, ``ctrllimited``, the control unless
        ``<flag clampctrl="disable"/>``; ``actuatorfrclimited`` on the joint's total actuator
        force, ``actuation @ tau``), so such a force is not what MuJoCo's actuators exert.

        Args:
            tau: ``(n_actuators,)`` actuator forces (the order of ``cm.actuators``).
            ctrl: ``(n_actuators,)`` controls, or ``None`` (forces only).

        Returns:
            One line per limit exceeded (empty: all within their limits).

        """
        mj = _mujoco()
        m, out = self.model, []
        clamp_ctrl = ctrl is not None and not _disabled(m, "CLAMPCTRL")
        for k, i in enumerate(self.actuator_ids):
            name = _name(m, mj.mjtObj.mjOBJ_ACTUATOR, i, "actuator")
            checks = [("force", tau[k], m.actuator_forcelimited[i], m.actuator_forcerange[i])]
            if clamp_ctrl:
                checks.append(("ctrl", ctrl[k], m.actuator_ctrllimited[i], m.actuator_ctrlrange[i]))
            for what, x, limited, (lo, hi) in checks:
                if limited and not lo <= x <= hi:
                    out.append(
                        f"actuator {name!r}: {what} {x:.6g} outside {what}range [{lo:g}, {hi:g}]"
                    )
        total = self.actuation @ np.asarray(tau, float) if len(self.actuator_ids) else None
        for j, (kind, _, idx) in enumerate(self.joint_v):
            if total is None or not m.jnt_actfrclimited[j] or _NV[int(kind)] != 1:
                continue
            (lo, hi), x = m.jnt_actfrcrange[j], total[idx]
            if not lo <= x <= hi:
                out.append(
                    f"joint {joint_name(m, j)!r}: actuator force {x:.6g} outside "
                    f"actuatorfrcrange [{lo:g}, {hi:g}]"
                )
        return out


_NQ = {0: 7, 1: 4, 2: 1, 3: 1}  # free, ball, slide, hinge
_NV = {0: 6, 1: 3, 2: 1, 3: 1}


def _disabled(m, flag: str) -> bool:
    """``<option><flag NAME="disable"/>`` is set (``flag``: ``GRAVITY``, ``SPRING`` ...)."""
    return bool(int(m.opt.disableflags) & int(getattr(_mujoco().mjtDisableBit, f"mjDSBL_{flag}")))


def _name(m, objtype, i: int, fallback: str) -> str:
    name = _mujoco().mj_id2name(m, objtype, int(i))
    return name if name else f"{fallback} {int(i)}"


def joint_name(m: mujoco.MjModel, j: int) -> str:
    """The Pinocchio name of MuJoCo joint ``j``: its own, else ``<body>_free`` or ``_joint<k>``.

    Args:
        m: the ``mujoco.MjModel``.
        j: the joint id.

    Returns:
        The name (Pinocchio's MJCF parser's for an unnamed free joint).

    """
    mj = _mujoco()
    name = mj.mj_id2name(m, mj.mjtObj.mjOBJ_JOINT, int(j))
    if name:
        return name
    b = int(m.jnt_bodyid[j])
    body = _name(m, mj.mjtObj.mjOBJ_BODY, b, "body")
    if int(m.jnt_type[j]) == mj.mjtJoint.mjJNT_FREE:
        return f"{body}_free"
    return f"{body}_joint{int(j) - int(m.body_jntadr[b])}"


def compile_mjcf(path: str | Path) -> mujoco.MjModel:
    """MuJoCo's compiled model of an MJCF file.

    Args:
        path: the ``.xml`` file.

    Returns:
        The ``mujoco.MjModel``.

    Raises:
        ConstraintModelError: MuJoCo refuses the file (its message names the element and line).

    """
    mj = _mujoco()
    if _root_tag(path) == "robot":
        raise ConstraintModelError(
            f"{path}: a URDF (<robot>), not MJCF (<mujoco>): MuJoCo would import it by its own "
            "URDF conventions; load a folder with robot.urdf and robot.yaml instead"
        )
    try:
        return mj.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with the XML error
        message = " ".join(str(exc).split())
        raise ConstraintModelError(f"{path}: MuJoCo cannot compile it: {message}") from exc


def _root_tag(path: str | Path) -> str | None:
    """The first element's tag (``None``: not XML, or unreadable; MuJoCo then says why)."""
    from xml.etree import ElementTree

    try:
        for _, element in ElementTree.iterparse(str(path), events=("start",)):
            return element.tag
    except (ElementTree.ParseError, OSError):
        return None
    return None


def load_mjcf(path: str | Path, *, strict: bool = True) -> ConstrainedModel:
    """A :class:`ConstrainedModel` of an MJCF file, checked against MuJoCo (module text).

    Args:
        path: the ``.xml`` file (meshes and includes relative to it, as MuJoCo finds them).
        strict: refuse what cannot be represented (else drop it with a warning listing it).

    Returns:
        The model; ``cm.mujoco`` is its :class:`MujocoReference`.

    Raises:
        ConstraintModelError: MuJoCo cannot compile the file, an element cannot be represented
            (strict), or the built model differs from MuJoCo's (names the body or joint).

    """
    path = Path(path)
    return from_mujoco(compile_mjcf(path), strict=strict, source=path)


def from_mujoco(
    mj_model: mujoco.MjModel, *, strict: bool = True, source: str | Path | None = None
) -> ConstrainedModel:
    """A :class:`ConstrainedModel` of a compiled ``mujoco.MjModel`` (not modified).

    Args:
        mj_model: the compiled model.
        strict: refuse what cannot be represented (else drop it with a warning listing it).
        source: the file it came from (for messages).

    Returns:
        The checked model; ``cm.mujoco`` is its :class:`MujocoReference`.

    Raises:
        ConstraintModelError: an element that cannot be represented (strict), or a built
            model that differs from MuJoCo's.

    """
    mj = _mujoco()
    m = mj_model
    model_name = bytes(m.names).split(b"\0")[0].decode()
    where = str(source) if source is not None else f"MuJoCo model {model_name!r}"
    ref = MujocoReference(m, None if source is None else Path(source))
    refused = _unrepresentable(m)
    try:
        model = _tree(m, ref)
    except ConstraintModelError as exc:
        raise ConstraintModelError(f"{where}: {exc}") from exc
    constraints, couplings = _equalities(m, model, ref, refused, where)
    actuators, columns = _actuation(m, model, ref, refused)
    without = _reflected_inertia(m, model, ref, columns, refused)
    ref.actuation = np.array(columns).T if columns else np.zeros((m.nv, 0))
    if refused and strict:
        raise ConstraintModelError(
            f"{where}: cannot be represented: {'; '.join(refused)} (strict=False drops them)"
        )
    if refused:
        ref.dropped = list(refused)
        ref.compared = _without_dropped(m, without)
        warnings.warn(f"{where}: dropped {'; '.join(refused)}", stacklevel=3)
    # joint motors also as ``actuated`` joints with ``gear`` (the columns are the same)
    joint_actuated = [
        joint_name(m, m.actuator_trnid[i, 0])
        for i in ref.actuator_ids
        if int(m.actuator_trntype[i]) == mj.mjtTrn.mjTRN_JOINT
    ]
    motors_only = len(set(joint_actuated)) == len(ref.actuator_ids)
    if m.nu and _disabled(m, "ACTUATION"):
        warnings.warn(
            f'{where}: <option><flag actuation="disable"/>: MuJoCo\'s actuators exert no '
            "force; cm.actuators and the actuation matrix are kept",
            stacklevel=3,
        )
    try:
        cm = ConstrainedModel(
            model, constraints, joint_actuated if motors_only else (), couplings=couplings
        )
    except MemoryError as exc:  # pinocchio.Data holds nv x nv x nv tensors
        raise ConstraintModelError(
            f"{where}: {model.nv} degrees of freedom: too large for Pinocchio's data "
            "(out of memory)"
        ) from exc
    if motors_only:
        cm.gear = np.array([m.actuator_gear[i, 0] for i in ref.actuator_ids])
    cm.set_actuation(actuators, np.array(columns).T if columns else np.zeros((m.nv, 0)))
    _set_passive(cm, m, ref)
    cm.mujoco = ref
    # the file's order (Pinocchio's map is sorted by name)
    keys = [_name(m, mj.mjtObj.mjOBJ_KEY, k, "key") for k in range(m.nkey)]
    cm.q_reference = cm.model.referenceConfigurations[
        "home" if "home" in keys else (keys[0] if keys else "qpos0")
    ].copy()
    check_against_mujoco(cm, where=where)
    return cm


# ---- what cannot be represented -------------------------------------------------------------
def _unrepresentable(m) -> list[str]:
    mj = _mujoco()
    out = []
    if m.npair:
        out.append(f"{m.npair} explicit <contact><pair> element(s) (contacts are not rows)")
    if m.nplugin:
        out.append(f"{m.nplugin} plugin instance(s)")
    if m.opt.density or m.opt.viscosity:
        out.append("<option density/viscosity> (fluid forces)")
    for i in range(m.nbody):
        if m.body_gravcomp[i]:
            out.append(f"body {_name(m, mj.mjtObj.mjOBJ_BODY, i, 'body')!r}: gravcomp")
    for i in range(m.nv):
        if m.dof_frictionloss[i] and not _disabled(m, "FRICTIONLOSS"):
            j = m.dof_jntid[i]
            out.append(f"joint {joint_name(m, j)!r}: frictionloss (dry friction)")
    for t in range(m.ntendon):
        if (
            (m.tendon_stiffness[t] and not _disabled(m, "SPRING"))
            or (m.tendon_damping[t] and not _disabled(m, "DAMPER"))
            or (m.tendon_frictionloss[t] and not _disabled(m, "FRICTIONLOSS"))
        ):
            out.append(
                f"tendon {_name(m, mj.mjtObj.mjOBJ_TENDON, t, 'tendon')!r}: stiffness, damping "
                "or frictionloss (a passive tendon force)"
            )
    return out


def _reflected_inertia(m, model, ref: MujocoReference, columns: list, refused: list) -> tuple:
    """Tendon and actuator ``armature`` (MuJoCo adds ``a s s^T`` to ``M``) as joint armature.

    ``s``: the constant fixed-tendon coefficients or actuation column; on one coordinate the
    term is diagonal, Pinocchio's armature; on several it is refused.

    Returns:
        ``(tendons, actuators)`` whose armature is refused (an inertia off the diagonal).

    """
    mj = _mujoco()
    pin_v = {int(adr): idx for (_, adr, idx) in ref.joint_v}
    tendons, actuators = [], []
    for t in range(m.ntendon):
        if not m.tendon_armature[t]:
            continue
        adr, num = m.tendon_adr[t], m.tendon_num[t]
        s = np.zeros(model.nv)
        fixed = all(int(m.wrap_type[w]) == mj.mjtWrap.mjWRAP_JOINT for w in range(adr, adr + num))
        for w in range(adr, adr + num) if fixed else ():
            s[pin_v[int(m.jnt_dofadr[m.wrap_objid[w]])]] += m.wrap_prm[w]
        if not _add_armature(model, m.tendon_armature[t], s):
            tendons.append(t)
    for k, i in enumerate(ref.actuator_ids):
        if m.actuator_armature[i] and not _add_armature(model, m.actuator_armature[i], columns[k]):
            actuators.append(i)
    actuators += [i for i in range(m.nu) if m.actuator_armature[i] and i not in ref.actuator_ids]
    for t in tendons:
        name = _name(m, mj.mjtObj.mjOBJ_TENDON, t, "tendon")
        refused.append(f"tendon {name!r}: armature on several joints (an inertia off the diagonal)")
    for i in actuators:
        name = _name(m, mj.mjtObj.mjOBJ_ACTUATOR, i, "actuator")
        refused.append(
            f"actuator {name!r}: armature moved by several joints (an inertia off the diagonal)"
        )
    return tendons, actuators


def _add_armature(model: pin.Model, armature: float, s: np.ndarray) -> bool:
    """``armature s_i^2`` on the one coordinate ``s`` moves (``False``: none or several)."""
    (moved,) = np.nonzero(s)
    if len(moved) != 1:
        return False
    model.armature[moved[0]] += armature * s[moved[0]] ** 2
    return True


def _without_dropped(m, without: tuple):
    """A copy of ``m`` without the passive forces and armatures ``strict=False`` dropped."""
    import copy

    compared = copy.deepcopy(m)
    compared.tendon_stiffness[:] = compared.tendon_damping[:] = 0.0
    compared.body_gravcomp[:] = 0.0
    compared.opt.density = compared.opt.viscosity = 0.0
    tendons, actuators = without
    compared.tendon_armature[tendons] = 0.0
    compared.actuator_armature[actuators] = 0.0
    return compared


# ---- the tree -------------------------------------------------------------------------------
def _axis_joint(kind: str, axis: np.ndarray):
    for k, letter in enumerate("XYZ"):
        if np.array_equal(axis, np.eye(3)[k]):
            return getattr(pin, f"Joint{'ModelR' if kind == 'hinge' else 'ModelP'}{letter}")()
    if kind == "hinge":
        return pin.JointModelRevoluteUnaligned(axis)
    return pin.JointModelPrismaticUnaligned(axis)


def _tree(m, ref: MujocoReference) -> pin.Model:
    """The Pinocchio tree of the compiled model (module text); fills ``ref``'s maps."""
    mj = _mujoco()
    model = pin.Model()
    model.name = _mujoco().mj_id2name(m, mj.mjtObj.mjOBJ_BODY, 0) or "mujoco"
    # MuJoCo's dynamics leaves out what ``<option><flag .../>`` disables
    model.gravity.linear = np.zeros(3) if _disabled(m, "GRAVITY") else np.array(m.opt.gravity)
    # MuJoCo body -> (Pinocchio joint, frame of that joint's id, body placement in the joint)
    place = {0: (0, 0, pin.SE3.Identity())}
    joint_names = set()
    for b in range(1, m.nbody):
        body = _name(m, mj.mjtObj.mjOBJ_BODY, b, "body")
        parent_joint, parent_frame, parent_placement = place[int(m.body_parentid[b])]
        current = parent_placement * pin.SE3(
            pin.Quaternion(*m.body_quat[b]).matrix(), np.array(m.body_pos[b], float)
        )
        joint_id, frame_id = parent_joint, parent_frame
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            kind = int(m.jnt_type[j])
            name = joint_name(m, j)
            if name in joint_names:
                raise ConstraintModelError(f"joint {name!r}: the name is used twice")
            joint_names.add(name)
            anchor, axis = np.array(m.jnt_pos[j], float), np.array(m.jnt_axis[j], float)
            qpos0 = m.qpos0[m.jnt_qposadr[j]]
            if kind == mj.mjtJoint.mjJNT_FREE:
                joint, placement, after = pin.JointModelFreeFlyer(), pin.SE3.Identity(), None
            elif kind == mj.mjtJoint.mjJNT_BALL:
                joint, after = pin.JointModelSpherical(), pin.SE3(np.eye(3), -anchor)
                placement = current * pin.SE3(np.eye(3), anchor)
            elif kind == mj.mjtJoint.mjJNT_HINGE:
                joint, after = _axis_joint("hinge", axis), pin.SE3(np.eye(3), -anchor)
                placement = current * pin.SE3(pin.AngleAxis(-qpos0, axis).matrix(), anchor)
            else:
                joint, after = _axis_joint("slide", axis), pin.SE3.Identity()
                placement = current * pin.SE3(np.eye(3), -qpos0 * axis)
            joint_id = model.addJoint(joint_id, joint, placement, name)
            frame_id = model.addJointFrame(joint_id, frame_id)
            pin_joint = model.joints[joint_id]
            ref.joint_q.append((kind, int(m.jnt_qposadr[j]), pin_joint.idx_q))
            ref.joint_v.append((kind, int(m.jnt_dofadr[j]), pin_joint.idx_v))
            current = pin.SE3.Identity() if after is None else after
        R_inertia = pin.Quaternion(*m.body_iquat[b]).matrix()
        inertia = pin.Inertia(
            float(m.body_mass[b]),
            np.array(m.body_ipos[b], float),
            R_inertia @ np.diag(m.body_inertia[b]) @ R_inertia.T,
        )
        model.appendBodyToJoint(joint_id, inertia, current)
        ref.body_frames[b] = model.addFrame(
            pin.Frame(body, joint_id, frame_id, current, pin.BODY), False
        )
        place[b] = (joint_id, frame_id, current)
    for k in range(m.nsite):  # named sites as frames: where users apply forces and read poses
        site = mj.mj_id2name(m, mj.mjtObj.mjOBJ_SITE, k)
        if not site:
            continue
        body = int(m.site_bodyid[k])
        local = pin.SE3(pin.Quaternion(*m.site_quat[k]).matrix(), np.array(m.site_pos[k], float))
        if body == 0:
            model.addFrame(pin.Frame(site, 0, 0, local, pin.OP_FRAME), False)
            continue
        parent = model.frames[ref.body_frames[body]]
        model.addFrame(
            pin.Frame(
                site,
                parent.parentJoint,
                ref.body_frames[body],
                parent.placement * local,
                pin.OP_FRAME,
            ),
            False,
        )
    model.armature[:] = 0.0
    for kind, adr, idx in ref.joint_v:
        n = _NV[int(kind)]
        model.armature[idx : idx + n] = m.dof_armature[adr : adr + n]
        if not _disabled(m, "DAMPER"):
            model.damping[idx : idx + n] = m.dof_damping[adr : adr + n]
    model.referenceConfigurations["qpos0"] = ref.q(m.qpos0)
    for k in range(m.nkey):
        key = _name(m, mj.mjtObj.mjOBJ_KEY, k, "key")
        if key in model.referenceConfigurations:
            raise ConstraintModelError(
                f"keyframe {key!r}: the name is taken ('qpos0' is MuJoCo's reference "
                "configuration, 'key <k>' an unnamed keyframe's)"
            )
        model.referenceConfigurations[key] = ref.q(m.key_qpos[k])
    return model


def _set_passive(cm: ConstrainedModel, m, ref: MujocoReference) -> None:
    """Joint springs of the file: ``stiffness`` per velocity coordinate, ``qpos_spring``."""
    mj = _mujoco()
    for j, (kind, _, idx) in enumerate(ref.joint_v):
        k = 0.0 if _disabled(m, "SPRING") else m.jnt_stiffness[j]
        if not k:
            continue
        if kind == mj.mjtJoint.mjJNT_FREE:
            raise ConstraintModelError(f"joint {joint_name(m, j)!r}: stiffness on a free joint")
        cm.stiffness[idx : idx + _NV[int(kind)]] = k
    cm.spring_reference = ref.q(m.qpos_spring)


# ---- the equality constraints ---------------------------------------------------------------
def _anchor(m, model, ref, objtype, obj, local: pin.SE3) -> tuple[int, pin.SE3, str]:
    """Pinocchio joint and placement of a frame given on a MuJoCo body or site."""
    mj = _mujoco()
    if objtype == mj.mjtObj.mjOBJ_SITE:
        body = int(m.site_bodyid[obj])
        local = pin.SE3(pin.Quaternion(*m.site_quat[obj]).matrix(), np.array(m.site_pos[obj]))
        label = _name(m, mj.mjtObj.mjOBJ_SITE, obj, "site")
    else:
        body = int(obj)
        label = _name(m, mj.mjtObj.mjOBJ_BODY, body, "body") if body else "world"
    if body == 0:
        return 0, local, label
    frame = model.frames[ref.body_frames[body]]
    return frame.parentJoint, frame.placement * local, label


def _equalities(m, model, ref: MujocoReference, refused: list, where: str):
    mj = _mujoco()
    constraints, couplings, used = [], [], set()
    if m.neq and (_disabled(m, "EQUALITY") or _disabled(m, "CONSTRAINT")):
        flag = "equality" if _disabled(m, "EQUALITY") else "constraint"
        warnings.warn(
            f'{where}: <option><flag {flag}="disable"/>: the {m.neq} equality constraint(s) '
            "are left out, as MuJoCo leaves them out of its dynamics: the model has no loops",
            stacklevel=4,
        )
        return constraints, couplings
    for e in range(m.neq):
        if not m.eq_active0[e]:
            continue  # MuJoCo ignores it too
        kind, data = int(m.eq_type[e]), np.array(m.eq_data[e], float)
        objtype = int(m.eq_objtype[e])
        o1, o2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        given = mj.mj_id2name(m, mj.mjtObj.mjOBJ_EQUALITY, e)
        if kind == mj.mjtEq.mjEQ_CONNECT:
            j1, M1, l1 = _anchor(m, model, ref, objtype, o1, pin.SE3(np.eye(3), data[0:3]))
            j2, M2, l2 = _anchor(m, model, ref, objtype, o2, pin.SE3(np.eye(3), data[3:6]))
            ctype, frame, label = pin.ContactType.CONTACT_3D, pin.LOCAL_WORLD_ALIGNED, "connect"
        elif kind == mj.mjtEq.mjEQ_WELD:
            if not data[10]:
                refused.append(f"equality {e} (weld): torquescale 0 (no rotational rows)")
                continue
            relpose = pin.SE3(pin.Quaternion(*data[6:10]).normalized().matrix(), data[3:6])
            if objtype == mj.mjtObj.mjOBJ_SITE:
                j1, M1, l1 = _anchor(m, model, ref, objtype, o1, pin.SE3.Identity())
                j2, M2, l2 = _anchor(m, model, ref, objtype, o2, pin.SE3.Identity())
            else:
                j1, M1, l1 = _anchor(m, model, ref, objtype, o1, relpose)
                j2, M2, l2 = _anchor(m, model, ref, objtype, o2, pin.SE3(np.eye(3), data[0:3]))
            ctype, frame, label = pin.ContactType.CONTACT_6D, pin.LOCAL, "weld"
        elif kind == mj.mjtEq.mjEQ_JOINT:
            n1 = joint_name(m, o1)
            n2 = None if o2 < 0 else joint_name(m, o2)
            name = _unique(given or (f"joint {n1}-{n2}" if n2 else f"joint {n1}"), used)
            couplings.append(
                JointCoupling(
                    name,
                    n1,
                    n2,
                    tuple(data[:5]),
                    float(m.qpos0[m.jnt_qposadr[o1]]),
                    0.0 if n2 is None else float(m.qpos0[m.jnt_qposadr[o2]]),
                )
            )
            ref.equality.append((e, name))
            continue
        else:
            label = {int(mj.mjtEq.mjEQ_TENDON): "tendon", int(mj.mjtEq.mjEQ_FLEX): "flex"}.get(
                kind, str(kind)
            )
            refused.append(f"equality {given or e!r} ({label}): no rigid-row equivalent")
            continue
        if j1 == j2:
            refused.append(f"equality {given or e!r} ({label}): both sides on one rigid body")
            continue
        c = pin.RigidConstraintModel(ctype, model, j1, M1, j2, M2, frame)
        c.name = _unique(given or f"{label} {l1}-{l2}", used)
        constraints.append(c)
        ref.equality.append((e, c.name))
    return constraints, couplings


def _unique(name: str, used: set) -> str:
    base, k = name, 2
    while name in used:
        name, k = f"{base} #{k}", k + 1
    used.add(name)
    return name


# ---- the actuators --------------------------------------------------------------------------
def _actuation(m, model, ref: MujocoReference, refused: list):
    """Names and columns of the actuation matrix (joint and fixed-tendon transmissions)."""
    mj = _mujoco()
    pin_v = {int(adr): idx for (_, adr, idx) in ref.joint_v}
    names, columns = [], []
    for i in range(m.nu):
        name = _name(m, mj.mjtObj.mjOBJ_ACTUATOR, i, "actuator")
        trn, target, gear = (
            int(m.actuator_trntype[i]),
            int(m.actuator_trnid[i, 0]),
            m.actuator_gear[i],
        )
        column = np.zeros(model.nv)
        joint_trn = trn in (mj.mjtTrn.mjTRN_JOINT, mj.mjtTrn.mjTRN_JOINTINPARENT)
        if joint_trn and int(m.jnt_type[target]) in (
            mj.mjtJoint.mjJNT_HINGE,
            mj.mjtJoint.mjJNT_SLIDE,
        ):
            column[pin_v[int(m.jnt_dofadr[target])]] = gear[0]
        elif trn == mj.mjtTrn.mjTRN_TENDON:
            tendon = _name(m, mj.mjtObj.mjOBJ_TENDON, target, "tendon")
            adr, num = m.tendon_adr[target], m.tendon_num[target]
            if any(int(m.wrap_type[w]) != mj.mjtWrap.mjWRAP_JOINT for w in range(adr, adr + num)):
                refused.append(f"actuator {name!r}: spatial tendon {tendon!r}")
                continue
            for w in range(adr, adr + num):
                column[pin_v[int(m.jnt_dofadr[m.wrap_objid[w]])]] += gear[0] * m.wrap_prm[w]
        else:
            what = (
                "a ball or free joint"
                if trn == mj.mjtTrn.mjTRN_JOINT
                else (f"{mj.mjtTrn(trn).name[6:].lower()} transmission")
            )
            refused.append(f"actuator {name!r}: {what} (only hinge/slide joints, fixed tendons)")
            continue
        names.append(name)
        columns.append(column)
        ref.actuator_ids.append(i)
    return names, columns


# ---- the check against MuJoCo ---------------------------------------------------------------
def check_configurations(cm: ConstrainedModel, n_random: int = N_RANDOM_CHECKS) -> list:
    """The configurations of the load-time check: ``qpos0``, the keyframes, random near ones.

    Args:
        cm: a model loaded from MJCF.
        n_random: random configurations near ``qpos0`` (steps of 0.1 per coordinate, seed 0).

    Returns:
        ``[(label, q (nq,))]``.

    """
    refs = cm.model.referenceConfigurations
    out = [(key, refs[key].copy()) for key in [k.key() for k in refs]]
    rng = np.random.default_rng(0)
    q0 = refs["qpos0"]
    for k in range(n_random):
        out.append(
            (f"random {k}", pin.integrate(cm.model, q0, 0.1 * rng.standard_normal(cm.model.nv)))
        )
    return out


def _mismatch(what: str, label: str, ours, theirs, scale: float) -> None:
    err = float(np.max(np.abs(np.asarray(ours) - np.asarray(theirs)), initial=0.0))
    if not err <= MUJOCO_RTOL * (1.0 + scale):
        raise ConstraintModelError(
            f"{what}: differs from MuJoCo's at {label} by {err:.3e} (the built model is not the "
            "mechanism MuJoCo compiles)"
        )


def check_against_mujoco(
    cm: ConstrainedModel, configurations: list | None = None, *, where: str = ""
) -> dict:
    """Compare the model with MuJoCo's compiled one (module text): raise on a mismatch.

    At each configuration, with a random velocity and acceleration: body poses, ``M``,
    ``M a + h`` against ``M qacc + qfrc_bias``, the passive forces, each constraint's residual
    (and point rows' Jacobian) against MuJoCo's equality rows, and the actuation matrix against
    ``actuator_moment``. Generalised forces are compared in Pinocchio's coordinates (``T^T``
    of :meth:`MujocoReference.velocity_map`).

    Args:
        cm: a model with ``cm.mujoco`` set (:func:`from_mujoco`).
        configurations: ``[(label, q)]`` (default :func:`check_configurations`).
        where: the file, to start messages with.

    Returns:
        The largest differences ``{"pose", "mass", "bias", "passive", "constraints",
        "actuation"}`` (relative to ``1 + size``).

    Raises:
        ConstraintModelError: a difference above ``MUJOCO_RTOL``, naming the body, joint,
            constraint or actuator and the configuration.

    """
    mj = _mujoco()
    ref = cm.mujoco
    m = ref.model if ref.compared is None else ref.compared
    prefix = f"{where}: " if where else ""
    data = mj.MjData(m)
    pdata = cm.model.createData()
    rng = np.random.default_rng(1)
    worst = dict.fromkeys(("pose", "mass", "bias", "passive", "constraints", "actuation"), 0.0)

    def note(key, ours, theirs, scale):
        err = float(np.max(np.abs(np.asarray(ours) - np.asarray(theirs)), initial=0.0))
        worst[key] = max(worst[key], err / (1.0 + scale))

    dof_joint = np.empty(m.nv, dtype=int)  # Pinocchio velocity index -> MuJoCo joint
    for j, (kind, _, idx) in enumerate(ref.joint_v):
        dof_joint[idx : idx + _NV[int(kind)]] = j

    def joint_of(diff):
        j = dof_joint[int(np.argmax(np.abs(diff)))] if diff.size else 0
        return joint_name(m, j)

    for label, q in configurations or check_configurations(cm):
        v = rng.standard_normal(m.nv)
        a = rng.standard_normal(m.nv)
        T = ref.velocity_map(q)
        data.qpos[:] = ref.qpos(q)
        data.qvel[:] = T @ v
        data.ctrl[:] = 0.0
        mj.mj_forward(m, data)
        # body poses
        pin.forwardKinematics(cm.model, pdata, q)
        pin.updateFramePlacements(cm.model, pdata)
        for b, f in ref.body_frames.items():
            oMb = pdata.oMf[f]
            body = _name(m, mj.mjtObj.mjOBJ_BODY, b, "body")
            R_mj = data.xmat[b].reshape(3, 3)
            scale = float(np.abs(data.xpos[b]).max())
            _mismatch(
                f"{prefix}body {body!r}: position", label, oMb.translation, data.xpos[b], scale
            )
            _mismatch(f"{prefix}body {body!r}: orientation", label, oMb.rotation, R_mj, 1.0)
            note("pose", oMb.translation, data.xpos[b], scale)
        # mass matrix, bias and passive forces
        M_mj = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, data, M_mj)
        M = cm.mass_matrix(q)
        M_ref = T.T @ M_mj @ T
        scale = float(np.abs(M_ref).max())
        diff = np.abs(M - M_ref).max(axis=0)
        _mismatch(f"{prefix}joint {joint_of(diff)!r}: mass matrix", label, M, M_ref, scale)
        note("mass", M, M_ref, scale)
        b_ref = T.T @ (M_mj @ ref.qacc(q, v, a) + data.qfrc_bias)
        b = cm.bias(q, v, a)
        scale = float(np.abs(b_ref).max())
        _mismatch(f"{prefix}joint {joint_of(b - b_ref)!r}: M a + h", label, b, b_ref, scale)
        note("bias", b, b_ref, scale)
        p_ref, p = T.T @ data.qfrc_passive, cm.passive_torques(q, v)
        scale = float(np.abs(p_ref).max())
        _mismatch(f"{prefix}joint {joint_of(p - p_ref)!r}: passive force", label, p, p_ref, scale)
        note("passive", p, p_ref, scale)
        # constraints
        _check_constraints(cm, ref, m, data, q, T, label, prefix, note)
        # actuation
        moment = np.zeros((m.nu, m.nv))
        mj.mju_sparse2dense(
            moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
        )
        A_ref = T.T @ moment[ref.actuator_ids].T
        for k, name in enumerate(cm.actuators):
            scale = float(np.abs(A_ref[:, k]).max())
            _mismatch(
                f"{prefix}actuator {name!r}: moment arm",
                label,
                cm.actuation_matrix[:, k],
                A_ref[:, k],
                scale,
            )
            note("actuation", cm.actuation_matrix[:, k], A_ref[:, k], scale)
    return worst


def _check_constraints(cm, ref, m, data, q, T, label, prefix, note) -> None:
    mj = _mujoco()
    if not ref.equality:
        return
    residual = cm.residual(q)
    J = cm.jacobian(q)
    eq_rows = np.flatnonzero(data.efc_type == mj.mjtConstraint.mjCNSTR_EQUALITY)
    if mj.mj_isSparse(m):
        efc_J = np.zeros((data.nefc, m.nv))
        mj.mju_sparse2dense(
            efc_J, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr, data.efc_J_colind
        )
    else:
        efc_J = np.ravel(data.efc_J)[: data.nefc * m.nv].reshape(data.nefc, m.nv)
    for e, name in ref.equality:
        rows = eq_rows[data.efc_id[eq_rows] == e]
        s = cm.slices[name]
        what = f"{prefix}constraint {name!r}"
        kind = int(m.eq_type[e])
        n_rows = s.stop - s.start
        # MuJoCo leaves out an equality whose Jacobian is zero (a connect on a hinge axis):
        # then its residual and Jacobian are zero
        pos_ref = data.efc_pos[rows] if rows.size else np.zeros(n_rows)
        J_ref = efc_J[rows] @ T if rows.size else np.zeros((n_rows, m.nv))
        if kind == mj.mjtEq.mjEQ_WELD:
            row = cm.rows[list(cm.slices).index(name)]
            oMc1, oMc2 = row.placements(cm.data)
            ours = oMc1.translation - oMc2.translation
            _mismatch(f"{what}: position residual", label, ours, pos_ref[:3], 1.0)
            # MuJoCo's rotational rows: the axis part of the quaternion of c2^-1 c1 (either sign)
            # times torquescale: -torquescale sin(angle / 2) axis, axis * angle = log3(c1^-1 c2)
            omega = pin.log3(oMc1.rotation.T @ oMc2.rotation)
            angle = np.linalg.norm(omega)
            unit = omega / angle if angle > 0 else np.zeros(3)
            expected = -m.eq_data[e, 10] * np.sin(angle / 2) * unit
            sign = (
                1.0
                if np.abs(pos_ref[3:6] - expected).max() <= np.abs(pos_ref[3:6] + expected).max()
                else -1.0
            )
            _mismatch(f"{what}: rotation residual", label, sign * expected, pos_ref[3:6], 1.0)
            note("constraints", ours, pos_ref[:3], 1.0)
            continue
        _mismatch(f"{what}: residual", label, residual[s], pos_ref, 1.0)
        scale = float(np.abs(J_ref).max(initial=0.0))
        _mismatch(f"{what}: Jacobian", label, J[s], J_ref, scale)
        note("constraints", residual[s], pos_ref, 1.0)
        note("constraints", J[s], J_ref, scale)
