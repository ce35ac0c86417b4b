"""MJCF (MuJoCo's model format) of the closed-loop RAPM: ``rapm mjcf M.toml -o OUT.xml``.

The kinematic tree is the URDF's (``rapm_pin.urdf.urdf_string``), translated element by element:
every link a body, every joint a MuJoCo joint with the same name and axis, every inertial the same
mass, mass centre and tensor, every visual a geom that neither collides nor weighs, every named
point (``condyle_L``, ``incisor``, ``bite_point``, ``<chain>_M_coupler``, ``<chain>_M_ee``) a
site; joints separated only by a massless frame share one body (MuJoCo refuses massless moving
bodies and composes a body's joints in order, as the chain of frames did).
Nothing of the geometry is computed here, so the MJCF follows the URDF wherever it changes.

- Loops: each ``<chain>_M_coupler = <chain>_M_ee`` is an ``<equality><connect>`` between the
  coupler and the mandible (the ball joint at ``M_i``), its anchor the coupler's tip; MuJoCo
  places the mandible's point where the anchor is at ``qpos0``, the home pose, where every loop
  is closed, so it is ``M_i`` exactly. Body-and-anchor (not site) connects, so that Pinocchio's
  MJCF reader, and with it ``rp.load_closed_loop``, reads the file too.
- HKP planes: MuJoCo has no point-on-plane equality. A carriage sliding on the plane, joined to
  the condyle by a ``connect``, would need a mass (MuJoCo refuses a moving body without one), and
  MuJoCo's constraint regulariser grows with its inverse mass: light, it is soft; heavy, it is
  not the mechanism. So the planes are built into the mandible's joints, which is exact: the
  URDF's six ``PX..RZ`` become four, ``hkp_u, hkp_w`` (slides of the condyle midpoint ``C`` in
  the plane), ``hkp_n`` (a hinge about the normal through ``C``) and ``hkp_axis`` (a hinge
  about the condyle axis), so both condyles stay on the plane for every value
  (``mandible_joint_values`` maps a pose to them). MuJoCo reports the two normal forces only as
  the mandible's joint reaction.
- Curved HKP surfaces (``hkp.surface = "quadric"``) are refused (``curved_refusal``): no chain
  of joints keeps two points on two second-order surfaces, and MuJoCo has no point-on-surface
  equality. ``mjcf_string(mech, hkp_joints=False)`` writes the tree with the loops and the
  mandible's six free joints ``PX..RZ`` for a caller that closes the HKPs itself
  (tests/test_curved_mujoco.py does, as an independent check of the torques).
- Motors: a ``<motor>`` on each crank joint, gear 1 (the control is the torque, N*m).
- A coupler's axial moment, zero in the mechanism file (its spin carries no energy, Eq. 14),
  becomes ``INERTIA_FLOOR`` times its transverse moment: MuJoCo needs positive moments.

MuJoCo's equality constraints are soft: ``mj_forward`` solves them with a regulariser
(``solimp``, here MuJoCo's stiffest, and ``solref``), so at an exactly closed state its
accelerations are not the rigid mechanism's; along a simulation the loops stretch by
micrometres instead. The rigid dynamics of the file (its mass matrix, bias forces, motors and
constraint rows) is the package's to 1e-9 (tests/test_mjcf_export.py).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .errors import MechanismError
from .io import atomic_write_text
from .mechanism import Mechanism
from .urdf import escape, urdf_string

#: Smallest principal moment of a body, relative to its largest: a coupler has no axial moment
#: (its spin carries no energy, Eq. 14), MuJoCo refuses a zero one; 1e-6 of the transverse moment
#: changes the torques by about 1e-10 relative on the reference chew.
INERTIA_FLOOR = 1e-6
#: ``solimp`` of every equality: MuJoCo's largest impedance, the stiffest constraint it has.
EQUALITY_SOLIMP = "0.9999 0.9999 0.001 0.5 2"
#: ``solref`` of every equality: time constant (s) and damping ratio of the drift correction.
EQUALITY_SOLREF = "0.005 1"
#: Simulation step (s): the package's control period.
TIMESTEP = 1e-3
_JOINT_TYPES = {"revolute": "hinge", "continuous": "hinge", "prismatic": "slide"}


def _num(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def _vec(values) -> str:
    return " ".join(_num(x) for x in values)


def _rpy_matrix(rpy) -> np.ndarray:
    """URDF's ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (MuJoCo's order) of a rotation matrix, ``w >= 0``."""
    m = np.asarray(R, float)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.zeros(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q, float)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _placement(origin: ET.Element | None) -> str:
    """``pos``/``quat`` attributes of a URDF ``<origin>`` (identity parts left out)."""
    if origin is None:
        return ""
    xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
    out = f' pos="{_vec(xyz)}"' if any(xyz) else ""
    if any(rpy):
        out += f' quat="{_vec(_quat(_rpy_matrix(rpy)))}"'
    return out


def _geoms(link: ET.Element, colours: dict[str, str], indent: str) -> list[str]:
    """The link's visuals as geoms that do not collide and carry no mass."""
    out = []
    for visual in link.findall("visual"):
        shape = visual.find("geometry")[0]
        if shape.tag == "sphere":
            kind, size = "sphere", shape.get("radius")
        elif shape.tag == "cylinder":
            kind, size = "cylinder", f"{shape.get('radius')} {float(shape.get('length')) / 2!r}"
        else:  # box: MuJoCo's size is the half-extents
            kind, size = "box", _vec(0.5 * np.array([float(v) for v in shape.get("size").split()]))
        material = visual.find("material")
        rgba = colours.get(material.get("name"), "0.6 0.6 0.6 1") if material is not None else ""
        out.append(
            f'{indent}<geom type="{kind}" size="{size}"{_placement(visual.find("origin"))} '
            f'rgba="{rgba}" contype="0" conaffinity="0" mass="0" group="1"/>'
        )
    return out


def _inertial(link: ET.Element, indent: str) -> list[str]:
    inertial = link.find("inertial")
    if inertial is None:
        return []
    I = inertial.find("inertia")
    xx, yy, zz, xy, xz, yz = (float(I.get(k)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
    tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    moments, axes = np.linalg.eigh(tensor)
    if moments[0] < INERTIA_FLOOR * moments[-1]:  # a rod's axial moment: MuJoCo needs one > 0
        tensor = tensor + (INERTIA_FLOOR * moments[-1] - moments[0]) * np.outer(
            axes[:, 0], axes[:, 0]
        )
    full = [_num(tensor[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]
    origin = inertial.find("origin")
    pos = origin.get("xyz", "0 0 0") if origin is not None else "0 0 0"
    return [
        f'{indent}<inertial pos="{pos}" mass="{inertial.find("mass").get("value")}" '
        f'fullinertia="{" ".join(full)}"/>'
    ]


def plane_frame(mech: Mechanism) -> tuple[np.ndarray, np.ndarray]:
    """The point and directions of the mandible's four plane joints, in ``{M}`` (= ``{S}`` at home).

    Args:
        mech: the mechanism.

    Returns:
        ``C`` ``(3,)``: the midpoint of the condyle centres (on the plane at home), and ``(3, 3)``
        rows ``u`` (in the plane, anterior), ``w`` (in the plane, along the condyle axis ``Y``)
        and ``n`` (the plane normal).
    """
    n = np.asarray(mech.hkp.normal)
    u = np.cross([0.0, 1.0, 0.0], n)
    return np.asarray(mech.hkp.condyles).mean(axis=0), np.stack([u, np.cross(n, u), n])


def mandible_joint_values(mech: Mechanism, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The MJCF's plane joints ``hkp_u, hkp_w, hkp_n, hkp_axis`` of mandible poses.

    The pose ``p + R x`` (x in ``{M}``) is ``t + C + R_n(phi) R_Y(psi) (x - C)``: the condyle
    midpoint ``C`` moved by ``t = hkp_u u + hkp_w w`` in the plane, turned by ``phi = hkp_n``
    about the normal, then by ``psi = hkp_axis`` about the condyle axis. Both condyles are then
    on the plane for every value: the HKP constraints hold by construction.

    Args:
        mech: the mechanism.
        p: ``(N, 3)`` positions of ``O_M`` in ``{S}`` (m).
        R: ``(N, 3, 3)`` orientations of ``{M}`` (Eq. 2), on the constraints (Eq. 5).

    Returns:
        ``(N, 4)``: ``hkp_u, hkp_w`` (m), ``hkp_n, hkp_axis`` (rad).
    """
    C, (u, w, n) = plane_frame(mech)
    t = p + R @ C - C
    a = R[:, :, 1]  # the condyle axis R e_y, in the plane
    phi = np.arctan2(np.cross([0.0, 1.0, 0.0], a) @ n, a[:, 1])
    c, s = np.cos(phi), np.sin(phi)
    # R_n(phi)^T R = R_Y(psi): its first row is (cos psi, 0, sin psi)
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    Rn = np.eye(3) + s[:, None, None] * K + (1 - c)[:, None, None] * (K @ K)
    Ry = np.einsum("nji,njk->nik", Rn, R)
    psi = np.arctan2(Ry[:, 0, 2], Ry[:, 0, 0])
    return np.column_stack([t @ u, t @ w, phi, psi])


def curved_refusal(mech: Mechanism) -> str:
    """Why curved HKP surfaces have no MJCF (one line, for ``MechanismError``).

    Args:
        mech: a mechanism with ``hkp.surface = "quadric"``.

    Returns:
        The message: the file, the reason and what to use instead.
    """
    return (
        f'{mech.source}: no MJCF for curved HKP surfaces (hkp.surface = "quadric"): MuJoCo has '
        "no point-on-surface constraint and a second-order surface cannot be built exactly into "
        "the mandible's joints (as a plane is); simulate with `rapm simulate` (its plants keep "
        "the surfaces exact) or export the tree with `rapm urdf`"
    )


def mjcf_string(mech: Mechanism, name: str = "rapm", *, hkp_joints: bool = True) -> str:
    """The MJCF of ``mech`` as a closed-loop mechanism (see the module docstring).

    Args:
        mech: the mechanism.
        name: the model's name.
        hkp_joints: build the HKP planes into the mandible's joints (the closed mechanism);
            False keeps the URDF's free ``PX..RZ`` joints of the mandible and leaves the HKPs
            out (the tree with the six loops, for a caller that closes the HKPs itself, e.g. on
            curved surfaces).

    Returns:
        The MJCF text (deterministic: the same mechanism gives the same bytes). Joints: the
        mandible's ``hkp_u, hkp_w, hkp_n, hkp_axis`` (instead of the URDF's ``PX..RZ``), then
        the URDF's ``<chain>_crank``, ``<chain>_u1``, ``<chain>_u2``; equalities
        ``loop_<chain>``; actuators ``<chain>`` (the crank torques, N*m, in chain order).

    Raises:
        MechanismError: ``hkp_joints`` with curved HKP surfaces (``curved_refusal``).
    """
    if hkp_joints and mech.hkp.curved:
        raise MechanismError(curved_refusal(mech))
    robot = ET.fromstring(urdf_string(mech, name))
    colours = {m.get("name"): m.find("color").get("rgba") for m in robot.findall("material")}
    links = {link.get("name"): link for link in robot.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for joint in robot.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)

    def mergeable(link: ET.Element) -> ET.Element | None:
        """The one joint after ``link`` if ``link`` is only a frame between two joints."""
        after = children.get(link.get("name"), [])
        if link.find("inertial") is not None or link.find("visual") is not None or len(after) != 1:
            return None
        joint, origin = after[0], after[0].find("origin")
        identity = origin is None or not any(
            float(v)
            for v in (origin.get("xyz", "0 0 0") + " " + origin.get("rpy", "0 0 0")).split()
        )
        return joint if identity and joint.get("type") != "fixed" else None

    def is_frame(joint: ET.Element) -> bool:
        """A fixed joint to an empty leaf link: a named point, written as a site."""
        link = links[joint.find("child").get("link")]
        return (
            joint.get("type") == "fixed"
            and len(link) == 0  # no inertial, no visual
            and not children.get(link.get("name"))
        )

    def site(joint: ET.Element, indent: str) -> list[str]:
        name = escape(joint.find("child").get("link"))
        return [f'{indent}<site name="{name}"{_placement(joint.find("origin"))}/>']

    def body(joint: ET.Element, indent: str) -> list[str]:
        # MuJoCo refuses massless moving bodies: joints separated only by a massless frame with
        # an identity origin (a universal joint's u1, u2) go into one body, in order
        # (MuJoCo composes a body's joints in sequence, like the chain of frames).
        placement, joints = _placement(joint.find("origin")), []
        while True:
            if joint.get("type") != "fixed":
                joints.append(joint)
            link = links[joint.find("child").get("link")]
            nxt = mergeable(link) if joint.get("type") != "fixed" else None
            if nxt is None:
                break
            joint = nxt
        child = link.get("name")
        lines = [f'{indent}<body name="{escape(child)}"{placement}>']
        i2 = indent + "  "
        if child == "mandible" and hkp_joints:  # the HKP planes built into its joints
            C, (u, w, n) = plane_frame(mech)
            lines += [
                f'{i2}<joint name="hkp_u" type="slide" axis="{_vec(u)}"/>',
                f'{i2}<joint name="hkp_w" type="slide" axis="{_vec(w)}"/>',
                f'{i2}<joint name="hkp_n" type="hinge" pos="{_vec(C)}" axis="{_vec(n)}"/>',
                f'{i2}<joint name="hkp_axis" type="hinge" pos="{_vec(C)}" axis="0 1 0"/>',
            ]
            joints = []
        for j in joints:  # no limits: the URDF's are +-pi, and the loops bound the motion
            lines.append(
                f'{i2}<joint name="{escape(j.get("name"))}" type="{_JOINT_TYPES[j.get("type")]}" '
                f'axis="{j.find("axis").get("xyz")}"/>'
            )
        lines += _inertial(link, i2) + _geoms(link, colours, i2)
        for grandchild in children.get(child, []):
            lines += site(grandchild, i2) if is_frame(grandchild) else body(grandchild, i2)
        return lines + [f"{indent}</body>"]

    # the base's visuals on the world; one top-level body (Pinocchio's MJCF reader keeps only one)
    # (a fixed body without mass: Pinocchio's reader needs an <inertial> on every body)
    world = [
        *_geoms(links["base"], colours, "    "),
        '    <body name="base">',
        '      <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>',
    ]
    for joint in children["base"]:
        world += body(joint, "      ")
    world.append("    </body>")

    eq = f'solref="{EQUALITY_SOLREF}" solimp="{EQUALITY_SOLIMP}"'
    # loop i: the coupler's tip <chain>_M_coupler on the mandible's <chain>_M_ee. A connect
    # names bodies and an anchor in body1 (the tip in the coupler's frame, from the URDF); the
    # point on body2 is where the anchor is at qpos0 = home, where every loop is closed.
    fixed = {j.find("child").get("link"): j for j in robot.findall("joint")}
    equality = []
    for c in mech.chains:
        tip, on_ee = fixed[f"{c.name}_M_coupler"], fixed[f"{c.name}_M_ee"]
        assert on_ee.find("parent").get("link") == "mandible"  # the URDF's layout
        equality.append(
            f'    <connect name="loop_{c.name}" body1="{tip.find("parent").get("link")}" '
            f'body2="mandible" anchor="{tip.find("origin").get("xyz")}" {eq}/>'
        )
    motors = [
        f'    <motor name="{c.name}" joint="{c.name}_crank" gear="1" ctrllimited="false"/>'
        for c in mech.chains
    ]
    contents = (
        "two HKP planes built into the mandible's joints"
        if hkp_joints
        else "the mandible's six free joints PX..RZ (the HKPs are not in this file)"
    )
    return "\n".join(
        [
            f"<!-- Generated by rapm_pin.mjcf_export from {escape(Path(mech.source).name)}: the "
            f"URDF tree, six loops as equality constraints, {contents}, six motors; "
            "do not edit. -->",
            f'<mujoco model="{escape(name)}">',
            # no angle appears (orientations are quaternions): MuJoCo's default unit is harmless
            '  <compiler inertiafromgeom="false"/>',
            f'  <option timestep="{_num(TIMESTEP)}" gravity="{_vec(mech.gravity)}" '
            'integrator="RK4"/>',
            "  <worldbody>",
            *world,
            "  </worldbody>",
            "  <equality>",
            *equality,
            "  </equality>",
            "  <actuator>",
            *motors,
            "  </actuator>",
            "</mujoco>",
            "",
        ]
    )


def write_mjcf(mech: Mechanism, path: str | Path) -> Path:
    """Write the MJCF of ``mech`` (``mjcf_string``) atomically, once MuJoCo has compiled it.

    Args:
        mech: the mechanism.
        path: the target file.

    Returns:
        ``path`` as a ``Path``.

    Raises:
        MechanismError: MuJoCo refuses the model (nothing is written).
        OSError: the file cannot be written (nothing is left behind).
    """
    import mujoco  # the reference compiler of MJCF: only this command needs it

    text = mjcf_string(mech)
    try:
        mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        reason = " ".join(str(exc).split())
        raise MechanismError(f"{mech.source}: MuJoCo refuses its MJCF ({reason})") from None
    path = Path(path)
    atomic_write_text(path, text)
    return path
