"""Mechanism constants packed once per mechanism into two contiguous arrays for the kernels.

``P`` (1-D) holds the end effector, the HKP planes and the sanity scale; ``C`` (6, ``N_COL``) one
row per chain. The column names below are compile-time constants of the kernels.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# ---- P: end effector and HKPs -------------------------------------------------------------
P1, P2, TX, TZ = 0, 1, 2, 3  # Eq. (1) plane slope/offset, left condyle's x and z in {M}
T_LEFT, T_RIGHT = 4, 7  # condyles T_L, T_R in {M} (3 each)
X_LO, X_HI, Y_LO, Y_HI = 10, 11, 12, 13  # hkp.x_range and hkp.y_abs_range
NORMAL = 14  # unit plane normal (3)
EE_MASS, EE_INERTIA, BITE_POINT, GRAVITY = 17, 18, 27, 30  # inertia about O_M in {M} (9, row-major)
WEIGHT, CRANK_RADIUS_MAX = 33, 34  # the static scale of rapm_pin.sanity
MU, V_SLIP = 35, 36  # HKP Coulomb coefficient and its regularisation speed (issue 16)
N_P = 37

# ---- C: one row per chain -----------------------------------------------------------------
G, X_C, Y_C, Z_C, M_LOCAL = 0, 3, 6, 9, 12  # 3 columns each
RC, L, BRANCH = 15, 16, 17  # crank radius, coupler length, sign of acos on the home branch
Y_PERP, Z_X_Y, UJ_A = 18, 21, 24  # universal-joint axis Y_N0 split along and across Z_C
CRANK_IZZ, CRANK_MASS, COUPLER_MASS, COUPLER_IT = 25, 26, 27, 28
B_VISC, C_COUL, W_COUL = 29, 30, 31  # motor friction b_i, c_i, w_i (issue 16)
# general bodies: m c_x / r_c and m c_y / r_c of the crank's mass centre c in {C_i} (its gravity
# moment about the shaft) and d / L, the coupler's mass centre S + d X_N as a fraction of the rod
CRANK_MCX, CRANK_MCY, COUPLER_COM = 32, 33, 34
N_COL = 35


class Packed(NamedTuple):
    """The kernels' view of a mechanism."""

    P: np.ndarray
    C: np.ndarray


def pack(mech) -> Packed:
    """``Packed`` constants of ``mech``, computed once and kept in its instance dict."""
    cached = mech.__dict__.get("_kernel_params")
    if cached is not None:
        return cached
    from .. import sanity
    from .chains import home_branch

    hkp, ee = mech.hkp, mech.end_effector
    P = np.zeros(N_P)
    P[P1], P[P2] = hkp.p1, hkp.p2
    P[TX], P[TZ] = hkp.condyle_left[0], hkp.condyle_left[2]
    P[T_LEFT : T_LEFT + 3], P[T_RIGHT : T_RIGHT + 3] = hkp.condyles
    P[X_LO], P[X_HI] = hkp.x_range
    P[Y_LO], P[Y_HI] = hkp.y_abs_range
    P[NORMAL : NORMAL + 3] = hkp.normal
    P[EE_MASS] = ee.mass
    P[EE_INERTIA : EE_INERTIA + 9] = np.asarray(ee.com_inertia, float).ravel()
    P[BITE_POINT : BITE_POINT + 3] = ee.bite_point
    P[GRAVITY : GRAVITY + 3] = mech.gravity
    P[WEIGHT] = sanity.total_mass(mech) * float(np.linalg.norm(mech.gravity))
    P[CRANK_RADIUS_MAX] = float(np.max(mech.crank_radius))
    P[MU], P[V_SLIP] = hkp.friction, hkp.friction_velocity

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
    C[:, BRANCH] = home_branch(P, C)
    packed = mech.__dict__["_kernel_params"] = Packed(P, np.ascontiguousarray(C))
    return packed
