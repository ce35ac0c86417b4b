"""The HKP surfaces drawn (issue 26): the meshcat guides, the URDF's tiles, ``rapm check --plot``.

Every drawn point is checked against the surface written out here (not ``rapm_pin.surfaces``).
"""

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from test_curved_mujoco import f_gradient, f_height

import rapm_pin as rp
from rapm_pin import urdf, viz

RAPM = str(Path(sys.executable).parent / "rapm")
EXAMPLE = Path(__file__).parents[1] / "examples" / "data" / "rapm_curved_eminence.toml"
BALL = 0.004  # the condyle balls' radius in the URDF's visuals


def unit_normal(c, x, y):
    n = np.array([*-f_gradient(c, x, y), 1.0])
    return n / np.linalg.norm(n)


def foot_on_surface(c, v, offset):
    """The point ``p`` of ``Z = f`` with ``v = p + offset n(p)``: its residual ``p_z - f``."""
    xy = np.array(v[:2], float)
    for _ in range(60):  # fixed point on (X, Y): contracts for offset * curvature << 1
        xy = v[:2] - offset * unit_normal(c, *xy)[:2]
    z = v[2] - offset * unit_normal(c, *xy)[2]
    return xy, z - f_height(c, *xy)


@pytest.fixture(scope="module")
def curved():
    return rp.load_mechanism(EXAMPLE)


@pytest.mark.parametrize("which", ["reference", "curved"])
def test_the_viewer_draws_the_two_surfaces(which, mech, curved):
    import umsgpack

    m = mech if which == "reference" else curved
    with viz.RapmViewer(m) as viewer:
        viewer.show([0.0, 0.0, 0.0, 0.0])
        commands = viz.scene_commands(viewer.static_html())
    drawn = {c["path"]: c for c in commands if "/hkp_surfaces/" in c.get("path", "")}
    assert set(drawn) == {"/meshcat/rapm/hkp_surfaces/left", "/meshcat/rapm/hkp_surfaces/right"}
    (x_lo, x_hi), (y_lo, y_hi) = m.hkp.x_range, m.hkp.y_abs_range
    for s, side in enumerate(("left", "right")):
        command = drawn[f"/meshcat/rapm/hkp_surfaces/{side}"]
        assert command["type"] == "set_object"
        geometry = command["object"]["geometries"][0]["data"]
        packed = geometry["attributes"]["position"]["array"]
        assert isinstance(packed, umsgpack.Ext)
        vertices = np.frombuffer(packed.data, np.float32).reshape(-1, 3).astype(float)
        assert len(vertices) >= 4 and len(geometry["index"]["array"].data) > 0
        c = m.hkp.coefficients[s]
        feet = []
        for v in vertices:  # each vertex is the guide the ball touches, in {S}
            xy, off = foot_on_surface(c, v, BALL)
            assert abs(off) < 2e-8, (side, v, off)  # float32 of meshcat's buffers
            feet.append(xy)
        feet = np.array(feet)
        sign = 1.0 if s == 0 else -1.0
        # over the HKP range: X from x_range, |Y| from y_abs_range widened by the ball
        np.testing.assert_allclose([feet[:, 0].min(), feet[:, 0].max()], [x_lo, x_hi], atol=1e-8)
        np.testing.assert_allclose(
            sorted(sign * np.array([feet[:, 1].min(), feet[:, 1].max()])),
            [y_lo - BALL, y_hi + BALL],
            atol=1e-8,
        )
    # the URDF's plates are not drawn a second time: the base shows only the crank pivots
    base = [
        c
        for c in commands
        if c.get("path", "").startswith("/meshcat/rapm/visuals/base_") and c["type"] == "set_object"
    ]
    kinds = [c["object"]["geometries"][0]["type"] for c in base]
    assert kinds == ["SphereGeometry"] * m.n_chains, kinds


def test_urdf_of_a_quadric_draws_the_quadric_and_names_it(mech, curved):
    text = urdf.urdf_string(curved)
    assert "HKP surfaces (constraints closed outside this tree" in text
    assert "left [0.018623, -0.684, 0, 8.0, 0, 0]; right [0.018623, -0.684, 0, 8.0, 0, 0]" in text
    base = next(link for link in ET.fromstring(text).findall("link") if link.get("name") == "base")
    tiles = [v for v in base.findall("visual") if v.find("material").get("name") == "socket"]
    assert len(tiles) == 2 * 24
    tilts = []
    for tile in tiles:
        origin = tile.find("origin")
        centre = np.array([float(v) for v in origin.get("xyz").split()])
        R = urdf_rotation([float(v) for v in origin.get("rpy").split()])
        thickness = float(tile.find("geometry/box").get("size").split()[2])
        lower_face = centre - 0.5 * thickness * R[:, 2]
        c = curved.hkp.coefficients[0 if centre[1] > 0 else 1]
        xy, off = foot_on_surface(c, lower_face, BALL)
        assert abs(off) < 1e-12  # the tile's lower face touches the ball on the surface
        np.testing.assert_allclose(R[:, 2], unit_normal(c, *xy), atol=1e-12)  # tangent there
        tilts.append(np.degrees(np.arccos(R[2, 2])))
    assert np.ptp(tilts) > 5.0  # not one plane: the tiles follow the bend (16 /m over 13 mm)
    # the plane's URDF keeps its one plate per condyle
    assert urdf.urdf_string(mech).count('material name="socket"/>') == 2


def urdf_rotation(rpy):
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_check_draws_the_surfaces_it_checks(tmp_path, curved, monkeypatch):
    """The side views: the profile is ``f`` above the home tangent plane; the path lies on it."""
    from rapm_pin import plots, reports

    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig) or Path(path))
    traj = rp.reference_trajectory(duration=1.0)
    reports.workspace_figure(curved, traj, tmp_path / "w.png")
    side_views = [ax for ax in figures[0].axes if ax.name == "rectilinear"]
    assert len(side_views) == 2 and len(figures[0].axes) == 4  # two 3-D views above
    for s, ax in enumerate(side_views):
        c = curved.hkp.coefficients[s]
        x0, y0 = (-0.026, 0.072 * (1 if s == 0 else -1))
        z0, slope = f_height(c, x0, y0), f_gradient(c, x0, y0)[0]
        profile, path = ax.lines
        x = profile.get_xdata() / 1e3
        want = f_height(c, x, y0) - z0 - slope * (x - x0)
        np.testing.assert_allclose(profile.get_ydata() / 1e3, want, rtol=0, atol=1e-15)
        assert np.ptp(want) > 1e-3  # the bend of 16 /m: 1 mm over the range
        np.testing.assert_allclose([x.min(), x.max()], curved.hkp.x_range, atol=1e-15)
        # the condyle path on the surface (here f does not depend on Y: c2 = c4 = c5 = 0)
        xp = path.get_xdata() / 1e3
        z_path = path.get_ydata() / 1e3
        np.testing.assert_allclose(z_path, f_height(c, xp, y0) - z0 - slope * (xp - x0), atol=1e-12)
        assert np.ptp(xp) > 5e-3  # the chew slides the condyle 6-7 mm along the eminence


def test_rapm_check_plot(tmp_path):
    out = tmp_path / "surfaces.png"
    r = subprocess.run(
        [RAPM, "check", str(EXAMPLE), "--plot", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == f"figure of the HKP surfaces: {out}"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20000
    r = subprocess.run(
        [RAPM, "check", str(EXAMPLE), "--plot", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--force" in r.stderr


def test_the_animated_condyles_touch_the_drawn_guides(curved):
    """Along the chew the viewer's condyle balls (radius ``BALL``) sit on the drawn surfaces."""
    import pinocchio as pin

    traj = rp.reference_trajectory()
    with viz.RapmViewer(curved) as viewer:
        model, data = viewer.model, viewer.model.createData()
        for q in viewer.configurations(traj.q[::500]):
            pin.framesForwardKinematics(model, data, q)
            for s, side in enumerate("LR"):
                p = data.oMf[model.getFrameId(f"condyle_{side}")].translation
                c = curved.hkp.coefficients[s]
                assert abs(p[2] - f_height(c, p[0], p[1])) < 1e-12
