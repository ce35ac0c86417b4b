"""Closed-loop models from files: a ``robot.urdf`` + ``robot.yaml`` directory, or an MJCF file.

URDF + YAML (the convention of Gepetto's example-parallel-robots): the URDF is a tree whose loops
are cut; ``robot.yaml`` lists ``closed_loop`` (pairs of frame names made equal by the closure),
``type`` (``6d``: the two frames are welded; ``3d``: their origins coincide), ``name_mot`` (the
actuated joints) and optionally ``joint_name`` / ``joint_type`` (joints to be made ``SPHERICAL``
or ``FIXED``). Constraints are built in ``LOCAL`` and named ``"<frame A>=<frame B>"``. Meshes are
not loaded (the files name meshes that are not shipped).

MJCF: compiled by MuJoCo, the reference implementation of the format, and built from its
compiled arrays, then checked against it (:mod:`.mjcf`).
"""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin

from ..errors import ConstraintModelError
from .mjcf import load_mjcf
from .model import ConstrainedModel

_YAML_KEYS = {"closed_loop", "type", "name_mot", "joint_name", "joint_type"}


def load_closed_loop(path: str | Path, *, strict: bool = True) -> ConstrainedModel:
    """A :class:`ConstrainedModel` from a URDF+YAML directory or an MJCF ``.xml`` file.

    Args:
        path: a directory holding ``robot.urdf`` and ``robot.yaml``, or an MJCF file.
        strict: MJCF only: refuse elements that cannot be represented (``False``: drop them
            with a warning listing them, see :func:`.mjcf.load_mjcf`).

    Returns:
        The model with its named constraints, actuated joints (``gear``, ``stiffness``,
        ``spring_reference`` and ``q_reference`` set from the file where it has them).

    Raises:
        ConstraintModelError: a missing file, field or frame, or content the loader cannot
            represent; the message names the file and the field.

    """
    path = Path(path)
    if not path.exists():
        raise ConstraintModelError(f"{path}: no such file or directory")
    if path.is_dir():
        return _load_urdf_yaml(path)
    if path.suffix.lower() in (".xml", ".mjcf") and path.is_file():
        return load_mjcf(path, strict=strict)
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


# ---- MJCF: through MuJoCo's compiler (:mod:`.mjcf`) --------------------------------------------
