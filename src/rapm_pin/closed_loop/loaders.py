"""Closed-loop models from files: a ``robot.urdf`` + ``robot.yaml`` directory, or an MJCF file.

URDF + YAML (the convention of Gepetto's example-parallel-robots, read by :mod:`.urdf_yaml`):
``closed_loop`` pairs, ``type``, ``name_mot``, ``joint_name`` / ``joint_type`` (``SPHERICAL``,
``FIXED``, ``UJOINT_ab``) and revolute triples made ball joints. Constraints are built in
``LOCAL`` and named ``"<frame A>=<frame B>"``. Meshes are not loaded (the files name meshes that
are not shipped).

MJCF: the tree and the ``<equality>`` ``connect`` (``CONTACT_3D``) and ``weld`` (``CONTACT_6D``)
constraints come from ``pin.buildModelAndLegacyConstraintsFromMJCF``; what it drops is read from
the XML here: constraint names (or ``"connect <body1>-<body2>"``), ``<motor>`` actuators and their
gear ratios, joint ``stiffness`` / ``springref`` and ``damping``. What it cannot represent (a second
top-level body, ``<default>`` classes, tendons, other equality or actuator kinds) is an error.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConstraintModelError
from .model import ConstrainedModel
from .urdf_yaml import urdf_yaml_tree


def load_closed_loop(path: str | Path, *, free_flyer: bool = False) -> ConstrainedModel:
    """A :class:`ConstrainedModel` from a URDF+YAML directory or an MJCF ``.xml`` file.

    Args:
        path: a directory holding ``robot.urdf`` and ``robot.yaml`` (read as
            :mod:`.urdf_yaml` says), or an MJCF file.
        free_flyer: URDF+YAML only: give the tree a free-flyer root joint.

    Returns:
        The model with its named constraints, actuated joints (``gear``, ``stiffness``,
        ``spring_reference`` and ``q_reference`` set from the file where it has them).

    Raises:
        ConstraintModelError: a missing file, field or frame, or content the loader cannot
            represent; the message names the file and the field.

    """
    path = Path(path)
    if path.is_dir():
        return _load_urdf_yaml(path, free_flyer)
    if free_flyer:
        raise ConstraintModelError(f"{path}: free_flyer is for URDF+YAML (MJCF has <freejoint>)")
    if path.suffix.lower() in (".xml", ".mjcf") and path.is_file():
        return _load_mjcf(path)
    raise ConstraintModelError(
        f"{path}: neither a robot.urdf + robot.yaml directory nor an MJCF file"
    )


# ---- URDF + YAML ----------------------------------------------------------------------------
def _load_urdf_yaml(folder: Path, free_flyer: bool) -> ConstrainedModel:
    model, constraints, motors, frozen = urdf_yaml_tree(folder, free_flyer)
    cm = ConstrainedModel(model, constraints, motors)
    cm.frozen_motors = tuple(frozen)
    return cm


# ---- MJCF -----------------------------------------------------------------------------------
_ALLOWED_TOP = {
    "compiler",
    "option",
    "size",
    "worldbody",
    "equality",
    "actuator",
    "keyframe",
    "asset",
    "visual",
    "statistic",
    "sensor",
    "contact",
    "extension",
}


def _mjcf_checks(root: ET.Element, path: Path) -> None:
    for child in root:
        if child.tag not in _ALLOWED_TOP:
            raise ConstraintModelError(f"{path}: <{child.tag}> is not supported by this loader")
    if root.find("default") is not None or root.find("include") is not None:
        raise ConstraintModelError(f"{path}: <default>/<include> are not supported by this loader")
    if root.find("contact") is not None and len(root.find("contact")):
        raise ConstraintModelError(f"{path}: <contact> pairs are not supported by this loader")
    world = root.find("worldbody")
    bodies = [] if world is None else world.findall("body")
    if len(bodies) != 1:
        names = [b.get("name", "?") for b in bodies]
        raise ConstraintModelError(
            f"{path}: <worldbody> holds {len(bodies)} top-level bodies {names}; Pinocchio's MJCF "
            "loader keeps only the first"
        )
    compiler = root.find("compiler")
    if compiler is not None and compiler.get("angle", "degree") != "degree":
        raise ConstraintModelError(f"{path}: <compiler angle=...> other than degree")
    for body in world.iter("body"):
        if body.find("inertial") is None and body.find("geom") is not None:
            raise ConstraintModelError(
                f"{path}: body {body.get('name', '?')!r} has no <inertial>; inertia from geoms "
                "is not supported by this loader"
            )


def _joint_slice(model: pin.Model, name: str, path: Path, where: str) -> slice:
    if not model.existJointName(name):
        raise ConstraintModelError(f"{path}: {where}: no joint {name!r} in the model")
    j = model.joints[model.getJointId(name)]
    return slice(j.idx_v, j.idx_v + j.nv)


def _load_mjcf(path: Path) -> ConstrainedModel:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConstraintModelError(f"{path}: not valid XML ({exc})") from exc
    _mjcf_checks(root, path)
    model, constraints = pin.buildModelAndLegacyConstraintsFromMJCF(str(path))
    constraints = list(constraints)
    # names: match Pinocchio's constraints (its order) to the file's by their two joints
    by_joints = {}
    for c in constraints:
        by_joints.setdefault((c.joint1_id, c.joint2_id), []).append(c)
    equality = root.find("equality")
    for k, eq in enumerate([] if equality is None else list(equality)):
        if eq.tag not in ("connect", "weld"):
            raise ConstraintModelError(f"{path}: <equality><{eq.tag}> (only connect and weld)")
        if eq.get("active", "true") == "false" or "site1" in eq.attrib:
            raise ConstraintModelError(f"{path}: equality {k}: inactive or site-based constraints")
        b1, b2 = eq.get("body1"), eq.get("body2")
        joints = []
        for b in (b1, b2):
            if b is None or b == "world":
                joints.append(0)
                continue
            if not model.existFrame(b, pin.BODY):
                raise ConstraintModelError(f"{path}: equality {k}: no body {b!r}")
            joints.append(model.frames[model.getFrameId(b, pin.BODY)].parentJoint)
        matches = by_joints.get(tuple(joints), [])
        if not matches:
            raise ConstraintModelError(f"{path}: equality {k} ({b1}-{b2}): not loaded by Pinocchio")
        c = matches.pop(0)
        c.name = eq.get("name") or f"{eq.tag} {b1}-{b2}"
    if any(by_joints.values()):
        raise ConstraintModelError(f"{path}: Pinocchio loaded constraints absent from <equality>")
    # actuators
    motors, gears = [], []
    actuator = root.find("actuator")
    for k, act in enumerate([] if actuator is None else list(actuator)):
        label = act.get("name", str(k))
        if act.tag != "motor" or act.get("joint") is None:
            raise ConstraintModelError(
                f"{path}: actuator {label!r}: only <motor joint=...> is supported"
            )
        _joint_slice(model, act.get("joint"), path, f"actuator {label!r}")
        motors.append(act.get("joint"))
        gears.append(float(act.get("gear", "1").split()[0]))
    option = root.find("option")
    if option is not None and option.get("gravity") is not None:  # read it whatever Pinocchio did
        model.gravity.linear = np.array([float(x) for x in option.get("gravity").split()])
    cm = ConstrainedModel(model, constraints, motors)
    cm.gear = np.array(gears)
    # springs and dampers Pinocchio does not keep
    spring_ref = pin.neutral(cm.model)
    if "qpos0" in [k.key() for k in cm.model.referenceConfigurations]:
        spring_ref = cm.model.referenceConfigurations["qpos0"].copy()
    for joint in root.iter("joint"):
        name = joint.get("name")
        for attr in ("stiffness", "damping"):
            if joint.get(attr) is None:
                continue
            if name is None:
                raise ConstraintModelError(f"{path}: a joint with {attr} has no name")
            s = _joint_slice(cm.model, name, path, f"joint {name!r}")
            if attr == "damping":
                cm.model.damping[s] = float(joint.get(attr))
                continue
            if joint.get("type", "hinge") not in ("hinge", "slide"):
                raise ConstraintModelError(
                    f"{path}: joint {name!r}: stiffness on a {joint.get('type')} joint"
                )
            cm.stiffness[s] = float(joint.get(attr))
            ref = float(joint.get("springref", "0"))
            if joint.get("type", "hinge") == "hinge":
                ref = np.deg2rad(ref)
            spring_ref[cm.model.joints[cm.model.getJointId(name)].idx_q] = ref
    cm.spring_reference = spring_ref
    keys = [k.key() for k in cm.model.referenceConfigurations]
    for key in ("home", "qpos0"):  # the authors' standing pose; qpos0 is a singular one
        if key in keys:
            cm.q_reference = cm.model.referenceConfigurations[key].copy()
            break
    return cm
