"""URDF of the RAPM as a kinematic tree (the loops and the HKPs are closed by constraints).

Tree: ``base -> PX -> PY -> PZ -> RX(alpha) -> RY(beta) -> RZ(gamma) -> mandible`` (massless
intermediate links, ``R = Rx Ry Rz`` as in Eq. 2), and for every chain
``base -> <name>_crank`` (revolute about the shaft, frame ``{C_i}`` at home)
``-> <name>_u1`` (about ``Y_Ni``) ``-> <name>_u2`` (about ``Z_Ni``) ``-> <name>_coupler``: a
universal joint at ``S_i`` whose frame is ``{N_i}`` at home. Fixed frames: ``<name>_M_coupler``
(coupler tip), ``<name>_M_ee`` (on the mandible), ``condyle_L``, ``condyle_R``, ``incisor``,
``bite_point``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .io import atomic_write_text
from .mechanism import Mechanism, models_dir
from .surfaces import gradient, height, side_y_range, unit_normal

EE_JOINTS = ("PX", "PY", "PZ", "RX", "RY", "RZ")
#: Radius of the condyle balls drawn on the mandible (m); the HKP guides are drawn touching them.
CONDYLE_BALL_RADIUS = 0.004


def escape(text: str) -> str:
    """``&``, ``<`` and ``>`` as XML entities.

    Not ``xml.sax.saxutils.escape``: it imports urllib and ssl, 8 ms of every ``rapm`` start.

    Args:
        text: any text.

    Returns:
        The text, safe in an XML attribute or element.
    """
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _comment(text: str) -> str:
    """``text`` safe inside an XML comment (no ``--``, escaped markup)."""
    return escape(text).replace("--", "- -")


def _f(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw angles of a rotation matrix.

    Args:
        R: rotation matrix ``(3, 3)``.

    Returns:
        ``[roll, pitch, yaw]`` (rad) with ``R = Rz(yaw) Ry(pitch) Rx(roll)``; at gimbal lock
        (``|pitch| = pi/2``) the yaw is folded into the roll.
    """
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything in roll
        return np.array([np.arctan2(-R[1, 2], R[1, 1]), pitch, 0.0])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def _origin(xyz, R=None) -> str:
    rpy = np.zeros(3) if R is None else matrix_to_rpy(R)
    return f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'


def _inertial(mass: float, inertia: np.ndarray, com=(0.0, 0.0, 0.0)) -> str:
    I = np.asarray(inertia)
    return (
        f'    <inertial>\n      {_origin(com)}\n      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
        f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>\n    </inertial>\n'
    )


def _visual(geometry: str, xyz=(0.0, 0.0, 0.0), R=None, material: str = "grey") -> str:
    return (
        f"    <visual>\n      {_origin(xyz, R)}\n"
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{material}"/>\n    </visual>\n'
    )


_ALONG_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # cylinder z -> x


def _rod_visual(a, b, radius: float, material: str) -> str:
    """A cylinder from point ``a`` to point ``b`` (same frame)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.linalg.norm(d))
    z = d / length
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return _visual(
        f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>', 0.5 * (a + b), R, material
    )


def _link(name: str, body: str = "") -> str:
    return f'  <link name="{escape(name)}">\n{body}  </link>\n'


def _joint(name, kind, parent, child, xyz=(0, 0, 0), R=None, axis=None, limit=None) -> str:
    s = (
        f'  <joint name="{escape(name)}" type="{kind}">\n'
        f'    <parent link="{escape(parent)}"/>\n'
        f'    <child link="{escape(child)}"/>\n'
        f"    {_origin(xyz, R)}\n"
    )
    if axis is not None:
        s += f'    <axis xyz="{_vec(axis)}"/>\n'
    if limit is not None:
        s += (
            f'    <limit lower="{_f(limit[0])}" upper="{_f(limit[1])}" '
            'effort="100" velocity="100"/>\n'
        )
    return s + "  </joint>\n"


def _surface_comment(mech: Mechanism) -> str:
    """An XML comment with the quadric HKP surfaces (constraints, not joints of the tree)."""
    rows = "; ".join(
        f"{side} [{', '.join(_f(v) for v in c)}]"
        for side, c in zip(("left", "right"), mech.hkp.coefficients)
    )
    return (
        "<!-- HKP surfaces (constraints closed outside this tree, drawn on the base as tiles "
        f"of the guide the condyle balls touch): Z = c0 + c1 X + c2 Y + c3 X^2 + c4 X Y + c5 Y^2 "
        f"in {{S}}, c = {_comment(rows)} -->\n"
    )


def _surface_visuals(mech: Mechanism, r_ball: float) -> str:
    """The base's HKP guides: a plate per plane, tiles of the guide per quadric.

    A plate (or tile) of 2 mm lies on the guide the condyle ball of radius ``r_ball`` touches:
    its lower face ``r_ball`` along the normal from the surface of the condyle centre, which is
    a plane (Eq. 1) or a quadric (issue 26; tiles tangent at their centres, 8 x 3 per condyle).
    """
    xl, xh = mech.hkp.x_range
    out = ""
    if not mech.hkp.curved:  # the paper's plane: one plate per condyle
        p1, p2 = mech.hkp.p1, mech.hkp.p2
        yl, yh = mech.hkp.y_abs_range
        tilt = np.arctan(p1)
        R_plane = np.array(
            [[np.cos(tilt), 0, -np.sin(tilt)], [0, 1, 0], [np.sin(tilt), 0, np.cos(tilt)]]
        )
        for sgn in (1.0, -1.0):
            xc = 0.5 * (xl + xh)
            centre = np.array([xc, sgn * 0.5 * (yl + yh), p1 * xc + p2]) + R_plane @ [
                0,
                0,
                r_ball + 0.001,
            ]
            length = (xh - xl) * np.sqrt(1 + p1**2)
            out += _visual(
                f'<box size="{_vec([length, yh - yl + 2 * r_ball, 0.002])}"/>',
                centre,
                R_plane,
                "socket",
            )
        return out
    n_x, n_y = 8, 3
    for side, c in enumerate(mech.hkp.coefficients):
        y_lo, y_hi = side_y_range(mech.hkp.y_abs_range, side, r_ball)
        dx, dy = (xh - xl) / n_x, (y_hi - y_lo) / n_y
        for i in range(n_x):
            for j in range(n_y):
                x, y = xl + (i + 0.5) * dx, y_lo + (j + 0.5) * dy
                f_x, f_y = gradient(c, x, y)
                n = unit_normal(c, x, y)
                t = np.array([1.0, 0.0, f_x]) / np.hypot(1.0, f_x)
                R = np.column_stack([t, np.cross(n, t), n])
                centre = np.array([x, y, float(height(c, x, y))]) + (r_ball + 0.001) * n
                size = [dx * np.hypot(1.0, f_x), dy * np.hypot(1.0, f_y), 0.002]
                out += _visual(f'<box size="{_vec(size)}"/>', centre, R, "socket")
    return out


def urdf_string(mech: Mechanism, name: str = "rapm", *, surfaces: bool = True) -> str:
    """The URDF tree of ``mech``: each chain's crank, universal joint and coupler on the base.

    The HKPs are constraints, not joints: the tree carries them as visuals on the base (a plate
    per plane; tiles of each quadric, whose coefficients an XML comment gives).

    Args:
        mech: the mechanism.
        name: the robot's name in the URDF.
        surfaces: draw the HKP guides on the base (False: a viewer draws them itself).

    Returns:
        The URDF text (deterministic: the same mechanism gives the same bytes).
    """
    pi = np.pi
    ee = mech.end_effector
    out = [
        '<?xml version="1.0"?>\n',
        f"<!-- Generated by rapm_pin.urdf from {_comment(Path(mech.source).name)}; "
        "do not edit. -->\n",
        f'<robot name="{escape(name)}">\n',
        '  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>\n',
        '  <material name="bone"><color rgba="0.93 0.87 0.75 1"/></material>\n',
        '  <material name="crank"><color rgba="0.2 0.4 0.8 1"/></material>\n',
        '  <material name="coupler"><color rgba="0.85 0.3 0.2 1"/></material>\n',
        '  <material name="joint"><color rgba="0.15 0.15 0.15 1"/></material>\n',
        '  <material name="socket"><color rgba="0.3 0.7 0.4 0.6"/></material>\n',
    ]
    r_ball = CONDYLE_BALL_RADIUS
    if mech.hkp.curved:
        out.insert(2, _surface_comment(mech))
    base_body = _surface_visuals(mech, r_ball) if surfaces else ""
    for c in mech.chains:
        base_body += _visual('<sphere radius="0.003"/>', c.G, None, "joint")
    out.append(_link("base", base_body))

    parent = "base"
    axes = {
        "PX": ("prismatic", [1, 0, 0]),
        "PY": ("prismatic", [0, 1, 0]),
        "PZ": ("prismatic", [0, 0, 1]),
        "RX": ("revolute", [1, 0, 0]),
        "RY": ("revolute", [0, 1, 0]),
        "RZ": ("revolute", [0, 0, 1]),
    }
    for j in EE_JOINTS:
        child = "mandible" if j == "RZ" else f"ee_{j.lower()}"
        kind, axis = axes[j]
        limit = (-0.1, 0.1) if kind == "prismatic" else (-pi, pi)
        if child != "mandible":
            out.append(_link(child))
        out.append(_joint(j, kind, parent, child, axis=axis, limit=limit))
        parent = child

    body = _inertial(ee.mass, ee.com_inertia)
    # a U-shaped mandible: chin, two bodies, two rami up to the condyles
    chin = np.array([ee.incisor[0] - 0.006, 0.0, ee.incisor[2] - 0.012])
    for T in mech.hkp.condyles:
        s = np.sign(T[1])
        molar = np.array([0.03, s * 0.042, -0.012])
        angle = np.array([T[0] + 0.004, s * (abs(T[1]) - 0.01), -0.016])
        for a, b in ((chin, molar), (molar, angle), (angle, T - [0, 0, r_ball])):
            body += _rod_visual(a, b, 0.0045, "bone")
        body += _visual(f'<sphere radius="{_f(r_ball)}"/>', T, None, "bone")
    body += _visual('<sphere radius="0.004"/>', ee.incisor, None, "bone")
    for c in mech.chains:
        body += _visual('<sphere radius="0.0025"/>', c.M, None, "joint")
    out.append(_link("mandible", body))
    for fname, pos in (
        ("condyle_L", mech.hkp.condyle_left),
        ("condyle_R", mech.hkp.condyle_right),
        ("incisor", ee.incisor),
        ("bite_point", ee.bite_point),
    ):
        out.append(_link(fname))
        out.append(_joint(f"{fname}_fixed", "fixed", "mandible", fname, xyz=pos))

    for c in mech.chains:
        n = c.name
        R_C0, R_N0 = c.R_C0, c.R_N0
        rc, L = c.crank_radius, c.coupler_length
        # inertial origins at the mass centres (a balanced crank's is G, a rod's its midpoint)
        crank_body = _inertial(c.crank_mass, c.crank_com_inertia, com=c.crank_com_C)
        crank_body += _visual(
            f'<cylinder radius="0.002" length="{_f(rc)}"/>', [rc / 2, 0, 0], _ALONG_X, "crank"
        )
        crank_body += _visual('<cylinder radius="0.004" length="0.006"/>', [0, 0, 0], None, "crank")
        out.append(_link(f"{n}_crank", crank_body))
        out.append(
            _joint(
                f"{n}_crank",
                "revolute",
                "base",
                f"{n}_crank",
                xyz=c.G,
                R=R_C0,
                axis=[0, 0, 1],
                limit=(-pi, pi),
            )
        )
        out.append(_link(f"{n}_u"))
        out.append(
            _joint(
                f"{n}_u1",
                "revolute",
                f"{n}_crank",
                f"{n}_u",
                xyz=[rc, 0, 0],
                R=R_C0.T @ R_N0,
                axis=[0, 1, 0],
                limit=(-pi, pi),
            )
        )
        d = c.coupler_com_distance
        cb = _inertial(c.coupler_mass, np.diag(c.coupler_inertia), com=(d, 0.0, 0.0))
        cb += _visual(
            f'<cylinder radius="0.0012" length="{_f(L)}"/>', [L / 2, 0, 0], _ALONG_X, "coupler"
        )
        cb += _visual('<sphere radius="0.0022"/>', [0, 0, 0], None, "joint")
        out.append(_link(f"{n}_coupler", cb))
        out.append(
            _joint(f"{n}_u2", "revolute", f"{n}_u", f"{n}_coupler", axis=[0, 0, 1], limit=(-pi, pi))
        )
        out.append(_link(f"{n}_M_coupler"))
        out.append(
            _joint(f"{n}_M_coupler_fixed", "fixed", f"{n}_coupler", f"{n}_M_coupler", xyz=[L, 0, 0])
        )
        out.append(_link(f"{n}_M_ee"))
        out.append(_joint(f"{n}_M_ee_fixed", "fixed", "mandible", f"{n}_M_ee", xyz=c.M))
    out.append("</robot>\n")
    return "".join(out)


def write_urdf(mech: Mechanism, path: str | Path) -> Path:
    """Write the URDF tree of ``mech`` (``urdf_string``) atomically.

    Args:
        mech: the mechanism.
        path: the target file.

    Returns:
        ``path`` as a ``Path``.

    Raises:
        OSError: the file cannot be written (nothing is left behind).
    """
    path = Path(path)
    atomic_write_text(path, urdf_string(mech))
    return path


def reference_urdf_path() -> Path:
    """The checked-in URDF of the reference mechanism.

    Returns:
        The path of ``models/urdf/rapm_reference.urdf``.
    """
    return models_dir() / "urdf" / "rapm_reference.urdf"
