"""Simple generated visuals for models whose files carry no geometry (meshes not shipped).

A sphere at every joint and a thin cylinder from each joint to each child joint and to each
constraint frame, so a loop shows as closed when its two sides meet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .model import ConstrainedModel

if TYPE_CHECKING:  # the type only: meshcat is optional and heavy
    from pinocchio.visualize import MeshcatVisualizer


def simple_geometry(cm: ConstrainedModel, radius: float | None = None) -> pin.GeometryModel:
    """A ``GeometryModel`` of spheres and cylinders for ``cm.model``.

    Args:
        cm: the closed-loop model.
        radius: sphere radius (m); default 3 % of the longest segment.

    Returns:
        The geometry (one sphere per joint, one cylinder per segment).

    """
    import coal  # the collision library Pinocchio 4 ships; only the visuals need it

    model = cm.model
    segments = []  # (joint, start, end) in the joint frame
    for j in range(1, model.njoints):
        parent = model.parents[j]
        if parent:
            segments.append((parent, np.zeros(3), model.jointPlacements[j].translation.copy()))
    for rows in cm.rows[: len(cm.constraints)]:
        for fid in rows.frames:
            frame = model.frames[fid]
            if frame.parentJoint:
                segments.append(
                    (frame.parentJoint, np.zeros(3), frame.placement.translation.copy())
                )
    longest = max((np.linalg.norm(e - s) for _, s, e in segments), default=0.1)
    radius = radius or 0.03 * max(longest, 1e-3)
    geom = pin.GeometryModel()
    for j in range(1, model.njoints):
        obj = pin.GeometryObject(
            f"joint_{model.names[j]}", j, pin.SE3.Identity(), coal.Sphere(radius)
        )
        obj.meshColor = np.array([0.8, 0.2, 0.2, 1.0])
        geom.addGeometryObject(obj)
    for k, (j, start, end) in enumerate(segments):
        length = float(np.linalg.norm(end - start))
        if length < 1e-9:
            continue
        axis = (end - start) / length
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis).matrix()
        placement = pin.SE3(rotation, (start + end) / 2)
        obj = pin.GeometryObject(f"segment_{k}", j, placement, coal.Cylinder(radius / 2, length))
        obj.meshColor = np.array([0.6, 0.6, 0.65, 1.0])
        geom.addGeometryObject(obj)
    return geom


def show(cm: ConstrainedModel, q: np.ndarray) -> MeshcatVisualizer:
    """Open a meshcat viewer on a configuration (for the examples' ``--show``).

    Args:
        cm: the closed-loop model.
        q: ``(nq,)`` configuration to display.

    Returns:
        The ``MeshcatVisualizer`` (keep it to animate).

    """
    from pinocchio.visualize import MeshcatVisualizer  # meshcat: optional, heavy

    geom = simple_geometry(cm)
    viz = MeshcatVisualizer(cm.model, geom, geom)
    viz.initViewer(open=True)
    viz.loadViewerModel()
    viz.display(q)
    return viz
