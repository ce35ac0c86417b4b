"""Closed-loop models from files: a ``robot.urdf`` + ``robot.yaml`` directory, or an MJCF file.

URDF + YAML (the convention of Gepetto's example-parallel-robots): the URDF is a tree whose loops
are cut; ``robot.yaml`` lists ``closed_loop`` (pairs of frame names made equal by the closure),
``type`` (``6d``: the two frames are welded; ``3d``: their origins coincide), ``name_mot`` (the
actuated joints) and optionally ``joint_name`` / ``joint_type`` (joints to be made ``SPHERICAL``
or ``FIXED``). Constraints are built in ``LOCAL`` and named ``"<frame A>=<frame B>"``. Meshes are
not loaded (the files name meshes that are not shipped).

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

_YAML_KEYS = {"closed_loop", "type", "name_mot", "joint_name", "joint_type"}


def load_closed_loop(path: str | Path) -> ConstrainedModel:
    """A :class:`ConstrainedModel` from a URDF+YAML directory or an MJCF ``.xml`` file.

    Args:
        path: a directory holding ``robot.urdf`` and ``robot.yaml``, or an MJCF file.

    Returns:
        The model with its named constraints, actuated joints (``gear``, ``stiffness``,
        ``spring_reference`` and ``q_reference`` set from the file where it has them).

    Raises:
        ConstraintModelError: a missing file, field or frame, or content the loader cannot
            represent; the message names the file and the field.

    """
    path = Path(path)
    if path.is_dir():
        return _load_urdf_yaml(path)
    if path.suffix.lower() in (".xml", ".mjcf") and path.is_file():
        return _load_mjcf(path)
    raise ConstraintModelError(
        f"{path}: neither a robot.urdf + robot.yaml directory nor an MJCF file"
    )


# ---- URDF + YAML ----------------------------------------------------------------------------
def _read_yaml(path: Path) -> dict:
    import yaml  # PyYAML: only this loader needs it

    try:
        content = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConstraintModelError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(content, dict):
        raise ConstraintModelError(f"{path}: expected a mapping of fields")
    unknown = sorted(set(content) - _YAML_KEYS)
    if unknown:
        raise ConstraintModelError(f"{path}: unsupported field(s) {unknown}")
    for key in ("closed_loop", "name_mot"):
        if key not in content:
            raise ConstraintModelError(f"{path}: field {key!r} is missing")
    return content


def _retyped(model: pin.Model, names: list, types: list, where: str) -> pin.Model:
    """The model with the listed joints made spherical or fixed."""
    if len(names) != len(types):
        raise ConstraintModelError(f"{where}: 'joint_name' and 'joint_type' differ in length")
    kinds = {}
    for name, kind in zip(names, types):
        if not model.existJointName(name):
            raise ConstraintModelError(f"{where}: joint_name: no joint {name!r} in the URDF")
        if str(kind).upper() not in ("SPHERICAL", "FIXED"):
            raise ConstraintModelError(f"{where}: joint_type {kind!r} (SPHERICAL or FIXED)")
        kinds[name] = str(kind).upper()
    new = pin.Model()
    new.name, new.gravity = model.name, model.gravity
    fixed = []
    for j in range(1, model.njoints):
        name = model.names[j]
        joint = pin.JointModelSpherical() if kinds.get(name) == "SPHERICAL" else model.joints[j]
        jid = new.addJoint(model.parents[j], joint, model.jointPlacements[j], name)
        new.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
        if kinds.get(name) == "FIXED":
            fixed.append(jid)
    for f in list(model.frames)[1:]:
        new.addFrame(
            pin.Frame(f.name, f.parentJoint, f.parentFrame, f.placement, f.type, f.inertia), False
        )
    return pin.buildReducedModel(new, fixed, pin.neutral(new)) if fixed else new


def _load_urdf_yaml(folder: Path) -> ConstrainedModel:
    urdf, yml = folder / "robot.urdf", folder / "robot.yaml"
    for f in (urdf, yml):
        if not f.is_file():
            raise ConstraintModelError(f"{folder}: {f.name} is missing")
    content = _read_yaml(yml)
    model = pin.buildModelFromUrdf(str(urdf))
    if "joint_name" in content or "joint_type" in content:
        model = _retyped(
            model,
            list(content.get("joint_name") or []),
            list(content.get("joint_type") or []),
            str(yml),
        )
    pairs = content["closed_loop"] or []
    types = content.get("type") or ["6d"] * len(pairs)  # the authors' default
    if len(types) != len(pairs):
        raise ConstraintModelError(f"{yml}: 'type' has {len(types)} entries for {len(pairs)} loops")
    constraints = []
    for k, (pair, kind) in enumerate(zip(pairs, types)):
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2):
            raise ConstraintModelError(f"{yml}: closed_loop[{k}] is not a pair of frame names")
        ends = []
        for name in pair:
            if not model.existFrame(str(name)):
                raise ConstraintModelError(
                    f"{yml}: closed_loop[{k}]: no frame {name!r} in {urdf.name}"
                )
            ends.append(model.frames[model.getFrameId(str(name))])
        kind = str(kind).lower()
        if kind not in ("3d", "6d"):
            raise ConstraintModelError(f"{yml}: type[{k}] = {kind!r} (3d or 6d)")
        ctype = pin.ContactType.CONTACT_3D if kind == "3d" else pin.ContactType.CONTACT_6D
        c = pin.RigidConstraintModel(
            ctype,
            model,
            ends[0].parentJoint,
            ends[0].placement,
            ends[1].parentJoint,
            ends[1].placement,
            pin.LOCAL,
        )
        c.name = f"{pair[0]}={pair[1]}"
        constraints.append(c)
    motors = [str(m) for m in content["name_mot"] or []]
    for m in motors:
        if not model.existJointName(m):
            raise ConstraintModelError(f"{yml}: name_mot: no joint {m!r} in {urdf.name}")
    return ConstrainedModel(model, constraints, motors)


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
