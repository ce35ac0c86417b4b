"""The generated visuals of models whose files carry no geometry cover every joint."""

from rapm_pin.closed_loop.four_bar import four_bar
from rapm_pin.closed_loop.visuals import simple_geometry


def test_generated_visuals_cover_every_joint_and_segment():
    cm = four_bar()
    geom = simple_geometry(cm)
    names = [g.name for g in geom.geometryObjects]
    assert sum(n.startswith("joint_") for n in names) == cm.model.njoints - 1
    assert sum(n.startswith("segment_") for n in names) == 3  # two links and the loop tip
