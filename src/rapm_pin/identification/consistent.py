"""A physically consistent mechanism that reproduces identified base parameters.

Plain least squares on all parameters is not physical (the unidentifiable ones are arbitrary,
masses may turn negative). Here the bodies the mechanism file can hold are parametrised so
that every value of the unknowns is physical:

- crank ``i`` (balanced, principal axes ``{C_i}``): ``m = exp(a)`` and the principal second
  moments of the mass ``Sigma_k = exp(s_k)`` (``I_1 = Sigma_2 + Sigma_3`` etc., so the
  triangle inequality holds by construction);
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
and a full inertia tensor (the base holds ``mc_x, mc_y`` of each crank whose shaft is not
vertical); a coupler's mass centre off the midpoint (``mc_x`` free: the base holds the
coupler's point masses at ``S_i`` and ``M_i`` separately); the mandible's mass centre off
``O_M`` (``{M}`` is defined at it; the base holds ``mandible.mc``). Base parameters outside the
file's family are left with a residual (``ConsistentFit.base_residual``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..mechanism import Mechanism
from .estimation import Estimate
from .parameters import inertia_vector

#: Floor of the standard deviations (relative to the base parameters' scales) in the misfit.
STD_FLOOR = 1e-6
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


def _unknowns(mech: Mechanism, viscous, coulomb) -> np.ndarray:
    """The unknowns ``x`` of a mechanism (second moments floored to stay off ``log 0``)."""
    x = []
    for c in mech.chains:
        Ic = np.asarray(c.crank_inertia, float)
        sig = 0.5 * Ic.sum() - Ic  # principal second moments
        sig = np.maximum(sig, 1e-3 * Ic.sum())
        x += [np.log(c.crank_mass), *np.log(sig)]
        x += [np.log(c.coupler_mass), np.log(max(c.coupler_inertia[1], 1e-6 * c.coupler_mass))]
    ee = mech.end_effector
    I = np.asarray(ee.com_inertia, float)
    S = 0.5 * np.trace(I) * np.eye(3) - I
    S = S + 1e-3 * np.trace(S) * np.eye(3) * (np.linalg.eigvalsh(S)[0] <= 0)
    Lc = np.linalg.cholesky(S)
    lv = np.array([Lc[i, j] for i, j in _TRIL])
    lv[list(_DIAG)] = np.log(lv[list(_DIAG)])
    x += [np.log(ee.mass), *lv]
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
        sig = np.exp(x[k + 1 : k + 4])
        Ic = np.array([sig[1] + sig[2], sig[0] + sig[2], sig[0] + sig[1]])
        pi[cr[0]], D[cr[0], k] = m, m
        for r, row in enumerate((cr[4], cr[6], cr[9])):  # I_xx, I_yy, I_zz
            pi[row] = Ic[r]
            for p in range(3):
                if p != r:
                    D[row, k + 1 + p] = sig[p]
        mc, Im = np.exp(x[k + 4]), np.exp(x[k + 5])
        L = c.coupler_length
        pi[cp] = [mc, 0.5 * mc * L, Im + 0.25 * mc * L**2]
        D[cp, k + 4] = [mc, 0.5 * mc * L, 0.25 * mc * L**2]
        D[cp[2], k + 5] = Im
        bodies.append((m, Ic, mc, Im))
        k += 6
    me = np.exp(x[k])
    lv = x[k + 1 : k + 7].copy()
    dl = np.ones(6)
    lv[list(_DIAG)] = np.exp(lv[list(_DIAG)])
    dl[list(_DIAG)] = lv[list(_DIAG)]
    Lc = np.zeros((3, 3))
    for v, (i, j) in zip(lv, _TRIL):
        Lc[i, j] = v
    S = Lc @ Lc.T
    I_ee = np.trace(S) * np.eye(3) - S
    md = layout.mandible
    pi[md[0]], D[md[0], k] = me, me
    pi[md[4:]] = inertia_vector(I_ee)
    for t, (i, j) in enumerate(_TRIL):  # d Sigma / d L_ij = E_ij L^T + L E_ji
        E = np.zeros((3, 3))
        E[i, j] = 1.0
        dS = E @ Lc.T + Lc @ E.T
        D[md[4:], k + 1 + t] = inertia_vector(np.trace(dS) * np.eye(3) - dS) * dl[t]
    k += 7
    n = len(mech.chains)
    pi[layout.viscous], D[layout.viscous, k : k + n] = x[k : k + n], np.eye(n)
    pi[layout.coulomb], D[layout.coulomb, k + n : k + 2 * n] = x[k + n : k + 2 * n], np.eye(n)
    return pi, D, bodies, (me, I_ee)


def consistent_mechanism(
    mech: Mechanism, est: Estimate, *, viscous=0.0, coulomb=0.0, weight: float = 1e-3
) -> ConsistentFit:
    """The physical mechanism (file body types) nearest the nominal that reproduces ``est``.

    Args:
        mech: the nominal mechanism (geometry and nominal inertial values).
        est: the identified base parameters (values and standard deviations).
        viscous: nominal ``b_i`` (scalar or ``(6,)``).
        coulomb: nominal ``c_i`` (scalar or ``(6,)``).
        weight: of the distance to the nominal against the base misfit (in standard
            deviations); small, so that the data decide what they determine.

    Returns:
        The ``ConsistentFit``.
    """
    base = est.base
    lay = base.layout
    Pb = base.matrix
    n = mech.n_chains
    viscous, coulomb = (np.broadcast_to(np.asarray(v, float), (n,)) for v in (viscous, coulomb))
    # noise-free data have standard deviations at rounding level: floor them
    std = np.maximum(est.std, STD_FLOOR * base.scale)
    x0 = _unknowns(mech, np.maximum(viscous, 0.0), np.maximum(coulomb, 0.0))
    # distance to the nominal: logarithms (relative changes) for the positive quantities, the
    # Cholesky factor's off-diagonal entries against its diagonal, friction against its scale
    x_scale = np.ones(x0.size)
    k = 6 * len(mech.chains)
    off = [k + 1 + j for j in range(6) if j not in _DIAG]  # Cholesky off-diagonals
    x_scale[off] = np.sqrt(np.trace(np.asarray(mech.end_effector.com_inertia)) / 6.0)  # ~ L_kk
    x_scale[-2 * n :] = lay.scale[lay.viscous[0]]

    def residual(x):
        pi = _parameters(mech, x, lay)[0]
        return np.concatenate([(Pb @ pi - est.values) / std, weight * (x - x0) / x_scale])

    def jacobian(x):
        D = _parameters(mech, x, lay)[1]
        return np.vstack([(Pb @ D) / std[:, None], weight * np.diag(1.0 / x_scale)])

    # bounds: friction >= 0; masses and moments within a factor RANGE of the nominal (the
    # logarithms would otherwise run to -inf where the data push a moment to zero, e.g. a
    # flat crank's second moment along its shaft)
    logs = np.setdiff1d(np.arange(x0.size - 2 * n), off)
    lo, hi = np.full(x0.size, -np.inf), np.full(x0.size, np.inf)
    lo[logs], hi[logs] = x0[logs] - np.log(RANGE), x0[logs] + np.log(RANGE)
    lo[-2 * n :] = 0.0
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
        max_nfev=200,
    )
    pi, _, bodies, (me, I_ee) = _parameters(mech, sol.x, lay)
    chains = tuple(
        dataclasses.replace(
            c,
            crank_mass=float(m),
            crank_inertia=Ic,
            coupler_mass=float(mc),
            coupler_inertia=np.array([0.0, Im, Im]),
        )
        for c, (m, Ic, mc, Im) in zip(mech.chains, bodies)
    )
    ee = dataclasses.replace(mech.end_effector, mass=float(me), com_inertia=0.5 * (I_ee + I_ee.T))
    fitted = dataclasses.replace(
        mech, chains=chains, end_effector=ee, source=f"{mech.source} (identified)", sha256=""
    )
    return ConsistentFit(
        fitted,
        pi[lay.viscous].copy(),
        pi[lay.coulomb].copy(),
        pi,
        (Pb @ pi - est.values) / std,
        bool(sol.success),
        int(sol.nfev),
    )
