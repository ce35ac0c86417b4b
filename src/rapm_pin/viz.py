"""Meshcat views of the mechanism: poses, animations and self-contained HTML exports.

The tree configuration of a pose closes every loop (closed-form inverse kinematics), so the
couplers visibly meet the mandible at ``M_i``. The two HKP surfaces (planes or quadrics) are
drawn as meshes of the guides the condyle balls touch (``hkp_surface_meshes``), under
``<root>/hkp_surfaces/left`` and ``right``. ``initViewer(open=False)`` starts a meshcat
server subprocess; ``RapmViewer.close()`` stops it.
"""

from __future__ import annotations

import base64
import contextlib
import html as html_text
import io
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .mechanism import Mechanism
from .pinocchio_model import PinocchioRAPM, build_model
from .surfaces import patch, side_y_range
from .urdf import CONDYLE_BALL_RADIUS, urdf_string

#: Colour and opacity of the drawn HKP guides.
SURFACE_COLOUR, SURFACE_OPACITY = 0x4DB366, 0.6


def hkp_surface_meshes(mech: Mechanism, offset: float = CONDYLE_BALL_RADIUS) -> dict:
    """Triangle meshes of the two HKP guides over their ranges (``surfaces.patch``).

    Each covers ``hkp.x_range`` and the condyle's ``y_abs_range`` (widened by ``offset``), on
    the surface of the condyle centre (Eq. 1's plane or the quadric) moved by ``offset`` along
    its unit normal: the guide a ball of radius ``offset`` touches.

    Args:
        mech: the mechanism.
        offset: distance from the centre's surface along the normal (m).

    Returns:
        ``{"left": (vertices (n, 3), faces (m, 3)), "right": ...}`` in ``{S}`` (m).
    """
    return {
        side: patch(
            mech.hkp.coefficients[s],
            mech.hkp.x_range,
            side_y_range(mech.hkp.y_abs_range, s, offset),
            offset,
        )
        for s, side in enumerate(("left", "right"))
    }


class RapmViewer:
    """A meshcat viewer of one mechanism.

    Args:
        mech: the mechanism to show.
        zmq_url: an existing meshcat server's ZMQ address (None: start a new server).
        open: open the scene in a browser tab.
    """

    def __init__(self, mech: Mechanism, *, zmq_url: str | None = None, open: bool = False):
        """Load ``mech`` into meshcat: a new server or the one at ``zmq_url`` (``open``: a tab)."""
        from pinocchio.visualize import MeshcatVisualizer  # imports meshcat: only for a viewer

        self.mech = mech
        self.model = build_model(mech)
        self.visual_model = pin.buildGeomFromUrdfString(  # the HKP guides: meshes below
            self.model, urdf_string(mech, surfaces=False), pin.GeometryType.VISUAL
        )
        self.pinocchio = PinocchioRAPM(mech, self.model)
        self.viz = MeshcatVisualizer(self.model, self.visual_model, self.visual_model)
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL; we expose .url
            self.viz.initViewer(open=open, zmq_url=zmq_url)
        self.viz.loadViewerModel(rootNodeName="rapm")
        self._draw_surfaces("rapm")
        self.viz.setBackgroundColor("white")
        self.set_camera()

    @property
    def url(self) -> str:
        """The web address of the meshcat scene."""
        return self.viz.viewer.url()

    def set_camera(self) -> None:
        """A front-left view of the mandible from about 0.25 m, without grid and axes."""
        viewer = self.viz.viewer
        viewer["/Grid"].set_property("visible", False)
        viewer["/Axes"].set_property("visible", False)
        viewer["/Cameras/default"].set_transform(_translation([0.0, 0.0, 0.03]))
        # meshcat's camera frame is Y-up: [x, z, -y] of {S}
        viewer["/Cameras/default/rotated/<object>"].set_property("position", [0.2, 0.07, -0.13])

    def _draw_surfaces(self, root: str) -> None:
        """The two HKP guides as fixed meshes under ``root/hkp_surfaces``."""
        import meshcat.geometry as geometry  # meshcat: only for a viewer

        material = geometry.MeshLambertMaterial(
            color=SURFACE_COLOUR, opacity=SURFACE_OPACITY, transparent=True
        )
        for side, (vertices, faces) in hkp_surface_meshes(self.mech).items():
            self.viz.viewer[f"{root}/hkp_surfaces/{side}"].set_object(
                geometry.TriangularMeshGeometry(vertices, faces), material
            )

    def configurations(self, q_EE: ArrayLike) -> np.ndarray:
        """Tree configurations of task poses (closed-form IK: every loop closed).

        Args:
            q_EE: task poses ``(N, 4)`` or one ``(4,)`` (m, rad).

        Returns:
            The Pinocchio configurations ``(N, nq)``.
        """
        return self.pinocchio.seed_configuration(np.atleast_2d(np.asarray(q_EE, float)))

    def show(self, q_EE: ArrayLike) -> None:
        """Display one pose.

        Args:
            q_EE: the task pose ``[X, Y, alpha, beta]`` ``(4,)`` (m, rad).
        """
        self.viz.display(self.configurations(q_EE)[0])

    def add_reference(self, offset: ArrayLike = (0.0, -0.22, 0.0)) -> None:
        """Add a second copy of the mechanism (root node ``reference``) beside the main one.

        It shows a reference motion beside the simulated one.

        Args:
            offset: its shift ``(3,)`` (m, in ``{S}``).
        """
        from pinocchio.visualize import MeshcatVisualizer  # imports meshcat: only for a viewer

        self.ref_viz = MeshcatVisualizer(self.model, self.visual_model, self.visual_model)
        self.ref_viz.initViewer(viewer=self.viz.viewer)
        self.ref_viz.loadViewerModel(rootNodeName="reference")
        self._draw_surfaces("reference")
        self.viz.viewer["reference"].set_transform(_translation(offset))

    def animate(
        self,
        q_EE: np.ndarray,
        fps: float = 30.0,
        *,
        play: bool = True,
        repetitions: int = 1,
        q_reference: np.ndarray | None = None,
    ) -> None:
        """Record task poses as a meshcat animation.

        Args:
            q_EE: the poses ``(N, 4)`` (m, rad), one a frame.
            fps: frames per second.
            play: start playing at once.
            repetitions: how many times it plays.
            q_reference: poses ``(N, 4)`` shown beside them (see ``add_reference``), or None.
        """
        from meshcat.animation import Animation  # meshcat: optional, only for a viewer

        pairs = [(self.viz, self.configurations(q_EE))]
        if q_reference is not None:
            if not hasattr(self, "ref_viz"):
                self.add_reference()
            pairs.append((self.ref_viz, self.configurations(q_reference)))
        anim = Animation(default_framerate=fps)
        viewer = self.viz.viewer
        try:
            for k in range(len(pairs[0][1])):
                with anim.at_frame(viewer, k) as frame:
                    for viz, Q in pairs:
                        viz.viewer = frame  # updatePlacements writes into the animation frame
                        viz.display(Q[k])
        finally:
            for viz, _ in pairs:
                viz.viewer = viewer
        viewer.set_animation(anim, play=play, repetitions=repetitions)

    def static_html(self) -> str:
        """The current scene (and animation) as one self-contained HTML page.

        Returns:
            The HTML text (scripts and meshes inlined).
        """
        return self.viz.viewer.static_html()

    def close(self) -> None:
        """Stop the meshcat server subprocess this viewer started (if any)."""
        window = self.viz.viewer.window
        proc = getattr(window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except Exception:  # pragma: no cover - a server that ignores SIGTERM
                proc.kill()
                proc.wait(timeout=5)

    def __enter__(self) -> "RapmViewer":
        """The viewer itself; leaving the ``with`` block closes it."""
        return self

    def __exit__(self, *exc) -> None:
        """Stop the meshcat server (see ``close``)."""
        self.close()


def start_detached_server(timeout: float = 30.0) -> tuple[subprocess.Popen, str, str]:
    """A meshcat server in its own session that outlives this process (``rapm view --no-wait``).

    Its output goes to an unlinked temporary file (so no pipe breaks when we exit).

    Args:
        timeout: seconds to wait for the server to report its URLs.

    Returns:
        ``(proc, zmq_url, web_url)``; stop the server with ``proc.terminate()`` or ``kill pid``.

    Raises:
        RuntimeError: the server did not report its URLs within ``timeout`` seconds.
    """
    log = tempfile.NamedTemporaryFile(prefix="rapm-meshcat-", suffix=".log", delete=False)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + timeout
        while True:
            text = Path(log.name).read_text(errors="replace")
            zmq, web = re.search(r"zmq_url=(\S+)", text), re.search(r"web_url=(\S+)", text)
            if zmq and web:
                return proc, zmq.group(1), web.group(1)
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError(f"the meshcat server did not start: {text.strip()[-300:]}")
            time.sleep(0.05)
    finally:
        log.close()
        os.unlink(log.name)


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def show(
    mech: Mechanism, q_EE: ArrayLike, viewer: RapmViewer | None = None, *, open: bool = False
) -> RapmViewer:
    """Display ``mech`` at a pose in a (new or given) meshcat viewer.

    Args:
        mech: the mechanism.
        q_EE: the task pose ``(4,)`` (m, rad).
        viewer: a viewer to reuse (None: a new one, with its own server).
        open: open a new viewer's scene in a browser tab.

    Returns:
        The viewer (its ``url`` is the scene's address; ``close()`` stops its server).
    """
    viewer = viewer or RapmViewer(mech, open=open)
    viewer.show(q_EE)
    return viewer


#: The id of the time readout ``with_overlay`` adds to a page.
TIME_READOUT_ID = "rapm-time"


def with_overlay(html: str, labels: list[str], frame_times: ArrayLike, fps: float) -> str:
    """A ``static_html`` page with a legend naming each robot and a readout of the motion's time.

    The readout follows meshcat's animation player (``viewer.animator.time``, seconds of
    playback at ``fps``): frame ``k`` shows ``t = frame_times[k]``.

    Args:
        html: the page (``RapmViewer.static_html``).
        labels: one line each (e.g. which robot is the simulated one and which the reference).
        frame_times: ``(n_frames,)`` the motion's time at each animation frame (s).
        fps: the animation's frames per second.

    Returns:
        The page with the legend and the readout (fixed, top left).
    """
    times = [round(float(v), 6) for v in np.asarray(frame_times, dtype=float)]
    lines = "".join(f"<div>{html_text.escape(line)}</div>" for line in labels)
    overlay = (
        '<div id="rapm-overlay" style="position:fixed;left:12px;top:12px;z-index:10;'
        "font:14px sans-serif;background:rgba(255,255,255,0.85);padding:6px 10px;"
        f'border-radius:4px">{lines}<div id="{TIME_READOUT_ID}" style="font-weight:bold">'
        f"t = {times[0]:.3f} s</div></div>\n"
        "<script>(function () {\n"
        f"  var times = {json.dumps(times)}, fps = {float(fps)!r};\n"
        f'  var readout = document.getElementById("{TIME_READOUT_ID}");\n'
        "  function tick() {\n"
        "    var a = (typeof viewer !== 'undefined') ? viewer.animator : null;\n"
        "    if (a) {\n"
        "      var k = Math.min(times.length - 1, Math.max(0, Math.round(a.time * fps)));\n"
        "      readout.textContent = 't = ' + times[k].toFixed(3) + ' s';\n"
        "    }\n"
        "    window.requestAnimationFrame(tick);\n"
        "  }\n"
        "  tick();\n"
        "})();</script>\n"
    )
    head, sep, tail = html.rpartition("</body>")
    return head + overlay + sep + tail if sep else html + overlay


def scene_commands(html: str) -> list[dict]:
    """Decode the meshcat commands embedded in a ``static_html`` page (msgpack, base64).

    Args:
        html: the page.

    Returns:
        The commands (dicts with ``type``, ``path``, ...), in page order.
    """
    import umsgpack  # meshcat's msgpack codec: only when a page is decoded

    blobs = re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
