"""Mechanism parameters: load a TOML file into immutable, validated objects.

The file format is the one of ``models/rapm_reference.toml``: a gravity vector, the HKP plane
(Eq. 1), the end effector and six RSS chains. All quantities are SI and expressed in ``{S}``
unless the field says ``{M}`` (end-effector frame) or a principal frame of the body.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import surfaces
from .arrays import frozen_array
from .errors import MechanismError

#: The two mechanisms every method solves, by their labels in reports, files and the CLI: the
#: RAPM, and its 6RSS counterpart (``counterpart=True``: the same chains without the HKPs,
#: following the RAPM's 6-D motion, Eq. 5).
RAPM = "RAPM"
COUNTERPART = "6RSS"
KINDS = (RAPM, COUNTERPART)


def kind_label(counterpart: bool) -> str:
    """The label of a mechanism kind.

    Args:
        counterpart: True for the 6RSS counterpart, False for the RAPM.

    Returns:
        ``"6RSS"`` or ``"RAPM"`` (``KINDS``).
    """
    return COUNTERPART if counterpart else RAPM


#: Relative tolerance of the geometric checks (unit axes, perpendicular crank, condyles on plane).
GEOMETRY_TOL = 1e-9
#: Chain names become CSV headers, URDF link names and meshcat paths: a letter, then letters,
#: digits, '_' or '-' (at most 64 characters).
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}")
#: The keys each table of a mechanism file may hold; anything else is a (mistyped) error.
KEYS = {
    "<root>": ("gravity", "hkp", "end_effector", "chain"),
    "hkp": (
        "p1",
        "p2",
        "x_range",
        "y_abs_range",
        "condyle_left",
        "friction",
        "friction_velocity",
        "surface",
        "quadric_left",
        "quadric_right",
    ),
    "end_effector": ("mass", "com_inertia", "incisor", "bite_point", "incisor_gap"),
    "chain": (
        "name",
        "G",
        "axis",
        "S0",
        "M",
        "crank_mass",
        "crank_inertia",
        "coupler_mass",
        "coupler_inertia",
        "crank_com",
        "coupler_com",
        "torque_limit",
        "viscous_friction",
        "coulomb_friction",
        "coulomb_velocity",
    ),
}


def models_dir() -> Path:
    """Where the packaged models are.

    Returns:
        The ``models`` directory of the installed wheel, or ``models/`` of a source checkout.
    """
    packaged = Path(__file__).resolve().parent / "models"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "models"


def reference_mechanism_path() -> Path:
    """The packaged reference mechanism file.

    Returns:
        The path of ``rapm_reference.toml`` (the chewing robot of the paper).
    """
    return models_dir() / "rapm_reference.toml"


@dataclass(frozen=True)
class HKP:
    """The two condyle planes ``Z_i = p1 X_i + p2`` (Eq. 1) and their limits."""

    p1: float
    p2: float
    x_range: tuple[float, float]
    y_abs_range: tuple[float, float]
    condyle_left: np.ndarray  # T_L in {M}; the right condyle mirrors Y
    friction: float = 0.0  # Coulomb coefficient mu between condyle and plane (issue 16)
    friction_velocity: float = 0.0  # m/s, regularisation speed v_s of the slip direction
    # issue 26: "plane" (Eq. 1) or "quadric" (quadric (2, 6): Z = c0 + c1 X + c2 Y + c3 X^2 +
    # c4 X Y + c5 Y^2, left and right, in {S}); for a quadric p1, p2 are the left surface's
    # tangent plane at the home contact (the Newton solve of the parasitic motion starts there)
    surface: str = "plane"
    quadric: np.ndarray | None = None

    @property
    def curved(self) -> bool:
        """True for second-order surfaces (``surface = "quadric"``)."""
        return self.surface == "quadric"

    @property
    def coefficients(self) -> np.ndarray:
        """``(2, 6)``: the quadric coefficients of the left and right surfaces (a plane too)."""
        if self.curved:
            return frozen_array(np.asarray(self.quadric, float))
        c = surfaces.plane_coefficients(self.p1, self.p2)
        return frozen_array(np.stack([c, c]))

    def normals_at(self, condyles: ArrayLike) -> np.ndarray:
        """Unit surface normals at the condyle centres.

        Args:
            condyles: ``(..., 2, 3)`` condyle centres in ``{S}`` (left, right).

        Returns:
            ``(..., 2, 3)`` unit normals (HKP forces positive along them).
        """
        P = np.asarray(condyles, float)
        if not self.curved:
            return np.broadcast_to(self.normal, P.shape).copy()
        c = self.coefficients
        return np.stack(
            [surfaces.unit_normal(c[s], P[..., s, 0], P[..., s, 1]) for s in range(2)], axis=-2
        )

    @property
    def condyle_right(self) -> np.ndarray:
        """``(3,)``: right condyle centre ``T_R`` in ``{M}`` (the left one with Y mirrored)."""
        return frozen_array(self.condyle_left * np.array([1.0, -1.0, 1.0]))

    @property
    def condyles(self) -> np.ndarray:
        """``(2, 3)``: left and right condyle centres in ``{M}``."""
        return frozen_array(np.stack([self.condyle_left, self.condyle_right]))

    @property
    def normal(self) -> np.ndarray:
        """Unit plane normal ``n = (-p1, 0, 1)/sqrt(1 + p1^2)``.

        HKP forces are positive along it.

        Raises:
            MechanismError: the surfaces are curved (the normal depends on the contact point:
                ``normals_at``).
        """
        if self.curved:
            raise MechanismError(
                'hkp.surface = "quadric": the normal depends on the contact point '
                "(HKP.normals_at); this path supports planes only"
            )
        return frozen_array(np.array([-self.p1, 0.0, 1.0]) / math.sqrt(1.0 + self.p1**2))


@dataclass(frozen=True)
class EndEffector:
    """The end effector (mandible): mass (kg), central inertia, incisor and bite point in {M}."""

    mass: float
    com_inertia: np.ndarray  # (3, 3) about the mass centre, in {M}
    incisor: np.ndarray  # in {M}
    bite_point: np.ndarray  # in {M}
    #: m: how far the incisor may rise above its height at home (the closed pose, against the
    #: upper teeth) in an excitation (``rapm excite``); 0 by default
    incisor_gap: float = 0.0


@dataclass(frozen=True)
class Chain:
    """One RSS chain: crank ``G -> S`` about ``axis`` and coupler ``S -> M`` (spherical ends)."""

    name: str
    G: np.ndarray
    axis: np.ndarray  # Z_Ci in {S}
    S0: np.ndarray  # crank tip at home, in {S}
    M: np.ndarray  # coupler attachment on the end effector, in {M}
    crank_mass: float
    crank_inertia: np.ndarray  # about the crank's mass centre in {C_i}: (3,) principal or (3, 3)
    coupler_mass: float
    coupler_inertia: np.ndarray  # principal about the coupler's mass centre, in {N_i}
    torque_limit: float | None = None
    viscous_friction: float = 0.0  # N*m*s/rad, b_i of the motor friction (issue 16)
    coulomb_friction: float = 0.0  # N*m, c_i
    coulomb_velocity: float = 0.0  # rad/s, regularisation speed w_i of tanh(theta_d / w_i)
    crank_com: np.ndarray | None = None  # crank mass centre in {C_i} (m); None: at G (balanced)
    coupler_com: float | None = None  # mass centre's distance from S along S->M; None: L / 2

    @property
    def crank_com_C(self) -> np.ndarray:
        """``(3,)``: the crank's mass centre in ``{C_i}`` (m), zero for a balanced crank."""
        return np.zeros(3) if self.crank_com is None else np.asarray(self.crank_com, float)

    @property
    def crank_com_inertia(self) -> np.ndarray:
        """``(3, 3)``: the crank's inertia tensor about its mass centre, in ``{C_i}``."""
        a = np.asarray(self.crank_inertia, float)
        return np.diag(a) if a.ndim == 1 else a

    @property
    def crank_inertia_G(self) -> np.ndarray:
        """``(3, 3)``: the crank's inertia about ``G_i`` in ``{C_i}`` (parallel-axis theorem)."""
        c = self.crank_com_C
        shift = np.dot(c, c) * np.eye(3) - np.outer(c, c)
        return self.crank_com_inertia + self.crank_mass * shift

    @property
    def crank_axial_inertia(self) -> float:
        """The crank's moment about its shaft ``Z_Ci`` (through ``G_i``)."""
        return float(self.crank_inertia_G[2, 2])

    @property
    def coupler_com_distance(self) -> float:
        """Distance ``d`` of the coupler's mass centre from ``S_i`` along ``S_iM_i`` (m)."""
        return 0.5 * self.coupler_length if self.coupler_com is None else float(self.coupler_com)

    @property
    def crank_radius(self) -> float:
        """Crank length ``|S0 - G|`` (m)."""
        return float(np.linalg.norm(self.S0 - self.G))

    @property
    def coupler_length(self) -> float:
        """Coupler length ``|M - S0|`` (m), constant over the motion."""
        # {M} = {S} at home, so M in {M} is also M at home in {S}.
        return float(np.linalg.norm(self.M - self.S0))

    @property
    def R_C0(self) -> np.ndarray:
        """Orientation of ``{C_i}`` at home: columns ``X_Ci`` (G->S0), ``Y_Ci``, ``Z_Ci``."""
        x = (self.S0 - self.G) / self.crank_radius
        z = self.axis
        return frozen_array(np.column_stack([x, np.cross(z, x), z]))

    @property
    def R_N0(self) -> np.ndarray:
        """Orientation of ``{N_i}`` at home: X from S to M, Y parallel to ``X_N x X_S``."""
        x = (self.M - self.S0) / self.coupler_length
        y = np.cross(x, [1.0, 0.0, 0.0])
        y = y / np.linalg.norm(y)
        return frozen_array(np.column_stack([x, y, np.cross(x, y)]))


@dataclass(frozen=True)
class Mechanism:
    """A validated RAPM: gravity, HKP planes, end effector and the RSS chains."""

    gravity: np.ndarray
    hkp: HKP
    end_effector: EndEffector
    chains: tuple[Chain, ...]
    source: str = "<memory>"
    sha256: str = ""

    # ---- convenience arrays over chains (shape (6, ...)) -------------------------------
    @cached_property
    def chain_names(self) -> tuple[str, ...]:
        """Chain names in file order."""
        return tuple(c.name for c in self.chains)

    @cached_property
    def n_chains(self) -> int:
        """Number of RSS chains (6)."""
        return len(self.chains)

    @cached_property
    def G(self) -> np.ndarray:
        """``(6, 3)``: crank pivots ``G_i`` in ``{S}`` (m)."""
        return frozen_array(np.stack([c.G for c in self.chains]))

    @cached_property
    def Z_C(self) -> np.ndarray:
        """``(6, 3)``: unit actuator axes ``Z_Ci`` in ``{S}``."""
        return frozen_array(np.stack([c.axis for c in self.chains]))

    @cached_property
    def R_C0(self) -> np.ndarray:
        """``(6, 3, 3)``: ``{C_i}`` at home."""
        return frozen_array(np.stack([c.R_C0 for c in self.chains]))

    @cached_property
    def R_N0(self) -> np.ndarray:
        """``(6, 3, 3)``: ``{N_i}`` at home."""
        return frozen_array(np.stack([c.R_N0 for c in self.chains]))

    @cached_property
    def M_local(self) -> np.ndarray:
        """``(6, 3)``: coupler attachments ``M_i`` in ``{M}``."""
        return frozen_array(np.stack([c.M for c in self.chains]))

    @cached_property
    def crank_radius(self) -> np.ndarray:
        """``(6,)``: crank lengths ``|S0_i - G_i|`` (m)."""
        return frozen_array([c.crank_radius for c in self.chains])

    @cached_property
    def coupler_length(self) -> np.ndarray:
        """``(6,)``: coupler lengths ``|M_i - S0_i|`` (m)."""
        return frozen_array([c.coupler_length for c in self.chains])

    @cached_property
    def crank_com_C(self) -> np.ndarray:
        """``(6, 3)``: crank mass centres in their frames ``{C_i}`` (m)."""
        return frozen_array(np.stack([c.crank_com_C for c in self.chains]))

    @cached_property
    def coupler_com_distance(self) -> np.ndarray:
        """``(6,)``: distances of the coupler mass centres from ``S_i`` along ``S_iM_i`` (m)."""
        return frozen_array([c.coupler_com_distance for c in self.chains])

    @cached_property
    def general_bodies(self) -> bool:
        """Whether some crank is unbalanced or some coupler's mass centre is off its midpoint."""
        return any(c.crank_com is not None or c.coupler_com is not None for c in self.chains)

    @cached_property
    def crank_mass(self) -> np.ndarray:
        """``(6,)``: crank masses (kg)."""
        return frozen_array([c.crank_mass for c in self.chains])

    @cached_property
    def coupler_mass(self) -> np.ndarray:
        """``(6,)``: coupler masses (kg)."""
        return frozen_array([c.coupler_mass for c in self.chains])

    @cached_property
    def coupler_transverse_inertia(self) -> np.ndarray:
        """``(6,)``: the coupler's moment about any axis through E_i perpendicular to the rod."""
        return frozen_array([c.coupler_inertia[1] for c in self.chains])

    @cached_property
    def viscous_friction(self) -> np.ndarray:
        """``(6,)``: motor viscous coefficients ``b_i`` (N*m*s/rad)."""
        return frozen_array([c.viscous_friction for c in self.chains])

    @cached_property
    def coulomb_friction(self) -> np.ndarray:
        """``(6,)``: motor Coulomb torques ``c_i`` (N*m)."""
        return frozen_array([c.coulomb_friction for c in self.chains])

    @cached_property
    def coulomb_velocity(self) -> np.ndarray:
        """``(6,)``: regularisation speeds ``w_i`` (rad/s; 0 where ``c_i = 0``)."""
        return frozen_array([c.coulomb_velocity for c in self.chains])

    @cached_property
    def has_motor_friction(self) -> bool:
        """True when any motor has viscous or Coulomb friction."""
        return bool(np.any(self.viscous_friction != 0.0) or np.any(self.coulomb_friction != 0.0))

    @cached_property
    def has_friction(self) -> bool:
        """True when the HKPs (``mu > 0``) or any motor have friction (issue 16)."""
        return self.hkp.friction != 0.0 or self.has_motor_friction

    @cached_property
    def torque_limits(self) -> np.ndarray | None:
        """``(6,)``: motor torque limits (N*m), or None unless every chain has one."""
        lims = [c.torque_limit for c in self.chains]
        return None if any(v is None for v in lims) else frozen_array(lims)

    def with_friction(
        self,
        *,
        friction: float | None = None,
        friction_velocity: float | None = None,
        viscous_friction: ArrayLike | None = None,
        coulomb_friction: ArrayLike | None = None,
        coulomb_velocity: ArrayLike | None = None,
    ) -> Mechanism:
        """A copy with other friction parameters (issue 16), validated as the file keys are.

        Args:
            friction: HKP Coulomb coefficient ``mu`` (None: keep).
            friction_velocity: HKP regularisation speed ``v_s`` (m/s).
            viscous_friction: motor ``b_i`` (N*m*s/rad): a number for every chain or ``(6,)``.
            coulomb_friction: motor ``c_i`` (N*m), likewise.
            coulomb_velocity: motor ``w_i`` (rad/s), likewise.

        Returns:
            The new ``Mechanism`` (its ``sha256`` is empty: it is no longer the file's content).

        Raises:
            MechanismError: a negative coefficient or a non-positive speed where it is needed,
                a value that is not a number or one number per chain (the argument named).
        """
        rd = _Reader(f"{self.source} (with_friction)")

        h = self.hkp
        t = {"friction": h.friction if friction is None else friction}
        if friction_velocity is not None or h.friction_velocity > 0.0:
            t["friction_velocity"] = (
                h.friction_velocity if friction_velocity is None else friction_velocity
            )
        mu, v_s = _friction_pair(rd, t, "friction", "friction_velocity", "hkp")
        hkp = replace(h, friction=mu, friction_velocity=v_s)

        n = len(self.chains)

        def per_chain(v, i, old, key):
            if v is None:
                return old
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.shape not in ((), (n,)):
                raise rd.fail(key, f"must be a number or {n} numbers (one per chain), got {v!r}")
            return float(np.broadcast_to(a, (n,))[i])

        chains = []
        for i, c in enumerate(self.chains):
            t = {
                "viscous_friction": per_chain(
                    viscous_friction, i, c.viscous_friction, "viscous_friction"
                ),
                "coulomb_friction": per_chain(
                    coulomb_friction, i, c.coulomb_friction, "coulomb_friction"
                ),
            }
            w = per_chain(coulomb_velocity, i, c.coulomb_velocity, "coulomb_velocity")
            if w != 0.0 or coulomb_velocity is not None:
                t["coulomb_velocity"] = w
            b = _optional_nonnegative(rd, t, "viscous_friction", f"chain[{i}]")
            cc, ww = _friction_pair(rd, t, "coulomb_friction", "coulomb_velocity", f"chain[{i}]")
            chains.append(replace(c, viscous_friction=b, coulomb_friction=cc, coulomb_velocity=ww))
        # no longer the file's content: drop its hash
        return replace(self, hkp=hkp, chains=tuple(chains), sha256="")


# ---------------------------------------------------------------------------------------
# Loading and validation
# ---------------------------------------------------------------------------------------
def _first_non_number(v: Any) -> Any:
    """The first leaf of a (nested) list that is not an int or a float (a bool is not), or None."""
    if isinstance(v, (list, tuple)):
        for item in v:
            bad = _first_non_number(item)
            if bad is not None:
                return bad
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return v
    return None


class _Reader:
    """Reads typed fields and raises ``MechanismError`` naming the file and the field."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, reason: str) -> MechanismError:
        return MechanismError(f"{self.source}: {field}: {reason}")

    def known_keys(self, table: Any, kind: str, field: str) -> None:
        """Refuse keys outside ``KEYS[kind]``, with the closest accepted key as a hint."""
        if not isinstance(table, dict):
            return
        for key in table:
            if key not in KEYS[kind]:
                close = difflib.get_close_matches(key, KEYS[kind], n=1, cutoff=0.6)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                where = key if field == "<root>" else f"{field}.{key}"
                raise self.fail(where, f"unknown key{hint}; accepted: {', '.join(KEYS[kind])}")

    def get(self, table: dict, key: str, field: str) -> Any:
        if not isinstance(table, dict):
            raise self.fail(field.rsplit(".", 1)[0], "must be a table")
        if key not in table:
            raise self.fail(field, "missing required field")
        return table[key]

    def number(self, table: dict, key: str, field: str, positive: bool = False) -> float:
        v = self.get(table, key, field)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(field, f"must be a number, got {type(v).__name__}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(field, f"must be finite, got {v}")
        if positive and not v > 0.0:
            raise self.fail(field, f"must be positive, got {v}")
        return v

    def array(self, table: dict, key: str, field: str, shape: tuple[int, ...]) -> np.ndarray:
        v = self.get(table, key, field)
        bad = _first_non_number(v)
        if bad is not None:  # numpy would read "0.029" as a number: a string is refused here too
            raise self.fail(
                field,
                f"must be an array of numbers of shape {shape}, got {type(bad).__name__} {bad!r}",
            )
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(field, f"must be an array of numbers of shape {shape}") from None
        if a.shape != shape:
            raise self.fail(field, f"must have shape {shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise self.fail(field, "must contain only finite numbers")
        return frozen_array(a)

    def inertia_principal(self, a: np.ndarray, field: str) -> None:
        if np.any(a < 0.0):
            raise self.fail(
                field, f"principal moments must be >= 0 (positive semi-definite), got {a.tolist()}"
            )
        self.triangle(a, field)

    def inertia_tensor(self, a: np.ndarray, field: str) -> None:
        """A 3x3 inertia tensor: symmetric, positive semi-definite, triangle inequality."""
        scale = max(float(np.max(np.abs(a))), 1e-300)
        if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * scale):
            raise self.fail(field, "must be symmetric")
        eig = np.linalg.eigvalsh(a)
        if eig[0] < -1e-12 * max(float(np.max(np.abs(eig))), 1e-300):
            raise self.fail(field, f"not positive semi-definite (eigenvalues {eig.tolist()})")
        self.triangle(eig, field)

    def triangle(self, m: np.ndarray, field: str) -> None:
        tol = 1e-12 * max(float(np.max(m)), 1e-300)
        for k in range(3):
            if m[k] > m[(k + 1) % 3] + m[(k + 2) % 3] + tol:
                raise self.fail(
                    field,
                    f"principal moments {m.tolist()} violate the triangle inequality "
                    f"(I{k + 1} > sum of the others)",
                )


def load_mechanism(path: str | Path | None = None) -> Mechanism:
    """Load and validate a mechanism TOML file (the format of ``models/rapm_reference.toml``).

    Args:
        path: the file; None for the packaged reference (``reference_mechanism_path``).

    Returns:
        The validated, immutable ``Mechanism`` (SI units, ``{S}`` unless a field says otherwise).

    Raises:
        MechanismError: the file cannot be read, is not TOML, or has a missing, unknown,
            mistyped or implausible field (the message names the file, the field and the reason).
    """
    path = Path(path) if path is not None else reference_mechanism_path()
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MechanismError(f"{source}: cannot read file ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8-sig"))  # a BOM is an encoding mark, not TOML
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MechanismError(f"{source}: not valid TOML ({exc})") from None
    return mechanism_from_dict(data, source=source, sha256=hashlib.sha256(raw).hexdigest())


def mechanism_from_dict(data: dict, source: str = "<memory>", sha256: str = "") -> Mechanism:
    """Build a validated ``Mechanism`` from the parsed TOML tables.

    Args:
        data: the tables of a mechanism file (``tomllib.loads``).
        source: the name the error messages start with (the file).
        sha256: hash of the file's bytes, kept in ``Mechanism.sha256`` for the manifests.

    Returns:
        The validated, immutable ``Mechanism``.

    Raises:
        MechanismError: a missing, unknown, mistyped or implausible field (names the field and
            the reason).
    """
    rd = _Reader(source)
    if not isinstance(data, dict):
        raise rd.fail("<root>", "must be a table")
    rd.known_keys(data, "<root>", "<root>")
    rd.known_keys(data.get("hkp"), "hkp", "hkp")
    rd.known_keys(data.get("end_effector"), "end_effector", "end_effector")
    gravity = rd.array(data, "gravity", "gravity", (3,))

    hkp_t = rd.get(data, "hkp", "hkp")
    surface = hkp_t.get("surface", "plane") if isinstance(hkp_t, dict) else "plane"
    if surface not in surfaces.SURFACES:
        raise rd.fail(
            "hkp.surface", f"must be one of {', '.join(surfaces.SURFACES)}, got {surface!r}"
        )
    quadric = None
    if surface == "quadric":
        for key in ("p1", "p2"):
            if key in hkp_t:
                raise rd.fail(
                    f"hkp.{key}",
                    'describes a plane; with surface = "quadric" give quadric_left/quadric_right',
                )
        quadric = frozen_array(
            np.stack(
                [
                    rd.array(hkp_t, "quadric_left", "hkp.quadric_left", (6,)),
                    rd.array(hkp_t, "quadric_right", "hkp.quadric_right", (6,)),
                ]
            )
        )
        c_home = rd.array(hkp_t, "condyle_left", "hkp.condyle_left", (3,))
        p1, p2 = surfaces.tangent_plane(quadric[0], c_home[0], c_home[1])
    else:
        for key in ("quadric_left", "quadric_right"):
            if key in hkp_t:
                raise rd.fail(f"hkp.{key}", 'needs surface = "quadric"')
        p1 = rd.number(hkp_t, "p1", "hkp.p1")
        p2 = rd.number(hkp_t, "p2", "hkp.p2")
    x_range = rd.array(hkp_t, "x_range", "hkp.x_range", (2,))
    y_range = rd.array(hkp_t, "y_abs_range", "hkp.y_abs_range", (2,))
    if not x_range[0] < x_range[1]:
        raise rd.fail("hkp.x_range", f"must be increasing, got {x_range.tolist()}")
    if not 0.0 < y_range[0] < y_range[1]:
        raise rd.fail("hkp.y_abs_range", f"must be increasing and positive, got {y_range.tolist()}")
    condyle = rd.array(hkp_t, "condyle_left", "hkp.condyle_left", (3,))
    # At home {M} = {S}: the condyle must lie on the plane and inside its limits.
    scale = max(1.0, float(np.max(np.abs(condyle))))
    off = condyle[2] - (p1 * condyle[0] + p2)
    if quadric is not None:
        reason = surfaces.validate(
            quadric,
            np.stack([condyle, condyle * np.array([1.0, -1.0, 1.0])]),
            (float(x_range[0]), float(x_range[1])),
            (float(y_range[0]), float(y_range[1])),
            GEOMETRY_TOL * scale,
        )
        if reason is not None:
            raise rd.fail("hkp.quadric_left/quadric_right", reason)
    elif abs(off) > GEOMETRY_TOL * scale:
        raise rd.fail(
            "hkp.condyle_left", f"not on the plane Z = p1*X + p2 at home (off by {off:.3e} m)"
        )
    if not x_range[0] <= condyle[0] <= x_range[1]:
        raise rd.fail(
            "hkp.condyle_left", f"X = {condyle[0]} outside hkp.x_range {x_range.tolist()}"
        )
    if not y_range[0] <= condyle[1] <= y_range[1]:
        raise rd.fail(
            "hkp.condyle_left", f"Y = {condyle[1]} outside hkp.y_abs_range {y_range.tolist()}"
        )
    mu, v_s = _friction_pair(rd, hkp_t, "friction", "friction_velocity", "hkp")
    hkp = HKP(
        p1,
        p2,
        (float(x_range[0]), float(x_range[1])),
        (float(y_range[0]), float(y_range[1])),
        condyle,
        mu,
        v_s,
        surface,
        quadric,
    )

    ee_t = rd.get(data, "end_effector", "end_effector")
    ee_mass = rd.number(ee_t, "mass", "end_effector.mass", positive=True)
    inertia = rd.array(ee_t, "com_inertia", "end_effector.com_inertia", (3, 3))
    rd.inertia_tensor(inertia, "end_effector.com_inertia")
    ee = EndEffector(
        ee_mass,
        inertia,
        rd.array(ee_t, "incisor", "end_effector.incisor", (3,)),
        rd.array(ee_t, "bite_point", "end_effector.bite_point", (3,)),
        _optional_length(rd, ee_t, "incisor_gap", "end_effector"),
    )

    chains_t = rd.get(data, "chain", "chain")
    if not isinstance(chains_t, list) or len(chains_t) != 6:
        n = len(chains_t) if isinstance(chains_t, list) else "no"
        raise rd.fail("chain", f"need exactly 6 [[chain]] tables, got {n}")
    chains = tuple(_read_chain(rd, c, i) for i, c in enumerate(chains_t))
    names = [c.name for c in chains]
    if len(set(names)) != len(names):
        raise rd.fail("chain", f"chain names must be unique, got {names}")
    return Mechanism(gravity, hkp, ee, chains, source=source, sha256=sha256)


def _read_chain(rd: _Reader, t: dict, i: int) -> Chain:
    f = f"chain[{i}]"
    if not isinstance(t, dict):
        raise rd.fail(f, "must be a table")
    rd.known_keys(t, "chain", f)
    name = rd.get(t, "name", f"{f}.name")
    if not isinstance(name, str) or not name.strip():
        raise rd.fail(f"{f}.name", "must be a non-empty string")
    if not NAME_PATTERN.fullmatch(name):
        raise rd.fail(
            f"{f}.name",
            f"{name!r} is not a safe name (a letter, then letters, digits, '_' or '-'; "
            "at most 64): it becomes CSV headers and URDF link names",
        )
    if name == "t":  # torques.csv would have two 't' columns
        raise rd.fail(f"{f}.name", "'t' is the time column of every CSV rapm writes: rename it")
    G = rd.array(t, "G", f"{f}.G", (3,))
    axis = rd.array(t, "axis", f"{f}.axis", (3,))
    if abs(np.linalg.norm(axis) - 1.0) > GEOMETRY_TOL:
        raise rd.fail(f"{f}.axis", f"must be a unit vector, |axis| = {np.linalg.norm(axis):.12g}")
    S0 = rd.array(t, "S0", f"{f}.S0", (3,))
    r = S0 - G
    radius = np.linalg.norm(r)
    if radius <= 0.0:
        raise rd.fail(f"{f}.S0", "coincides with G (zero crank length)")
    if abs(np.dot(r, axis)) > GEOMETRY_TOL * radius:
        raise rd.fail(
            f"{f}.S0",
            "S0 - G must be perpendicular to the axis "
            f"(cos angle = {np.dot(r, axis) / radius:.3e})",
        )
    M = rd.array(t, "M", f"{f}.M", (3,))
    if np.linalg.norm(M - S0) <= 0.0:
        raise rd.fail(f"{f}.M", "coincides with S0 (zero coupler length)")
    crank_inertia = _crank_inertia(rd, t, f)
    coupler_inertia = rd.array(t, "coupler_inertia", f"{f}.coupler_inertia", (3,))
    rd.inertia_principal(coupler_inertia, f"{f}.coupler_inertia")
    # Eq. (14) drops the coupler's spin; that is exact only for a rod with no axial moment and
    # equal transverse moments, which every method here (and the URDF tree) relies on.
    Ix, Iy, Iz = coupler_inertia
    if Ix != 0.0 or abs(Iy - Iz) > 1e-12 * max(Iy, Iz, 1e-300):
        raise rd.fail(
            f"{f}.coupler_inertia",
            "must be [0, I, I] (axisymmetric rod without axial moment, Eq. 14), "
            f"got {coupler_inertia.tolist()}",
        )
    crank_com = None
    if "crank_com" in t:
        crank_com = rd.array(t, "crank_com", f"{f}.crank_com", (3,))
    coupler_com = None
    if "coupler_com" in t:
        L = float(np.linalg.norm(M - S0))
        coupler_com = rd.number(t, "coupler_com", f"{f}.coupler_com")
        if not 0.0 <= coupler_com <= L:
            raise rd.fail(
                f"{f}.coupler_com",
                f"the mass centre's distance from S0 must lie on the rod, in [0, {L:.12g}] m, "
                f"got {coupler_com}",
            )
    viscous = _optional_nonnegative(rd, t, "viscous_friction", f)
    coulomb, coulomb_velocity = _friction_pair(rd, t, "coulomb_friction", "coulomb_velocity", f)
    torque_limit = None
    if "torque_limit" in t:
        torque_limit = rd.number(t, "torque_limit", f"{f}.torque_limit", positive=True)
    return Chain(
        name=name,
        G=G,
        axis=axis,
        S0=S0,
        M=M,
        crank_mass=rd.number(t, "crank_mass", f"{f}.crank_mass", positive=True),
        crank_inertia=crank_inertia,
        coupler_mass=rd.number(t, "coupler_mass", f"{f}.coupler_mass", positive=True),
        coupler_inertia=coupler_inertia,
        torque_limit=torque_limit,
        viscous_friction=viscous,
        coulomb_friction=coulomb,
        coulomb_velocity=coulomb_velocity,
        crank_com=crank_com,
        coupler_com=coupler_com,
    )


def _crank_inertia(rd: _Reader, t: dict, f: str) -> np.ndarray:
    """``crank_inertia``: 3 principal moments, or a symmetric 3x3 tensor (about the mass centre)."""
    field = f"{f}.crank_inertia"
    v = rd.get(t, "crank_inertia", field)
    if isinstance(v, list) and v and all(isinstance(row, list) for row in v):
        a = rd.array(t, "crank_inertia", field, (3, 3))
        rd.inertia_tensor(a, field)
        return a
    a = rd.array(t, "crank_inertia", field, (3,))
    rd.inertia_principal(a, field)
    return a


#: Largest plausible incisor gap (m): beyond, the file holds millimetres.
MAX_INCISOR_GAP = 0.05


def _optional_length(rd: _Reader, t: dict, key: str, table: str) -> float:
    """An optional small length (default 0): a finite number of metres in ``[0, 0.05]``."""
    if key not in t:
        return 0.0
    v = rd.number(t, key, f"{table}.{key}")
    if not 0.0 <= v <= MAX_INCISOR_GAP:
        raise rd.fail(
            f"{table}.{key}",
            f"must be between 0 and {MAX_INCISOR_GAP:g} m (metres, not millimetres), got {v}",
        )
    return v


def _optional_nonnegative(rd: _Reader, t: dict, key: str, table: str) -> float:
    """An optional friction coefficient (default 0): a finite number ``>= 0``."""
    if key not in t:
        return 0.0
    v = rd.number(t, key, f"{table}.{key}")
    if v < 0.0:
        raise rd.fail(f"{table}.{key}", f"must be >= 0 (0: no friction), got {v}")
    return v


def _friction_pair(
    rd: _Reader, t: dict, key: str, speed_key: str, table: str
) -> tuple[float, float]:
    """A Coulomb coefficient and its regularisation speed (issue 16).

    The coefficient defaults to 0 (frictionless); where it is non-zero the speed is required and
    must be positive (it divides the velocity in the regularised sign).
    """
    coef = _optional_nonnegative(rd, t, key, table)
    if speed_key not in t:
        if coef != 0.0:
            raise rd.fail(
                f"{table}.{speed_key}", f"missing required field (needed with {key} = {coef:g})"
            )
        return coef, 0.0
    speed = rd.number(t, speed_key, f"{table}.{speed_key}")
    if not speed > 0.0:
        raise rd.fail(f"{table}.{speed_key}", f"must be positive, got {speed}")
    return coef, speed
