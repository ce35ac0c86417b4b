"""Base parameters: the linear combinations of ``pi`` that the projected dynamics determines.

The regressor is stacked over random consistent states (random poses of the workspace, random
rates and accelerations) and each column is scaled by its parameter's typical size
(``ParameterLayout.scale``), so that the ranks compare torque contributions, not units.

- A parameter whose scaled column is below ``zero_tol`` times the largest one does not matter
  at all (e.g. a crank's mass and transverse inertia: its shaft is fixed).
- A pivoted QR (``scipy.linalg.qr``) of the remaining (normalised) columns gives the rank:
  the diagonal of ``R`` (falling in magnitude) is cut where ``|R_kk| < rank_tol |R_00|``.
- Which parameters lead the combinations is a choice; the readable one is proximal before
  distal (``_preference``): an unpivoted QR of the columns in that order keeps a column when
  it adds ``|R_kk| >= rank_tol |R_00|`` to those before it. The kept ones are ``pi_b``, the
  others ``pi_d`` (their columns are combinations of the kept ones on every state), and
  ``Y pi = Y_b beta`` with ``beta = pi_b + K pi_d`` (``K`` by least squares).

Defaults: ``zero_tol = rank_tol = 1e-9``. On the reference mechanism (200 states) the unused
columns are below 3e-18 of the largest and the used ones above 8e-5; the smallest kept
``|R_kk|/|R_00|`` is 1.9e-2 and the largest dropped 9e-16: any tolerance between ~1e-13 and
~1e-3 gives the same base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from .. import kinematics
from ..errors import WorkspaceError
from ..mechanism import Mechanism
from .parameters import ParameterLayout, friction_speeds, parameter_layout
from .regressor_denoc import denoc_regressor

#: Scaled columns below this fraction of the largest belong to parameters that do not matter.
ZERO_TOL = 1e-9
#: ``|R_kk| / |R_00|`` of the pivoted QR below this ends the base.
RANK_TOL = 1e-9
#: Coefficients of ``K`` (scaled) below this are exact zeros in rounding.
COEFF_TOL = 1e-9
#: Box of task poses ``[X, Y, alpha, beta]`` (m, rad) sampled for the states (the reference
#: chew's range and a little beyond; poses outside the workspace are rejected).
POSE_BOX = (np.array([-0.0005, -0.003, -0.03, -0.02]), np.array([0.004, 0.003, 0.03, 0.2]))
#: Standard deviations of the random task rates and accelerations.
RATE_SCALE = np.array([0.02, 0.02, 0.2, 1.0])
ACCELERATION_SCALE = np.array([0.3, 0.3, 3.0, 15.0])


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters of a mechanism.

    Attributes:
        layout: the full parameter vector's layout.
        independent: ``(n_b,)`` indices of ``pi_b`` (each base parameter's leading parameter).
        dependent: indices of ``pi_d`` (combined into the base parameters).
        unused: indices of the parameters that do not matter at all.
        K: ``(n_b, n_d)``: ``beta = pi_b + K pi_d``.
        rank_ratios: ``|R_kk| / |R_00|`` of the pivoted QR (all non-zero columns).
        w: ``(6,)`` friction regularisation speeds the friction columns used.
    """

    layout: ParameterLayout
    independent: np.ndarray
    dependent: np.ndarray
    unused: np.ndarray
    K: np.ndarray
    rank_ratios: np.ndarray
    w: np.ndarray

    @property
    def size(self) -> int:
        """Number of base parameters."""
        return self.independent.size

    @property
    def matrix(self) -> np.ndarray:
        """``(n_b, P)``: ``beta = matrix @ pi``."""
        P = np.zeros((self.size, self.layout.size))
        P[np.arange(self.size), self.independent] = 1.0
        P[:, self.dependent] = self.K
        return P

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the leading parameters."""
        return tuple(self.layout.names[i] for i in self.independent)

    @property
    def scale(self) -> np.ndarray:
        """``(n_b,)`` typical size of each base parameter (its terms' scales, summed)."""
        return np.abs(self.matrix) @ self.layout.scale

    def values(self, pi: np.ndarray) -> np.ndarray:
        """The base parameters of a full parameter vector.

        Args:
            pi: the full vector ``(P,)`` (``parameters.ParameterLayout``, SI).

        Returns:
            ``beta = matrix @ pi`` ``(n_b,)``.
        """
        return self.matrix @ np.asarray(pi, float)

    def regressor(self, Y: np.ndarray) -> np.ndarray:
        """The base regressor of a full one.

        Args:
            Y: the full regressor ``(..., P)``.

        Returns:
            ``Y_b (..., n_b)``, its independent columns, with ``Y pi = Y_b beta``.
        """
        return Y[..., self.independent]

    def expressions(self, digits: int = 6) -> list[str]:
        """A readable expression of each base parameter.

        E.g. ``masseter_L.crank.I_zz + 0.000625 masseter_L.coupler.m - ...``.

        Args:
            digits: significant digits of the coefficients.

        Returns:
            One expression per base parameter, in the order of ``names``.
        """
        names = self.layout.names
        out = []
        for k, i in enumerate(self.independent):
            terms = [names[i]]
            for j, c in zip(self.dependent, self.K[k]):
                if c != 0.0:
                    sign = "-" if c < 0 else "+"
                    terms.append(f"{sign} {abs(c):.{digits}g} {names[j]}")
            out.append(" ".join(terms))
        return out

    def describe(self) -> str:
        """The base parameters and the unused ones as text.

        Returns:
            The text, one parameter a line.
        """
        lines = [f"{self.size} base parameters (of {self.layout.size}):"]
        lines += [f"  b{k + 1:<3d} = {e}" for k, e in enumerate(self.expressions())]
        lines.append(f"{self.unused.size} parameters do not matter at all:")
        lines += [f"  {self.layout.names[i]}" for i in self.unused]
        return "\n".join(lines)


def random_states(
    mech: Mechanism, n: int, seed: int = 0, pose_box: tuple[ArrayLike, ArrayLike] = POSE_BOX
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` random consistent task states ``q, qd, qdd (n, 4)``.

    Poses uniform in ``pose_box`` that pass every workspace check, rates and accelerations
    normal with ``RATE_SCALE`` and ``ACCELERATION_SCALE``.

    Args:
        mech: the mechanism.
        n: how many states.
        seed: the random generator's seed.
        pose_box: ``(lo, hi)``, each ``(4,)``: the box of poses ``[X, Y, alpha, beta]`` (m, rad).

    Returns:
        ``q, qd, qdd``, each ``(n, 4)`` (m, rad and their rates).

    Raises:
        WorkspaceError: the box holds (almost) no feasible pose.
    """
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(b, float) for b in pose_box)
    poses: list[np.ndarray] = []
    tries = 0
    while len(poses) < n:
        tries += 1
        if tries > 50 * n + 100:
            raise WorkspaceError(
                f"only {len(poses)} of {tries} random poses in {lo.tolist()}..{hi.tolist()} are "
                f"inside the workspace"
            )
        qk = lo + (hi - lo) * rng.random(4)
        try:
            kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, qk[None]))
        except WorkspaceError:
            continue
        poses.append(qk)
    q = np.array(poses)
    return q, rng.normal(size=(n, 4)) * RATE_SCALE, rng.normal(size=(n, 4)) * ACCELERATION_SCALE


def _preference(lay: ParameterLayout) -> np.ndarray:
    """Rank of each parameter in the choice of the leading ones.

    Proximal before distal (the cranks, the couplers' transverse moment, the mandible, the
    friction), then the couplers' mass and first moment, which split into point masses at
    ``S_i`` (joining the crank) and at ``M_i`` (joining the mandible).
    """
    late = np.zeros(lay.size, dtype=int)
    late[lay.coupler[:, :2].ravel()] = 1
    return late


def base_parameters(
    mech: Mechanism,
    *,
    w: ArrayLike | None = None,
    n_samples: int = 200,
    seed: int = 0,
    zero_tol: float = ZERO_TOL,
    rank_tol: float = RANK_TOL,
) -> BaseParameters:
    """The base parameters of ``mech`` from the regressor stacked on random consistent states.

    Args:
        mech: the mechanism (its geometry; the base depends on it, not on the inertial values).
        w: friction regularisation speeds (scalar or ``(6,)``, rad/s).
        n_samples: random states (``4 n_samples`` rows; at least the number of parameters).
        seed: of the random states.
        zero_tol: relative size of a scaled column below which its parameter does not matter.
        rank_tol: relative ``|R_kk|`` of the pivoted QR below which the base ends.

    Returns:
        The ``BaseParameters``.

    Raises:
        ValueError: a friction speed is not positive and finite (``friction_speeds``).
        WorkspaceError: the random poses find (almost) no state inside the workspace
            (``random_states``).
        RuntimeError: ``rank_tol`` falls where the spectrum of the regressor has no gap (the
            leading columns do not match the rank).
    """
    w = friction_speeds(mech, w)
    lay = parameter_layout(mech)
    q, qd, qdd = random_states(mech, n_samples, seed)
    Y = denoc_regressor(mech, q, qd, qdd, w=w).Y.reshape(-1, lay.size) * lay.scale
    norms = np.linalg.norm(Y, axis=0)
    used = np.nonzero(norms > zero_tol * norms.max())[0]
    unused = np.setdiff1d(np.arange(lay.size), used)
    Yn = Y[:, used] / norms[used]
    _, R, _ = scipy.linalg.qr(Yn, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    ratios = diag / diag[0]
    rank = int(np.sum(ratios > rank_tol))
    # which parameters lead: the first independent columns in the order of preference (an
    # unpivoted QR: |R_kk| is what column k adds to the columns before it)
    pref = used[np.argsort(_preference(lay)[used], kind="stable")]
    R_pref = scipy.linalg.qr(Y[:, pref] / norms[pref], mode="r")[0]
    lead = np.abs(np.diag(R_pref)) > rank_tol * diag[0]
    if np.count_nonzero(lead) != rank:
        raise RuntimeError(
            f"base parameters: {np.count_nonzero(lead)} leading columns for rank {rank}; "
            f"the tolerance {rank_tol:g} sits in a gap-free part of the spectrum"
        )
    b, d = np.sort(pref[lead]), np.sort(pref[~lead])
    Yb, Yd = Y[:, b] / norms[b], Y[:, d] / norms[d]
    Ks = np.linalg.lstsq(Yb, Yd, rcond=None)[0]  # scaled, normalised columns: Y_d = Y_b Ks
    Ks[np.abs(Ks) < COEFF_TOL] = 0.0
    # back to physical units
    s = lay.scale / np.where(norms > 0, norms, 1.0)
    K = s[b][:, None] * Ks / s[d][None, :]
    return BaseParameters(lay, b, d, unused, K, ratios, w)
