"""Physically consistent parameters that reproduce identified base parameters.

Plain least squares on all parameters is not physical (the unidentifiable ones are arbitrary,
masses may turn negative). Here the bodies are parametrised so that every value of the
unknowns is physical. ``consistent_parameters``: general bodies, the log-Cholesky
parametrisation of each body's pseudo-inertia (a 2x2 one for a coupler, whose mass lies on its
axis). ``consistent_mechanism``: the bodies the mechanism file can hold, written back as a
``Mechanism``:

- crank ``i`` (mass centre where the nominal file puts it): ``m = exp(a)`` and the second
  moment of the mass about the mass centre ``Sigma = L L^T`` (log-Cholesky, as the mandible's
  below): a full inertia tensor, products of inertia included, triangle inequality by
  construction;
- coupler ``i`` (mass centre at the midpoint): ``m = exp(a)``, transverse moment about the
  midpoint ``exp(u)``;
- mandible (mass centre at ``O_M``): ``m = exp(a)`` and the second moment of the mass about
  the mass centre ``Sigma = L L^T`` with ``L`` lower triangular of positive diagonal
  ``exp(l_kk)`` (the log-Cholesky parametrisation of the pseudo-inertia restricted to a body
  whose mass centre is the frame origin); ``I = tr(Sigma) E - Sigma``;
- motor friction ``b_i, c_i >= 0`` (bounds).

``scipy.optimize.least_squares`` (analytic Jacobian) minimises the base-parameter misfit in
units of their standard deviations plus ``weight`` times the distance of the unknowns to the
nominal ones (logarithms: relative changes of masses and moments): the identified
combinations are matched, the rest stays near the nominal (a crank's transverse moments move
when its axial one must grow, its mass stays).

What the file format lacks for the general case: a crank's mass-centre offset from ``G_i``
(the base holds ``mc_x, mc_y`` of each crank whose shaft is not
vertical); a coupler's mass centre off the midpoint (``mc_x`` free: the base holds the
coupler's point masses at ``S_i`` and ``M_i`` separately); the mandible's mass centre off
``O_M`` (``{M}`` is defined at it; the base holds ``mandible.mc``). Base parameters outside the
file's family are left with a residual (``ConsistentFit.base_residual``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from ..mechanism import Mechanism
from .estimation import Estimate
from .parameters import inertia_vector, mechanism_parameters

#: Floor of the standard deviations (relative to the base parameters' scales) in the misfit.
STD_FLOOR = 1e-6
#: The same for the mechanism file's bodies (``consistent_mechanism``), which the never-worse
#: rule judges on the data: low, to keep the data's weighting on nearly noise-free data (at
#: 1e-6 the directions known better were weighted alike, and the fit to spline-rate data of
#: the nominal robot lost the roll coordinate: 0.64 % against the nominal's 0.007 %).
MECHANISM_STD_FLOOR = 1e-12
#: Masses and second moments stay within this factor of the nominal (bounds).
RANGE = 1e4
_TRIL = ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))
_DIAG = (0, 2, 5)  # positions of L_00, L_11, L_22 among _TRIL


@dataclass(frozen=True)
class ConsistentFit:
    """Result of ``consistent_mechanism``.

    Attributes:
        mechanism: the nominal mechanism with the fitted inertial values (passes validation).
        viscous: ``(6,)`` fitted ``b_i``; coulomb: ``(6,)`` fitted ``c_i``.
        pi: ``(P,)`` the full parameter vector of the fit.
        base_residual: ``(n_b,)`` ``(beta(pi) - beta_hat) / std`` per base parameter.
        success: the optimiser's convergence flag; nfev: its function evaluations.
    """

    mechanism: Mechanism
    viscous: np.ndarray
    coulomb: np.ndarray
    pi: np.ndarray
    base_residual: np.ndarray
    success: bool
    nfev: int


def _cholesky_unknowns(I: np.ndarray) -> np.ndarray:
    """``(6,)`` log-Cholesky unknowns of a central inertia tensor ``I (3, 3)``.

    ``Sigma = tr(I)/2 E - I = L L^T`` (floored to stay positive definite), the diagonal of ``L``
    as logarithms, in the order ``_TRIL``.
    """
    I = 0.5 * (np.asarray(I, float) + np.asarray(I, float).T)
    S = 0.5 * np.trace(I) * np.eye(3) - I
    S = S + 1e-3 * np.trace(S) * np.eye(3) * (np.linalg.eigvalsh(S)[0] <= 1e-6 * np.trace(S))
    Lc = np.linalg.cholesky(S)
    lv = np.array([Lc[i, j] for i, j in _TRIL])
    lv[list(_DIAG)] = np.log(lv[list(_DIAG)])
    return lv


def _cholesky_inertia(lv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inertia ``I = tr(Sigma) E - Sigma`` of log-Cholesky unknowns and its derivative.

    Returns:
        ``I (3, 3)`` and ``d inertia_vector(I) / d lv (6, 6)``.
    """
    lv = np.asarray(lv, float).copy()
    dl = np.ones(6)
    lv[list(_DIAG)] = np.exp(lv[list(_DIAG)])
    dl[list(_DIAG)] = lv[list(_DIAG)]
    Lc = np.zeros((3, 3))
    for v, (i, j) in zip(lv, _TRIL):
        Lc[i, j] = v
    S = Lc @ Lc.T
    D = np.zeros((6, 6))
    for t, (i, j) in enumerate(_TRIL):  # d Sigma / d L_ij = E_ij L^T + L E_ji
        E = np.zeros((3, 3))
        E[i, j] = 1.0
        dS = E @ Lc.T + Lc @ E.T
        D[:, t] = inertia_vector(np.trace(dS) * np.eye(3) - dS) * dl[t]
    return np.trace(S) * np.eye(3) - S, D


#: Unknowns per chain: crank ``log m`` and six log-Cholesky, coupler ``log m`` and ``log I``.
_PER_CHAIN = 9


def _unknowns(mech: Mechanism, viscous, coulomb) -> np.ndarray:
    """The unknowns ``x`` of a mechanism (second moments floored to stay off ``log 0``)."""
    x = []
    for c in mech.chains:
        x += [np.log(c.crank_mass), *_cholesky_unknowns(c.crank_com_inertia)]
        x += [np.log(c.coupler_mass), np.log(max(c.coupler_inertia[1], 1e-6 * c.coupler_mass))]
    ee = mech.end_effector
    x += [np.log(ee.mass), *_cholesky_unknowns(ee.com_inertia)]
    n = mech.n_chains
    return np.concatenate([x, np.broadcast_to(viscous, (n,)), np.broadcast_to(coulomb, (n,))])


def _parameters(mech: Mechanism, x: np.ndarray, layout):
    """``pi(x) (P,)``, ``d pi / dx (P, n_x)`` and the body values for the mechanism file."""
    P = layout.size
    pi = np.zeros(P)
    D = np.zeros((P, x.size))
    bodies = []
    k = 0
    for i, c in enumerate(mech.chains):
        cr, cp = layout.crank[i], layout.coupler[i]
        m = np.exp(x[k])
        Ic, dIc = _cholesky_inertia(x[k + 1 : k + 7])
        # the mass centres stay where the nominal file puts them (c in {C_i}, d along the rod)
        com = c.crank_com_C
        shift = m * inertia_vector(np.dot(com, com) * np.eye(3) - np.outer(com, com))
        pi[cr[0]], D[cr[0], k] = m, m
        pi[cr[1:4]], D[cr[1:4], k] = m * com, m * com
        pi[cr[4:]], D[cr[4:], k] = shift + inertia_vector(Ic), shift
        D[cr[4:], k + 1 : k + 7] = dIc
        mc, Im = np.exp(x[k + 7]), np.exp(x[k + 8])
        d = c.coupler_com_distance
        pi[cp] = [mc, mc * d, Im + mc * d**2]
        D[cp, k + 7] = [mc, mc * d, mc * d**2]
        D[cp[2], k + 8] = Im
        bodies.append((m, Ic, mc, Im))
        k += _PER_CHAIN
    me = np.exp(x[k])
    I_ee, dI = _cholesky_inertia(x[k + 1 : k + 7])
    md = layout.mandible
    pi[md[0]], D[md[0], k] = me, me
    pi[md[4:]] = inertia_vector(I_ee)
    D[md[4:], k + 1 : k + 7] = dI
    k += 7
    n = len(mech.chains)
    pi[layout.viscous], D[layout.viscous, k : k + n] = x[k : k + n], np.eye(n)
    pi[layout.coulomb], D[layout.coulomb, k + n : k + 2 * n] = x[k + n : k + 2 * n], np.eye(n)
    return pi, D, bodies, (me, I_ee)


def misfit_weights(est: Estimate, std_floor: float = STD_FLOOR) -> np.ndarray:
    """``W (n_b, n_b)`` with ``|W (beta - beta_hat)|^2`` the misfit in standard deviations.

    The square root of the estimate's information matrix (``Estimate.information_root``), so
    that a combination the data determine well is matched well even where each base parameter
    alone is uncertain (strongly correlated estimates); its singular values capped at
    ``1 / std_floor`` (noise-free data). Without the root: the diagonal ``1 / std``. The
    root is ``Estimate.misfit_root`` where the never-worse constraints bound the estimate.

    Args:
        est: the estimate.
        std_floor: of the standard deviations, relative to the base parameters' scales.

    Returns:
        ``W`` (acting on ``beta`` in SI units).
    """
    scale = est.base.scale
    root = est.information_root if est.misfit_root is None else est.misfit_root
    if root is None:
        return np.diag(1.0 / np.maximum(est.std, std_floor * scale))
    _, sv, Vt = np.linalg.svd(root)
    return (np.minimum(sv, 1.0 / std_floor)[:, None] * Vt) / scale[None, :]


def _fit(
    est: Estimate,
    params,
    x0,
    x_scale,
    logs,
    n_friction: int,
    weight: float,
    max_nfev: int = 200,
    std_floor: float = STD_FLOOR,
):
    """Least squares of the base misfit plus ``weight`` times the distance to ``x0``.

    The misfit is in standard deviations with the estimate's correlations
    (``misfit_weights``), the distance in ``x_scale``;
    ``params(x) -> (pi, d pi / dx)``.

    Bounds: friction (the last ``2 n_friction`` unknowns) ``>= 0``; the logarithms ``logs``
    within ``log(RANGE)`` of the nominal (they would otherwise run to -inf where the data push
    a moment to zero, e.g. a flat crank's second moment along its shaft).
    """
    # noise-free data have standard deviations at rounding level: floor them
    std = np.maximum(est.std, std_floor * est.base.scale)
    W = misfit_weights(est, std_floor)
    Pb = W @ est.base.matrix
    target = W @ est.values
    last: dict = {}

    def evaluated(x):  # the optimiser asks for the residual and the Jacobian at the same x
        if "x" not in last or not np.array_equal(last["x"], x):
            last["x"], last["value"] = np.array(x, copy=True), params(x)
        return last["value"]

    def residual(x):
        pi = evaluated(x)[0]
        return np.concatenate([Pb @ pi - target, weight * (x - x0) / x_scale])

    def jacobian(x):
        D = evaluated(x)[1]
        return np.vstack([Pb @ D, weight * np.diag(1.0 / x_scale)])

    lo, hi = np.full(x0.size, -np.inf), np.full(x0.size, np.inf)
    lo[logs], hi[logs] = x0[logs] - np.log(RANGE), x0[logs] + np.log(RANGE)
    lo[-2 * n_friction :] = 0.0
    sol = least_squares(
        residual,
        x0,
        jac=jacobian,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        xtol=1e-10,
        ftol=1e-6,
        gtol=1e-10,
        max_nfev=max_nfev,
    )
    return sol, std


def consistent_mechanism(
    mech: Mechanism,
    est: Estimate,
    *,
    viscous: ArrayLike = 0.0,
    coulomb: ArrayLike = 0.0,
    weight: float = 1.0,
) -> ConsistentFit:
    """The physical mechanism (file body types) nearest the nominal that reproduces ``est``.

    Args:
        mech: the nominal mechanism (geometry and nominal inertial values).
        est: the identified base parameters (values and standard deviations).
        viscous: nominal ``b_i`` (scalar or ``(6,)``).
        coulomb: nominal ``c_i`` (scalar or ``(6,)``).
        weight: of the distance to the nominal against the base misfit (in standard
            deviations): 1 makes the distance a log-normal prior of one e-fold on every mass
            and second moment, so that what the data do not determine (a coupler's transverse
            inertia, a crank's transverse moments) stays near the nominal, while what they
            determine (many standard deviations of information) is matched.

    Returns:
        The ``ConsistentFit``.
    """
    lay = est.base.layout
    n = mech.n_chains
    viscous, coulomb = (np.broadcast_to(np.asarray(v, float), (n,)) for v in (viscous, coulomb))
    x0 = _unknowns(mech, np.maximum(viscous, 0.0), np.maximum(coulomb, 0.0))
    # distance to the nominal: logarithms (relative changes) for the positive quantities, the
    # Cholesky factor's off-diagonal entries against its diagonal, friction against its scale
    x_scale = np.ones(x0.size)
    off: list[int] = []  # Cholesky off-diagonals, against the body's typical L_kk
    tensors = [(_PER_CHAIN * i + 1, c.crank_com_inertia) for i, c in enumerate(mech.chains)]
    tensors.append((_PER_CHAIN * n + 1, mech.end_effector.com_inertia))
    for start, inertia in tensors:
        idx = [start + j for j in range(6) if j not in _DIAG]
        x_scale[idx] = np.sqrt(max(np.trace(np.asarray(inertia, float)), 1e-30) / 6.0)
        off += idx
    x_scale[-2 * n :] = lay.scale[lay.viscous[0]]
    logs = np.setdiff1d(np.arange(x0.size - 2 * n), off)
    # the directions the data do not see drift slowly to the nominal: ~500 evaluations
    sol, std = _fit(
        est,
        lambda x: _parameters(mech, x, lay)[:2],
        x0,
        x_scale,
        logs,
        n,
        weight,
        max_nfev=1000,
        std_floor=MECHANISM_STD_FLOOR,
    )
    pi, _, bodies, mandible = _parameters(mech, sol.x, lay)
    return ConsistentFit(
        _with_bodies(mech, bodies, mandible),
        pi[lay.viscous].copy(),
        pi[lay.coulomb].copy(),
        pi,
        (est.base.matrix @ pi - est.values) / std,
        bool(sol.success),
        int(sol.nfev),
    )


def _with_bodies(mech: Mechanism, bodies, mandible) -> Mechanism:
    """``mech`` with per chain ``(m, I_c, m_coupler, I_coupler)`` and the mandible's ``(m, I)``."""
    chains = tuple(
        dataclasses.replace(
            c,
            crank_mass=float(m),
            crank_inertia=0.5 * (Ic + Ic.T),
            coupler_mass=float(mc),
            coupler_inertia=np.array([0.0, Im, Im]),
        )
        for c, (m, Ic, mc, Im) in zip(mech.chains, bodies)
    )
    me, I_ee = mandible
    ee = dataclasses.replace(mech.end_effector, mass=float(me), com_inertia=0.5 * (I_ee + I_ee.T))
    return dataclasses.replace(
        mech, chains=chains, end_effector=ee, source=f"{mech.source} (identified)", sha256=""
    )


def blend_with_nominal(
    mech: Mechanism, fit: ConsistentFit, t: float, est: Estimate
) -> ConsistentFit:
    """The fit moved toward the nominal: every body value ``(1 - t) nominal + t fitted``.

    The file's bodies are linear in ``pi`` (fixed mass centres; masses, central inertias,
    friction enter linearly) and physical values form a convex set, so the blend is physical
    and its ``pi`` is ``pi_0 + t (pi_fit - pi_0)`` (nominal friction 0): its projected torques
    blend linearly, which ``estimation.largest_blend`` uses to keep every task coordinate at
    most as far from the data as the nominal's.

    Args:
        mech: the nominal mechanism.
        fit: the consistent fit (``consistent_mechanism``).
        t: in ``[0, 1]`` (1: the fit, 0: the nominal without motor friction).
        est: the estimate the fit reproduces (for ``base_residual``).

    Returns:
        The blended ``ConsistentFit`` (``success`` and ``nfev`` of the fit).
    """
    t = float(np.clip(t, 0.0, 1.0))
    if t == 1.0:
        return fit
    bodies = [
        (
            (1 - t) * c0.crank_mass + t * c1.crank_mass,
            (1 - t) * np.asarray(c0.crank_com_inertia) + t * np.asarray(c1.crank_com_inertia),
            (1 - t) * c0.coupler_mass + t * c1.coupler_mass,
            (1 - t) * c0.coupler_inertia[1] + t * c1.coupler_inertia[1],
        )
        for c0, c1 in zip(mech.chains, fit.mechanism.chains)
    ]
    e0, e1 = mech.end_effector, fit.mechanism.end_effector
    mandible = (
        (1 - t) * e0.mass + t * e1.mass,
        (1 - t) * np.asarray(e0.com_inertia) + t * np.asarray(e1.com_inertia),
    )
    blended = _with_bodies(mech, bodies, mandible)
    viscous, coulomb = t * fit.viscous, t * fit.coulomb
    pi = mechanism_parameters(blended, viscous, coulomb)
    std = np.maximum(est.std, MECHANISM_STD_FLOOR * est.base.scale)
    return ConsistentFit(
        blended,
        viscous,
        coulomb,
        pi,
        (est.base.matrix @ pi - est.values) / std,
        fit.success,
        fit.nfev,
    )


# ---------------------------------------------------------------------------------------
# General bodies: log-Cholesky of the pseudo-inertia (for when the file holds them)
# ---------------------------------------------------------------------------------------
#: Upper-triangular entries of the 4x4 factor ``U`` (``J = U U^T``) and of the coupler's 2x2.
_UPPER4 = tuple((i, j) for i in range(4) for j in range(i, 4))
_UPPER2 = ((0, 0), (0, 1), (1, 1))


@dataclass(frozen=True)
class GeneralFit:
    """Result of ``consistent_parameters``.

    Attributes:
        pi: ``(P,)`` physically consistent parameters (every body's pseudo-inertia positive
            definite, friction ``>= 0``).
        base_residual: ``(n_b,)`` ``(beta(pi) - beta_hat) / std`` per base parameter.
        success: the optimiser's convergence flag; nfev: its function evaluations.
    """

    pi: np.ndarray
    base_residual: np.ndarray
    success: bool
    nfev: int


def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """``(4, 4)`` pseudo-inertia ``[[Sigma, h], [h^T, m]]`` of Pinocchio's ten parameters.

    ``Sigma = tr(I)/2 E - I`` is the second moment of the mass about the frame origin.

    A body is physically consistent (a mass distribution exists) iff it is positive
    semi-definite (Wensing, Kim, Slotine 2018).

    Args:
        p: Pinocchio's ten parameters ``[m, m c (3), I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` of one
            body (inertia about the frame origin).

    Returns:
        The pseudo-inertia ``(4, 4)``.
    """
    m, h = p[0], p[1:4]
    I = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def _from_pseudo(J: np.ndarray) -> np.ndarray:
    """Pinocchio's ten parameters of a pseudo-inertia (linear in ``J``)."""
    S = J[:3, :3]
    return np.concatenate([[J[3, 3]], J[:3, 3], inertia_vector(np.trace(S) * np.eye(3) - S)])


def _upper_factor(J: np.ndarray) -> np.ndarray:
    """Upper-triangular ``U`` with ``J = U U^T`` (positive diagonal)."""
    P = np.eye(J.shape[0])[::-1]
    return P @ np.linalg.cholesky(P @ J @ P) @ P


def _factor_unknowns(J: np.ndarray, pairs) -> np.ndarray:
    """Unknowns of a factor: ``log U_ii`` on the diagonal, ``U_ij`` above it."""
    U = _upper_factor(J)
    return np.array([np.log(U[i, j]) if i == j else U[i, j] for i, j in pairs])


def _factor(x: np.ndarray, pairs, size: int):
    """``U`` from its unknowns and ``dU/dx`` as ``(n_x, size, size)``."""
    U = np.zeros((size, size))
    dU = np.zeros((len(pairs), size, size))
    for t, (i, j) in enumerate(pairs):
        U[i, j] = np.exp(x[t]) if i == j else x[t]
        dU[t, i, j] = U[i, j] if i == j else 1.0
    return U, dU


def _floored(J: np.ndarray, k: int) -> np.ndarray:
    """``J`` made positive definite by a little extra second moment (a flat or point body)."""
    floor = 1e-3 * max(np.trace(J[:k, :k]), 1e-300)
    while np.linalg.eigvalsh(J)[0] <= 1e-12 * np.abs(J).max():
        J = J + floor * np.diag([1.0] * k + [0.0] * (J.shape[0] - k))
    return J


def _general_model(lay, pi_nominal: np.ndarray):
    """Unknowns of the general bodies: ``x0``, their scales, the logarithms, ``params(x)``."""
    pi_nominal = np.asarray(pi_nominal, float)
    bodies = (
        [(idx, 4) for idx in lay.crank] + [(idx, 2) for idx in lay.coupler] + [(lay.mandible, 4)]
    )
    x0, x_scale, logs, slices = [], [], [], []
    for idx, size in bodies:
        p = pi_nominal[idx]
        J = pseudo_inertia(p) if size == 4 else np.array([[p[2], p[1]], [p[1], p[0]]])
        J = _floored(J, 3 if size == 4 else 1)
        pairs = _UPPER4 if size == 4 else _UPPER2
        start = len(x0)
        x0 += list(_factor_unknowns(J, pairs))
        for t, (i, j) in enumerate(pairs):
            logs += [start + t] if i == j else []
            x_scale.append(1.0 if i == j else np.sqrt(J[i, i]))  # U_ij against sqrt(J_ii)
        slices.append((idx, size, pairs, slice(start, len(x0))))
    n = lay.viscous.size
    x0 += list(np.maximum(pi_nominal[lay.viscous], 0.0)) + list(
        np.maximum(pi_nominal[lay.coulomb], 0.0)
    )
    x_scale += [lay.scale[lay.viscous[0]]] * (2 * n)
    x0, x_scale = np.asarray(x0), np.asarray(x_scale)

    def params(x):
        pi = np.zeros(lay.size)
        D = np.zeros((lay.size, x.size))
        for idx, size, pairs, sl in slices:
            U, dU = _factor(x[sl], pairs, size)
            dJ = dU @ U.T + U @ np.swapaxes(dU, 1, 2)
            if size == 4:
                pi[idx] = _from_pseudo(U @ U.T)
                D[np.ix_(idx, np.arange(sl.start, sl.stop))] = np.stack(
                    [_from_pseudo(d) for d in dJ], 1
                )
            else:
                J = U @ U.T
                pi[idx] = [J[1, 1], J[0, 1], J[0, 0]]
                D[np.ix_(idx, np.arange(sl.start, sl.stop))] = np.stack(
                    [dJ[:, 1, 1], dJ[:, 0, 1], dJ[:, 0, 0]]
                )
        k = x.size - 2 * n
        pi[lay.viscous], pi[lay.coulomb] = x[k : k + n], x[k + n :]
        D[lay.viscous, k : k + n] = D[lay.coulomb, k + n :] = np.eye(n)
        return pi, D

    return x0, x_scale, np.asarray(logs), params


def consistent_parameters(
    est: Estimate, pi_nominal: np.ndarray, *, weight: float = 1e-3, max_nfev: int = 60
) -> GeneralFit:
    """Physically consistent general parameters nearest ``pi_nominal`` that reproduce ``est``.

    Every crank and the mandible: the log-Cholesky parametrisation of the pseudo-inertia
    (``J = U U^T``, ``U`` upper triangular with diagonal ``exp(x)``: ten unknowns, every value
    physical; Rucker and Wensing 2022). A coupler (mass on its axis): the 2x2 pseudo-inertia
    ``[[I_t, mc_x], [mc_x, m]] = U U^T`` (three). Friction ``>= 0``. The fit is that of
    ``consistent_mechanism`` (``_fit``). These bodies need the general mechanism file
    (unbalanced cranks, off-centre couplers, a mandible mass centre off ``O_M``) to be written.

    Args:
        est: the identified base parameters.
        pi_nominal: ``(P,)`` nominal parameters (e.g. ``mechanism_parameters(mech)``).
        weight: of the distance to the nominal against the base misfit (in standard deviations).
        max_nfev: evaluations of the optimiser. The base misfit converges in a few; the many
            directions the data do not see (a crank's transverse inertia, its products) drift
            slowly towards the nominal after that, which is not worth the time: ``success`` is
            then False while ``base_residual`` is converged.

    Returns:
        The ``GeneralFit``.
    """
    lay = est.base.layout
    x0, x_scale, logs, params = _general_model(lay, pi_nominal)
    n = lay.viscous.size
    sol, std = _fit(est, params, x0, x_scale, logs, n, weight, max_nfev)
    pi = params(sol.x)[0]
    return GeneralFit(
        pi, (est.base.matrix @ pi - est.values) / std, bool(sol.success), int(sol.nfev)
    )
