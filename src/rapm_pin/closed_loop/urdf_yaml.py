"""A ``robot.urdf`` + ``robot.yaml`` directory as the authors of example-parallel-robots load it.

The convention (Gepetto's ``loader_tools.completeRobotLoader``): the URDF is a kinematic tree
whose loops are cut; ``robot.yaml`` holds

* ``closed_loop``: pairs of frame names the closure makes equal, ``type``: per pair ``6d`` (the
  two frames welded, the default) or ``3d`` (their origins coincide);
* ``name_mot``: the actuated joints;
* optionally ``joint_name`` / ``joint_type``: joints given another type. ``SPHERICAL``: the joint
  becomes a ball joint at the same placement; ``FIXED``: frozen at 0 (its body merges into its
  parent); ``UJOINT_ab`` (``a, b`` two of ``X, Y, Z``; ``CARDAN`` is ``UJOINT_XY``): a
  universal joint about the joint frame's ``a`` axis, then the moved ``b`` axis.

Then, as the authors' ``simplifyModel`` does, every *revolute triple* becomes one spherical
joint: three consecutive joints of the chain, each a revolute about an axis of its frame
(``RX``/``RY``/``RZ``), the first two bodies massless (< 1e-5 kg), the three axes pairwise
non-parallel (``|a_i x a_j| > 1e-6`` at the neutral configuration) and the three joint origins
within 0.1 mm. The first two are frozen, the third becomes a ball: the same mechanism without the
gimbal lock of three hinges, and without the two massless bodies that make the mass matrix
singular there. A free-flyer root can be asked for (``free_flyer=True``).

Where the authors' loader is loose this one refuses with the file and field named: unknown
fields, joint types, joints or frames; ``joint_name``/``joint_type`` of different lengths; a
motor inside a collapsed triple. A motor frozen by ``FIXED`` is not actuated any more: it is
listed in :attr:`~.model.ConstrainedModel.frozen_motors` and a warning says so.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ConstraintModelError

_YAML_KEYS = ("closed_loop", "type", "name_mot", "joint_name", "joint_type")
_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0, 0, 1.0])}
_REVOLUTE_AXIS = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
#: the authors' thresholds for a revolute triple that is a ball joint (kg, -, m)
TRIPLE_MASS, TRIPLE_PARALLEL, TRIPLE_DISTANCE = 1e-5, 1e-6, 1e-4


def read_yaml(path: Path) -> dict:
    """The fields of a ``robot.yaml``, checked for kind and length.

    Args:
        path: the YAML file.

    Returns:
        ``{"closed_loop": [(A, B)], "type": ["3d" | "6d"], "name_mot": [str],
        "joint_name": [str], "joint_type": [str]}`` (upper-case joint types).

    Raises:
        ConstraintModelError: unreadable YAML, an unknown or missing field, a field of the wrong
            kind or length; the message names the file and the field.

    """
    import yaml  # PyYAML: only this loader needs it

    try:
        content = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConstraintModelError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(content, dict):
        raise ConstraintModelError(f"{path}: expected a mapping of fields")
    unknown = sorted(str(k) for k in set(content) - set(_YAML_KEYS))
    if unknown:
        raise ConstraintModelError(f"{path}: unsupported field(s) {unknown}")
    for key in ("closed_loop", "name_mot"):
        if key not in content:
            raise ConstraintModelError(f"{path}: field {key!r} is missing")
    fields = {}
    for key in _YAML_KEYS:
        value = content.get(key)
        value = [] if value is None else value
        if not isinstance(value, list):
            raise ConstraintModelError(f"{path}: field {key!r} is not a list")
        fields[key] = value
    for k, pair in enumerate(fields["closed_loop"]):
        if not (
            isinstance(pair, list) and len(pair) == 2 and all(isinstance(n, str) for n in pair)
        ):
            raise ConstraintModelError(f"{path}: closed_loop[{k}] is not a pair of frame names")
    if "type" not in content or content["type"] is None:
        fields["type"] = ["6d"] * len(fields["closed_loop"])  # the authors' default
    if len(fields["type"]) != len(fields["closed_loop"]):
        raise ConstraintModelError(
            f"{path}: 'type' has {len(fields['type'])} entries for "
            f"{len(fields['closed_loop'])} loops"
        )
    for k, kind in enumerate(fields["type"]):
        if str(kind).lower() not in ("3d", "6d"):
            raise ConstraintModelError(f"{path}: type[{k}] = {kind!r} (3d or 6d)")
    fields["type"] = [str(kind).lower() for kind in fields["type"]]
    if len(fields["joint_name"]) != len(fields["joint_type"]):
        raise ConstraintModelError(f"{path}: 'joint_name' and 'joint_type' differ in length")
    for key in ("name_mot", "joint_name", "joint_type"):
        for k, value in enumerate(fields[key]):
            if not isinstance(value, str):
                raise ConstraintModelError(f"{path}: {key}[{k}] = {value!r} is not a name")
    types = []
    for k, kind in enumerate(fields["joint_type"]):
        kind = kind.upper()
        kind = "UJOINT_XY" if kind == "CARDAN" else kind  # the authors' older name
        ujoint = re.fullmatch("UJOINT_([XYZ])([XYZ])", kind)
        if kind not in ("SPHERICAL", "FIXED") and not (ujoint and ujoint[1] != ujoint[2]):
            raise ConstraintModelError(
                f"{path}: joint_type[{k}] = {fields['joint_type'][k]!r} (SPHERICAL, FIXED or "
                "UJOINT_ab with a, b two of X, Y, Z)"
            )
        types.append(kind)
    fields["joint_type"] = types
    return fields


def _rebuilt(model: pin.Model, new_joint) -> pin.Model:
    """``model`` with joint ``j`` made ``new_joint(j)`` (kept on ``None``), frames kept."""
    new = pin.Model()
    new.name, new.gravity = model.name, model.gravity
    for j in range(1, model.njoints):
        joint = new_joint(j) or model.joints[j]
        jid = new.addJoint(model.parents[j], joint, model.jointPlacements[j], model.names[j])
        new.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
    for f in list(model.frames)[1:]:
        new.addFrame(
            pin.Frame(f.name, f.parentJoint, f.parentFrame, f.placement, f.type, f.inertia), False
        )
    return new


def retyped(model: pin.Model, names: list[str], types: list[str], where: str) -> tuple:
    """The model with the YAML's ``joint_name`` / ``joint_type`` applied (module docstring).

    Args:
        model: the URDF's tree.
        names: ``joint_name``.
        types: ``joint_type`` as :func:`read_yaml` returns them.
        where: the YAML file, for messages.

    Returns:
        ``(model, frozen)``: the new tree and the names of the ``FIXED`` joints.

    Raises:
        ConstraintModelError: a joint that is not in the URDF, or listed twice.

    """
    kinds = {}
    for name, kind in zip(names, types):
        if not model.existJointName(name):
            raise ConstraintModelError(f"{where}: joint_name: no joint {name!r} in the URDF")
        if name in kinds:
            raise ConstraintModelError(f"{where}: joint_name: {name!r} is listed twice")
        kinds[name] = kind

    def new_joint(j: int):
        kind = kinds.get(model.names[j])
        if kind == "SPHERICAL":
            return pin.JointModelSpherical()
        if kind is not None and kind.startswith("UJOINT"):
            return pin.JointModelUniversal(_AXES[kind[-2]], _AXES[kind[-1]])
        return None

    new = _rebuilt(model, new_joint) if kinds else model
    frozen = [name for name, kind in kinds.items() if kind == "FIXED"]
    if frozen:
        new = pin.buildReducedModel(new, [new.getJointId(n) for n in frozen], pin.neutral(new))
    return new, frozen


def revolute_triples(model: pin.Model) -> list[int]:
    """The first joints of the revolute triples that are ball joints (module docstring).

    Args:
        model: the tree.

    Returns:
        Joint ids ``j``: ``j, j + 1, j + 2`` form a ball joint, in increasing order.

    """
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    triples, j = [], 1
    while j + 2 < model.njoints:
        ids = (j, j + 1, j + 2)
        chained = model.parents[j + 1] == j and model.parents[j + 2] == j + 1
        shapes = [model.joints[i].shortname() for i in ids]
        if not (chained and all(s in _REVOLUTE_AXIS for s in shapes)):
            j += 1
            continue
        axes = [data.oMi[i].rotation[:, _REVOLUTE_AXIS[s]] for i, s in zip(ids, shapes)]
        points = [data.oMi[i].translation for i in ids]
        massless = all(model.inertias[i].mass < TRIPLE_MASS for i in ids[:2])
        skew_axes = all(
            np.linalg.norm(np.cross(axes[a], axes[b])) > TRIPLE_PARALLEL
            for a, b in ((0, 1), (0, 2), (1, 2))
        )
        concurrent = all(np.linalg.norm(points[i] - points[1]) < TRIPLE_DISTANCE for i in (0, 2))
        if massless and skew_axes and concurrent:
            triples.append(j)
            j += 3
        else:
            j += 1
    return triples


def collapse_triples(model: pin.Model, motors: list[str], where: str) -> pin.Model:
    """Each revolute triple of :func:`revolute_triples` made one spherical joint.

    Args:
        model: the tree.
        motors: ``name_mot`` (none may be one of the frozen first two joints).
        where: the YAML file, for messages.

    Returns:
        The tree: the first two joints of each triple frozen at 0, the third a ball joint.

    Raises:
        ConstraintModelError: a motor among the frozen joints of a triple.

    """
    triples = revolute_triples(model)
    if not triples:
        return model
    balls = {j + 2 for j in triples}
    frozen = [i for j in triples for i in (j, j + 1)]
    for j in triples:
        for i in (j, j + 1):
            if model.names[i] in motors:
                raise ConstraintModelError(
                    f"{where}: name_mot: {model.names[i]!r} is one of the revolute triple "
                    f"{[model.names[k] for k in (j, j + 1, j + 2)]} about one point, loaded as "
                    "one ball joint"
                )
    new = _rebuilt(model, lambda j: pin.JointModelSpherical() if j in balls else None)
    return pin.buildReducedModel(new, frozen, pin.neutral(new))


def urdf_yaml_tree(folder: Path, free_flyer: bool = False) -> tuple:
    """The tree, constraints and motors of a ``robot.urdf`` + ``robot.yaml`` directory.

    Args:
        folder: the directory.
        free_flyer: give the tree a free-flyer root joint (the authors' ``freeflyer``).

    Returns:
        ``(model, constraints, motors, frozen_motors)``: the tree, the ``LOCAL``
        ``RigidConstraintModel``s named ``"<frame A>=<frame B>"``, the actuated joints and the
        motors frozen by ``FIXED``.

    Raises:
        ConstraintModelError: a missing file, a malformed URDF or YAML, an unknown frame or
            joint; the message names the file and the field.

    """
    urdf, yml = folder / "robot.urdf", folder / "robot.yaml"
    for f in (urdf, yml):
        if not f.is_file():
            raise ConstraintModelError(f"{folder}: {f.name} is missing")
    content = read_yaml(yml)
    try:
        if free_flyer:
            model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        else:
            model = pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError) as exc:
        raise ConstraintModelError(f"{urdf}: not a URDF Pinocchio can read ({exc})") from exc
    model, fixed = retyped(model, content["joint_name"], content["joint_type"], str(yml))
    motors = content["name_mot"]
    frozen_motors = [m for m in motors if m in fixed]
    motors = [m for m in motors if m not in fixed]
    model = collapse_triples(model, motors, str(yml))
    constraints = []
    for k, (pair, kind) in enumerate(zip(content["closed_loop"], content["type"])):
        ends = []
        for name in pair:
            if not model.existFrame(name):
                raise ConstraintModelError(
                    f"{yml}: closed_loop[{k}]: no frame {name!r} in {urdf.name}"
                )
            ends.append(model.frames[model.getFrameId(name)])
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
    for m in motors:
        if not model.existJointName(m):
            raise ConstraintModelError(f"{yml}: name_mot: no joint {m!r} in {urdf.name}")
    if frozen_motors:
        warnings.warn(
            f"{yml}: motor(s) {frozen_motors} are frozen by joint_type FIXED: not actuated",
            stacklevel=3,
        )
    return model, constraints, motors, frozen_motors
