"""Mechanism constants packed once per mechanism into two contiguous arrays for the kernels.

``P`` (1-D) holds the end effector, the HKP planes and the sanity scale; ``C`` (6, ``N_COL``) one
row per chain. Their column names are the compile-time constants of ``layout``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import sanity
from .chains import home_branch
from .layout import (
    B_VISC,
    BITE_POINT,
    BRANCH,
    C_COUL,
    COUPLER_COM,
    COUPLER_IT,
    COUPLER_MASS,
    CRANK_IZZ,
    CRANK_MASS,
    CRANK_MCX,
    CRANK_MCY,
    CRANK_RADIUS_MAX,
    EE_INERTIA,
    EE_MASS,
    GRAVITY,
    M_LOCAL,
    MU,
    N_COL,
    N_P,
    NORMAL,
    P1,
    P2,
    QUADRIC_LEFT,
    QUADRIC_RIGHT,
    RC,
    SURFACE,
    T_LEFT,
    T_RIGHT,
    TX,
    TZ,
    U_MAP,
    UJ_A,
    V_SLIP,
    W_COUL,
    WEIGHT,
    X_C,
    X_HI,
    X_LO,
    Y_C,
    Y_HI,
    Y_LO,
    Y_PERP,
    Z_C,
    Z_X_Y,
    G,
    L,
)


class Packed(NamedTuple):
    """The kernels' view of a mechanism."""

    P: np.ndarray
    C: np.ndarray


def pack(mech) -> Packed:
    """``Packed`` constants of ``mech``, computed once and kept in its instance dict."""
    cached = mech.__dict__.get("_kernel_params")
    if cached is not None:
        return cached
    hkp, ee = mech.hkp, mech.end_effector
    P = np.zeros(N_P)
    P[P1], P[P2] = hkp.p1, hkp.p2
    P[TX], P[TZ] = hkp.condyle_left[0], hkp.condyle_left[2]
    P[T_LEFT : T_LEFT + 3], P[T_RIGHT : T_RIGHT + 3] = hkp.condyles
    P[X_LO], P[X_HI] = hkp.x_range
    P[Y_LO], P[Y_HI] = hkp.y_abs_range
    # a quadric's normal depends on the contact point (dynamics.contact_normal): keep its
    # home tangent plane's here
    P[NORMAL : NORMAL + 3] = (
        hkp.normal if not hkp.curved else np.array([-hkp.p1, 0, 1]) / np.hypot(1.0, hkp.p1)
    )
    P[EE_MASS] = ee.mass
    P[EE_INERTIA : EE_INERTIA + 9] = np.asarray(ee.com_inertia, float).ravel()
    P[BITE_POINT : BITE_POINT + 3] = ee.bite_point
    P[GRAVITY : GRAVITY + 3] = mech.gravity
    P[WEIGHT] = sanity.scale_weight(mech)
    P[CRANK_RADIUS_MAX] = float(np.max(mech.crank_radius))
    P[MU], P[V_SLIP] = hkp.friction, hkp.friction_velocity
    P[SURFACE] = 1.0 if hkp.curved else 0.0
    P[QUADRIC_LEFT : QUADRIC_LEFT + 6], P[QUADRIC_RIGHT : QUADRIC_RIGHT + 6] = hkp.coefficients

    C = np.zeros((6, N_COL))
    C[:, G : G + 3] = mech.G
    C[:, X_C : X_C + 3] = mech.R_C0[:, :, 0]
    C[:, Y_C : Y_C + 3] = mech.R_C0[:, :, 1]
    C[:, Z_C : Z_C + 3] = mech.Z_C
    C[:, M_LOCAL : M_LOCAL + 3] = mech.M_local
    C[:, RC], C[:, L] = mech.crank_radius, mech.coupler_length
    Y0 = mech.R_N0[:, :, 1]
    a = np.einsum("ki,ki->k", Y0, mech.Z_C)
    Y_perp = Y0 - a[:, None] * mech.Z_C
    C[:, Y_PERP : Y_PERP + 3] = Y_perp
    C[:, Z_X_Y : Z_X_Y + 3] = np.cross(mech.Z_C, Y_perp)
    C[:, UJ_A] = a
    C[:, CRANK_IZZ] = [c.crank_axial_inertia for c in mech.chains]  # about the shaft through G
    C[:, CRANK_MCX] = mech.crank_mass * mech.crank_com_C[:, 0] / mech.crank_radius
    C[:, CRANK_MCY] = mech.crank_mass * mech.crank_com_C[:, 1] / mech.crank_radius
    C[:, COUPLER_COM] = mech.coupler_com_distance / mech.coupler_length
    C[:, CRANK_MASS], C[:, COUPLER_MASS] = mech.crank_mass, mech.coupler_mass
    C[:, COUPLER_IT] = mech.coupler_transverse_inertia
    C[:, B_VISC], C[:, C_COUL] = mech.viscous_friction, mech.coulomb_friction
    C[:, W_COUL] = mech.coulomb_velocity
    C[:, U_MAP : U_MAP + 9] = (np.swapaxes(mech.R_N0, -1, -2) @ mech.R_C0).reshape(6, 9)
    C[:, BRANCH] = home_branch(P, C)
    packed = mech.__dict__["_kernel_params"] = Packed(P, np.ascontiguousarray(C))
    return packed
