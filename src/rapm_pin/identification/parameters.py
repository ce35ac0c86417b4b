"""The dynamic parameter vector ``pi`` of the RAPM, its names and its nominal values.

Per body, the parameters are Pinocchio's (``pin.Inertia.toDynamicParameters``):
``m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`` with the first moment ``m c`` and the
inertia ``I`` about the origin of the body frame, in that frame. The body frames are those of
the URDF tree (``rapm_pin.urdf``):

- crank ``i``: ``{C_i}`` at ``G_i`` (``Z`` along the shaft, ``X`` from ``G_i`` to ``S_i``): all ten;
- coupler ``i``: at ``S_i`` with ``X`` along ``S_i M_i``. Its spin is not modelled (Eq. 14), so
  the model holds only bodies whose mass lies on the axis: ``m``, ``mc_x`` and the transverse
  moment ``I_t = I_yy = I_zz`` about ``S_i`` (``I_xx``, ``I_xy``, ``I_xz``, ``I_yz``, ``mc_y``,
  ``mc_z`` are fixed at zero; a non-zero one would need the spin, and a body with
  ``I_xx = 0`` has them all zero);
- mandible: ``{M}`` at ``O_M``: all ten.

Then the motor friction ``tau_f,i = b_i theta_d,i + c_i tanh(theta_d,i / w_i)`` (viscous and
regularised Coulomb, for given regularisation speeds ``w_i``): ``b_i`` and ``c_i`` per motor.
Order: chain by chain (file order) crank then coupler, the mandible, the six ``b``, the six ``c``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import friction, sanity
from ..errors import MechanismError
from ..mechanism import Mechanism, mechanism_from_dict
from .mechanism_toml import mechanism_table

#: Pinocchio's order of a body's ten dynamic parameters.
BODY_PARAMETERS = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
#: The coupler's parameters; ``I_t`` stands for ``I_yy = I_zz`` of Pinocchio's vector.
COUPLER_PARAMETERS = ("m", "mc_x", "I_t")
#: Default regularisation speed (rad/s) of the Coulomb friction ``c tanh(theta_d / w)``.
DEFAULT_FRICTION_SPEED = 0.05


@dataclass(frozen=True)
class ParameterLayout:
    """Names and positions of the entries of ``pi`` for one mechanism.

    Attributes:
        names: ``(P,)`` parameter names, e.g. ``masseter_L.crank.I_zz``, ``mandible.mc_x``,
            ``masseter_L.b``.
        crank: ``(6, 10)`` indices of each crank's ten parameters (Pinocchio's order).
        coupler: ``(6, 3)`` indices of each coupler's ``m, mc_x, I_t``.
        mandible: ``(10,)`` indices of the mandible's parameters.
        viscous: ``(6,)`` indices of ``b_i``; coulomb: ``(6,)`` indices of ``c_i``.
        scale: ``(P,)`` typical magnitude of each parameter (body mass times a power of the
            body's length; the friction scales are those of the torques the motors see), for
            the conditioning of the base-parameter QR and relative errors.
    """

    names: tuple[str, ...]
    crank: np.ndarray
    coupler: np.ndarray
    mandible: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    scale: np.ndarray

    @property
    def size(self) -> int:
        """Number of parameters ``P``."""
        return len(self.names)

    @property
    def inertial(self) -> np.ndarray:
        """Indices of the inertial (body) parameters."""
        return np.arange(self.viscous[0])

    def index(self, name: str) -> int:
        """Position of a parameter in ``pi``.

        Args:
            name: its name (e.g. ``"masseter_L.crank.I_zz"``).

        Returns:
            The index.

        Raises:
            KeyError: no parameter has that name.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no parameter named {name!r}") from None


def parameter_layout(mech: Mechanism) -> ParameterLayout:
    """The layout of ``pi`` for ``mech`` (names, index arrays, scales).

    Args:
        mech: the mechanism (its chain names and body sizes).

    Returns:
        The ``ParameterLayout``; ``P = 6 * (10 + 3) + 10 + 12 = 100`` for six chains.
    """
    names: list[str] = []
    scale: list[float] = []
    crank, coupler = [], []

    def body(prefix: str, keys, mass: float, length: float) -> list[int]:
        powers = {"m": 0, "mc": 1, "I_": 2}
        start = len(names)
        for k in keys:
            names.append(f"{prefix}.{k}")
            p = next(v for key, v in powers.items() if k.startswith(key))
            scale.append(mass * length**p)
        return list(range(start, len(names)))

    for c in mech.chains:
        crank.append(body(f"{c.name}.crank", BODY_PARAMETERS, c.crank_mass, c.crank_radius))
        coupler.append(
            body(f"{c.name}.coupler", COUPLER_PARAMETERS, c.coupler_mass, c.coupler_length)
        )
    ee = mech.end_effector
    size = float(np.sqrt(np.trace(ee.com_inertia) / (2.0 * ee.mass)))  # radius of gyration
    mandible = body("mandible", BODY_PARAMETERS, ee.mass, size)
    # friction scales: the torque of the static load on the crank (rapm_pin.sanity's scale), per
    # unit rate for b; 1 rad/s is a typical crank rate of a chew
    tau_scale = float(sanity.static_scales(mech)[0][0])
    viscous = list(range(len(names), len(names) + mech.n_chains))
    names += [f"{c.name}.b" for c in mech.chains]
    coulomb = list(range(len(names), len(names) + mech.n_chains))
    names += [f"{c.name}.c" for c in mech.chains]
    scale += [tau_scale] * (2 * mech.n_chains)
    arr = lambda a: np.asarray(a, dtype=int)  # noqa: E731
    return ParameterLayout(
        tuple(names),
        arr(crank),
        arr(coupler),
        arr(mandible),
        arr(viscous),
        arr(coulomb),
        np.asarray(scale, dtype=float),
    )


def inertia_vector(I: np.ndarray) -> np.ndarray:
    """The six independent entries of an inertia tensor.

    Args:
        I: symmetric ``(3, 3)`` (kg*m^2).

    Returns:
        ``[I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (Pinocchio's order).
    """
    return np.array([I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def mechanism_parameters(
    mech: Mechanism, viscous: ArrayLike | None = None, coulomb: ArrayLike | None = None
) -> np.ndarray:
    """``pi`` of a mechanism (its nominal values) with the given motor friction.

    A crank with mass centre ``c`` in ``{C_i}`` (0 when balanced) and inertia ``I_c`` about it
    has ``m c`` and ``I_c + m (|c|^2 E - c c^T)`` about ``G_i``; a coupler with mass centre at
    ``d`` from ``S_i`` (``L / 2`` for a uniform rod) and transverse moment ``I`` about it has
    ``mc_x = m d`` and ``I_t = I + m d^2``.

    Args:
        mech: the mechanism.
        viscous: ``(6,)`` or scalar ``b_i`` (N*m*s/rad); default 0.
        coulomb: ``(6,)`` or scalar ``c_i`` (N*m); default 0.

    Returns:
        ``pi (P,)`` in the order of ``parameter_layout(mech)``.
    """
    lay = parameter_layout(mech)
    pi = np.zeros(lay.size)
    for k, c in enumerate(mech.chains):
        pi[lay.crank[k, 0]] = c.crank_mass
        pi[lay.crank[k, 1:4]] = c.crank_mass * c.crank_com_C
        pi[lay.crank[k, 4:]] = inertia_vector(c.crank_inertia_G)
        d = c.coupler_com_distance
        pi[lay.coupler[k]] = [
            c.coupler_mass,
            c.coupler_mass * d,
            c.coupler_inertia[1] + c.coupler_mass * d**2,
        ]
    ee = mech.end_effector
    pi[lay.mandible[0]] = ee.mass
    pi[lay.mandible[4:]] = inertia_vector(np.asarray(ee.com_inertia))
    n = mech.n_chains
    pi[lay.viscous] = np.broadcast_to(0.0 if viscous is None else np.asarray(viscous, float), (n,))
    pi[lay.coulomb] = np.broadcast_to(0.0 if coulomb is None else np.asarray(coulomb, float), (n,))
    return pi


def mechanism_with_parameters(mech: Mechanism, pi: np.ndarray) -> Mechanism:
    """``mech`` with the bodies of ``pi`` (the inverse of ``mechanism_parameters``).

    Cranks get their mass centre ``c = mc / m`` and inertia tensor about it
    (``I_G - m (|c|^2 E - c c^T)``), couplers ``d = mc_x / m`` and ``I = I_t - m d^2``, the
    mandible its mass and central inertia; the motor friction ``b_i, c_i`` too. The result goes
    through the mechanism file's validation (``mechanism_from_dict``).

    Args:
        mech: the nominal mechanism (geometry, friction speeds, limits).
        pi: ``(P,)`` in the order of ``parameter_layout(mech)``.

    Returns:
        The validated ``Mechanism``.

    Raises:
        MechanismError: a body ``pi`` holds is not physical (or not in the file's terms: the
            mandible's mass centre must be ``O_M``).
    """
    lay = parameter_layout(mech)
    pi = np.asarray(pi, float)
    table = mechanism_table(mech)
    for k, row in enumerate(table["chain"]):
        m, mc = pi[lay.crank[k, 0]], pi[lay.crank[k, 1:4]]
        if not m > 0.0:
            raise MechanismError(f"chain[{k}].crank_mass: must be positive, got {m}")
        com = mc / m
        I_G = _inertia_matrix(pi[lay.crank[k, 4:]])
        row["crank_mass"] = float(m)
        row["crank_com"] = com.tolist()
        row["crank_inertia"] = (
            I_G - m * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
        ).tolist()
        m_c, mc_x, I_t = pi[lay.coupler[k]]
        if not m_c > 0.0:
            raise MechanismError(f"chain[{k}].coupler_mass: must be positive, got {m_c}")
        d = mc_x / m_c
        row["coupler_mass"] = float(m_c)
        row["coupler_com"] = float(d)
        row["coupler_inertia"] = [0.0, float(I_t - m_c * d**2), float(I_t - m_c * d**2)]
        for key, idx in (("viscous_friction", lay.viscous), ("coulomb_friction", lay.coulomb)):
            row[key] = float(pi[idx[k]])
        if row["coulomb_friction"] and "coulomb_velocity" not in row:
            row["coulomb_velocity"] = float(DEFAULT_FRICTION_SPEED)
    md = lay.mandible
    mc_ee = pi[md[1:4]]
    if np.any(np.abs(mc_ee) > 1e-12 * max(pi[md[0]], 1e-300)):
        raise MechanismError(
            f"end_effector: the mass centre must be O_M (the file's frame), got m c = "
            f"{mc_ee.tolist()}"
        )
    table["end_effector"]["mass"] = float(pi[md[0]])
    table["end_effector"]["com_inertia"] = _inertia_matrix(pi[md[4:]]).tolist()
    return mechanism_from_dict(table, source=f"{mech.source} (parameters)")


def _inertia_matrix(v: np.ndarray) -> np.ndarray:
    """The symmetric ``(3, 3)`` of ``inertia_vector``'s ``[I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``."""
    xx, xy, yy, xz, yz, zz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def friction_speeds(mech: Mechanism, w: ArrayLike | None = None) -> np.ndarray:
    """``(6,)`` regularisation speeds ``w_i`` (rad/s) from a scalar, a sequence or None.

    None takes each chain's ``coulomb_velocity`` from the mechanism file, or
    ``DEFAULT_FRICTION_SPEED`` where the file gives none.

    Args:
        mech: the mechanism.
        w: a speed for every chain, six speeds, or None.

    Returns:
        The speeds ``(6,)`` (rad/s).

    Raises:
        ValueError: a speed is not positive and finite.
    """
    if w is None:  # the file's coulomb_velocity where it gives one
        w = np.where(mech.coulomb_velocity > 0, mech.coulomb_velocity, DEFAULT_FRICTION_SPEED)
    w = np.broadcast_to(np.asarray(w, float), (mech.n_chains,)).copy()
    if not np.all(np.isfinite(w) & (w > 0)):
        raise ValueError(
            f"friction regularisation speeds w must be positive and finite, got {w.tolist()}"
        )
    return w


def motor_friction(
    theta_d: np.ndarray, viscous: ArrayLike, coulomb: ArrayLike, w: ArrayLike
) -> np.ndarray:
    """``tau_f = b theta_d + c tanh(theta_d / w)`` per motor, ``(N, 6)``.

    The torque the motors spend on their own friction: the measured torque is the rigid-body
    one plus ``tau_f``.

    Args:
        theta_d: crank rates ``(N, 6)`` (rad/s).
        viscous: ``b`` ``(6,)`` (N*m*s/rad).
        coulomb: ``c`` ``(6,)`` (N*m).
        w: regularisation speeds ``(6,)`` (rad/s).

    Returns:
        ``tau_f`` ``(N, 6)`` (N*m).
    """
    return friction.motor_friction(theta_d, viscous, coulomb, w)
