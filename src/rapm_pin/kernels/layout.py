"""Column layout of the packed mechanism arrays ``P`` and ``C`` (see ``params``).

``P`` (1-D) holds the end effector, the HKP planes and the sanity scale; ``C`` (6, ``N_COL``) one
row per chain. The names are compile-time constants of the kernels; this module imports nothing,
so every kernel module can use it and ``params.pack`` can use the kernels (``home_branch``).
"""

# ---- P: end effector and HKPs -------------------------------------------------------------
P1, P2, TX, TZ = 0, 1, 2, 3  # Eq. (1) plane slope/offset, left condyle's x and z in {M}
T_LEFT, T_RIGHT = 4, 7  # condyles T_L, T_R in {M} (3 each)
X_LO, X_HI, Y_LO, Y_HI = 10, 11, 12, 13  # hkp.x_range and hkp.y_abs_range
NORMAL = 14  # unit plane normal (3)
EE_MASS, EE_INERTIA, BITE_POINT, GRAVITY = 17, 18, 27, 30  # inertia about O_M in {M} (9, row-major)
WEIGHT, CRANK_RADIUS_MAX = 33, 34  # the static scale of rapm_pin.sanity
MU, V_SLIP = 35, 36  # HKP Coulomb coefficient and its regularisation speed (issue 16)
# issue 26: 0 plane (Eq. 5 in closed form), 1 quadric (Newton); then the six coefficients
# c0..c5 of Z = c0 + c1 X + c2 Y + c3 X^2 + c4 X Y + c5 Y^2 of the left and of the right surface
SURFACE, QUADRIC_LEFT, QUADRIC_RIGHT = 37, 38, 44
N_P = 50

# ---- C: one row per chain -----------------------------------------------------------------
G, X_C, Y_C, Z_C, M_LOCAL = 0, 3, 6, 9, 12  # 3 columns each
RC, L, BRANCH = 15, 16, 17  # crank radius, coupler length, sign of acos on the home branch
Y_PERP, Z_X_Y, UJ_A = 18, 21, 24  # universal-joint axis Y_N0 split along and across Z_C
CRANK_IZZ, CRANK_MASS, COUPLER_MASS, COUPLER_IT = 25, 26, 27, 28
B_VISC, C_COUL, W_COUL = 29, 30, 31  # motor friction b_i, c_i, w_i (issue 16)
# general bodies: m c_x / r_c and m c_y / r_c of the crank's mass centre c in {C_i} (its gravity
# moment about the shaft) and d / L, the coupler's mass centre S + d X_N as a fraction of the rod
CRANK_MCX, CRANK_MCY, COUPLER_COM = 32, 33, 34
U_MAP = 35  # R_N0^T R_C0 (9, row-major): the universal-joint angles of the URDF tree
N_COL = 44
