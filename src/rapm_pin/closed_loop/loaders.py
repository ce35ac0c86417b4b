"""Closed-loop models from files: a ``robot.urdf`` + ``robot.yaml`` directory, or an MJCF file.

URDF + YAML (the convention of Gepetto's example-parallel-robots, read by :mod:`.urdf_yaml`):
``closed_loop`` pairs, ``type``, ``name_mot``, ``joint_name`` / ``joint_type`` (``SPHERICAL``,
``FIXED``, ``UJOINT_ab``) and revolute triples made ball joints. Constraints are built in
``LOCAL`` and named ``"<frame A>=<frame B>"``. Meshes are not loaded (the files name meshes that
are not shipped).

MJCF: compiled by MuJoCo, the reference implementation of the format, and built from its
compiled arrays, then checked against it (:mod:`.mjcf`).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ConstraintModelError
from .mjcf import load_mjcf
from .model import ConstrainedModel
from .urdf_yaml import urdf_yaml_tree


def load_closed_loop(
    path: str | Path, *, free_flyer: bool = False, strict: bool = True
) -> ConstrainedModel:
    """A :class:`ConstrainedModel` from a URDF+YAML directory or an MJCF ``.xml`` file.

    Args:
        path: a directory holding ``robot.urdf`` and ``robot.yaml`` (read as
            :mod:`.urdf_yaml` says), or an MJCF file.
        free_flyer: URDF+YAML only: give the tree a free-flyer root joint.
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
        return _load_urdf_yaml(path, free_flyer)
    if free_flyer:
        raise ConstraintModelError(f"{path}: free_flyer is for URDF+YAML (MJCF has <freejoint>)")
    if path.suffix.lower() in (".xml", ".mjcf") and path.is_file():
        return load_mjcf(path, strict=strict)
    raise ConstraintModelError(
        f"{path}: neither a robot.urdf + robot.yaml directory nor an MJCF file"
    )


# ---- URDF + YAML ----------------------------------------------------------------------------
def _load_urdf_yaml(folder: Path, free_flyer: bool) -> ConstrainedModel:
    model, constraints, motors, frozen = urdf_yaml_tree(folder, free_flyer)
    cm = ConstrainedModel(model, constraints, motors)
    cm.frozen_motors = tuple(frozen)
    return cm


# ---- MJCF: through MuJoCo's compiler (:mod:`.mjcf`) --------------------------------------------
