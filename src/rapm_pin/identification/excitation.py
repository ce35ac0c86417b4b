"""Excitation trajectories: finite Fourier series optimised for the base regressor's conditioning.

Each task coordinate ``q_j`` of ``q_EE = [X, Y, alpha, beta]`` follows

    q_j(t) = c_j + sum_k a_jk sin(k w t) + b_jk cos(k w t),   w = 2 pi F,  k = 1..K,

over a whole number of periods ``1/F``. At rest at home at both ends (``q = HOME``,
``q_d = q_dd = 0`` at ``t = 0``, so at every multiple of the period) by construction:
``a_j1 = -sum_{k>1} k a_jk``, ``b_j1 = -sum_{k>1} k^2 b_jk`` and ``c_j = HOME_j - sum_k b_jk``;
the free coefficients are ``a_jk, b_jk`` for ``k >= 2`` (``8 (K - 1)`` numbers). A robot can
run it from where it stands and stops where it started.

The objective is ``log`` of the condition number of the whitened base regressor with scaled
columns (``estimation.condition_number``, what ``estimate`` reports) on one period, the
dynamics evaluated analytically by the DeNOC regressor. The workspace margins enter as smooth
quadratic penalties on ``EVAL_PER_HARMONIC K`` samples of the period (``excitation_margins``):

- condyles: ``X`` inside ``hkp.x_range`` and ``|Y|`` inside ``hkp.y_abs_range``, each shrunk by
  ``CONDYLE_MARGIN`` of the range's width at both ends;
- crank solutions: ``|c / rho| <= CRANK_MARGIN`` (the coupler reaches the crank circle well
  inside, away from the two solutions' merging);
- conditioning: ``cond(J_theta1) <= COND_MARGIN * kinematics.COND_LIMIT``;
- torque limits of the file (when given): the nominal model's minimum-norm torques (Eq. 38,
  no bite force) within ``TORQUE_MARGIN`` of each limit;
- incisor: its height in ``{S}`` never above the closed pose's (home) plus the file's
  ``end_effector.incisor_gap`` (0 by default: the upper teeth) and ``INCISOR_TOLERANCE``, in
  units of ``INCISOR_SCALE``.

The outer optimisation (``scipy.optimize.minimize``, L-BFGS-B) differentiates the objective
by forward differences, every perturbed coefficient set evaluated in one batch of the
kinematics and the regressor: it is a design choice over a condition number, not a solver of
the dynamics (which stays analytic). The penalty is soft, so the best iterate that passes the
check on every sample at ``CHECK_RATE`` (the project's workspace checks,
``trajectory.check_workspace``, and the margins) is returned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from .. import kinematics
from ..errors import OptionError, WorkspaceError
from ..mechanism import Mechanism
from ..trajectory import Trajectory, check_workspace
from .base_parameters import BaseParameters
from .estimation import condition_number, whitened_base_regressor
from .parameters import mechanism_parameters
from .regressor import ProjectedRegressor
from .regressor_denoc import denoc_regressor

#: Fraction of ``hkp.x_range`` / ``hkp.y_abs_range`` kept free at each end.
CONDYLE_MARGIN = 0.1
#: Largest ``|c / rho|`` of a crank's closure equation (1 is the edge of the workspace).
CRANK_MARGIN = 0.95
#: Largest ``cond(J_theta1)`` as a fraction of ``kinematics.COND_LIMIT``.
COND_MARGIN = 0.1
#: Largest torque as a fraction of the file's ``torque_limit``.
TORQUE_MARGIN = 0.8
#: Initial and typical amplitudes of ``X, Y, alpha, beta`` (m, rad): the variables' scale.
AMPLITUDE = np.array([0.0019, 0.0026, 0.026, 0.095])
#: Peak of the starting series' random part, as a fraction of ``AMPLITUDE``.
START_FRACTION = 0.15
#: Peak pose of the starting series' opening from home (m, rad): inside the workspace.
START_PEAK = np.array([0.003, 0.0, 0.0, 0.12])
#: The pose an excitation starts and ends at, at rest (the closed mouth).
HOME = np.zeros(4)
#: Normalisation of the incisor margin (m).
INCISOR_SCALE = 1e-3
#: What the incisor may exceed its limit by (m): at home it is on the limit, and a short
#: optimisation (the penalty is soft) may end a few micrometres above it.
INCISOR_TOLERANCE = 1e-5
#: Most harmonics of a series (each adds 8 coefficients to the optimisation).
MAX_HARMONICS = 20
#: Longest excitation (s) and most samples of the written files.
MAX_DURATION = 3600.0
MAX_SAMPLES = 10_000_000
#: Samples of one period per harmonic on which the objective and margins are evaluated.
EVAL_PER_HARMONIC = 16
#: Step of the forward differences of the outer objective (the free coefficients are O(1)).
FD_STEP = 1e-6
#: Weight of the squared margin violations against ``log cond``.
PENALTY = 1e3


@dataclass(frozen=True)
class FourierExcitation:
    """A finite Fourier series in ``X, Y, alpha, beta`` at rest at every whole period.

    Attributes:
        base_frequency: ``F`` (Hz).
        centre: ``(4,)`` ``c_j``.
        sin: ``(4, K)`` ``a_jk``.
        cos: ``(4, K)`` ``b_jk``.
    """

    base_frequency: float
    centre: np.ndarray
    sin: np.ndarray
    cos: np.ndarray

    @property
    def harmonics(self) -> int:
        """Number of harmonics ``K``."""
        return self.sin.shape[1]

    @classmethod
    def from_free(cls, base_frequency: float, x: np.ndarray, harmonics: int) -> FourierExcitation:
        """The series of the free coefficients ``x`` (scaled by ``AMPLITUDE``; module docstring).

        ``x = [a_k>=2 (4, K-1), b_k>=2 (4, K-1)]`` flattened, each divided by the
        coordinate's ``AMPLITUDE``.

        Args:
            base_frequency: the fundamental (Hz).
            x: the free coefficients ``(8 (K - 1),)``.
            harmonics: ``K``.

        Returns:
            The ``FourierExcitation`` (the first harmonic and the centre fixed so that it
            starts and ends at rest at ``HOME``).
        """
        K = harmonics
        x = np.asarray(x, float)
        s = AMPLITUDE[:, None]
        a_free = x[: 4 * (K - 1)].reshape(4, K - 1) * s
        b_free = x[4 * (K - 1) :].reshape(4, K - 1) * s
        k = np.arange(2, K + 1)
        a = np.concatenate([-(a_free @ k)[:, None], a_free], 1)
        b = np.concatenate([-(b_free @ k**2)[:, None], b_free], 1)
        return cls(float(base_frequency), HOME - b.sum(axis=1), a, b)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The series at given times (analytic derivatives).

        Args:
            t: times ``(N,)`` (s).

        Returns:
            ``q, qd, qdd``, each ``(N, 4)`` (m, rad and their rates).
        """
        w = 2 * np.pi * self.base_frequency * np.arange(1, self.harmonics + 1)
        arg = np.asarray(t, float)[:, None] * w  # (N, K)
        S, C = np.sin(arg), np.cos(arg)
        q = self.centre + S @ self.sin.T + C @ self.cos.T
        qd = (C * w) @ self.sin.T - (S * w) @ self.cos.T
        qdd = -(S * w**2) @ self.sin.T - (C * w**2) @ self.cos.T
        return q, qd, qdd

    def as_dict(self) -> dict:
        """The coefficients as lists (for the JSON report).

        Returns:
            ``base_frequency_hz``, ``centre`` (4), ``sin`` and ``cos`` (4 x K).
        """
        return {
            "base_frequency_hz": self.base_frequency,
            "centre": self.centre.tolist(),
            "sin": self.sin.tolist(),
            "cos": self.cos.tolist(),
        }


def excitation_margins(
    mech: Mechanism,
    q: ArrayLike,
    qd: ArrayLike | None = None,
    qdd: ArrayLike | None = None,
    regressor: ProjectedRegressor | None = None,
) -> dict:
    """Normalised margin violations per sample: ``<= 0`` inside the margins, ``> 0`` outside.

    Args:
        mech: the mechanism.
        q: ``(N, 4)`` poses (and ``qd``, ``qdd`` for the torque limits).
        qd: ``(N, 4)`` task rates, or None.
        qdd: ``(N, 4)`` task accelerations, or None.
        regressor: the DeNOC regressor on the samples (for the torques; computed if needed).

    Returns:
        ``name -> (N, m)`` arrays: ``condyle_x``, ``condyle_y`` (in range widths beyond the
        margin), ``crank`` (``(|c/rho| - CRANK_MARGIN) / (1 - CRANK_MARGIN)``), ``conditioning``
        (``log`` of ``cond(J_theta1)`` over its bound), ``incisor`` (height above the closed
        pose's plus the gap, over ``INCISOR_SCALE``) and, with torque limits, ``torque``
        (``|tau| / (TORQUE_MARGIN limit) - 1``).
    """
    q = np.atleast_2d(np.asarray(q, float))
    motion = kinematics.ee_motion(mech, q)
    lo, hi = mech.hkp.x_range
    ylo, yhi = mech.hkp.y_abs_range
    wx, wy = hi - lo, yhi - ylo
    cx, cy = [], []
    for T in mech.hkp.condyles:
        P = kinematics.point_position(motion, T)
        mx, my = CONDYLE_MARGIN * wx, CONDYLE_MARGIN * wy
        cx.append(np.maximum(lo + mx - P[:, 0], P[:, 0] - hi + mx) / wx)
        ay = np.abs(P[:, 1])
        cy.append(np.maximum(ylo + my - ay, ay - yhi + my) / wy)
    ck = kinematics.chain_kinematics(mech, motion, check=False)
    ratio = ck.crank_ratio  # the closure equation's c/rho
    out = {
        "condyle_x": np.column_stack(cx),
        "condyle_y": np.column_stack(cy),
        "crank": (np.abs(ratio) - CRANK_MARGIN) / (1.0 - CRANK_MARGIN),
    }
    cond = np.full(q.shape[0], np.inf)
    real = np.isfinite(ck.J_theta1).all(axis=(1, 2))  # NaN where a crank has no solution
    with np.errstate(divide="ignore"):
        sv = np.linalg.svd(ck.J_theta1[real], compute_uv=False)
        cond[real] = sv[:, 0] / sv[:, -1]
    bound = COND_MARGIN * kinematics.COND_LIMIT
    out["conditioning"] = np.where(np.isfinite(cond), np.log(cond / bound), np.inf)[:, None]
    incisor = np.asarray(mech.end_effector.incisor, float)
    z = kinematics.point_position(motion, incisor)[:, 2]
    z_closed = kinematics.point_position(kinematics.ee_motion(mech, HOME[None]), incisor)[0, 2]
    limit = z_closed + mech.end_effector.incisor_gap + INCISOR_TOLERANCE
    out["incisor"] = ((z - limit) / INCISOR_SCALE)[:, None]
    limits = mech.torque_limits
    if limits is not None and qd is not None:
        reg = regressor or denoc_regressor(mech, q, qd, qdd, check=False)
        out["torque"] = (
            np.abs(min_norm_torques(reg, mechanism_parameters(mech))) / (TORQUE_MARGIN * limits)
            - 1.0
        )
    return out


def min_norm_torques(regressor: ProjectedRegressor, pi: np.ndarray) -> np.ndarray:
    """Minimum-norm torques of a parameter vector (Eq. 38).

    Args:
        regressor: the ``ProjectedRegressor`` of the motion.
        pi: the full parameter vector ``(P,)``.

    Returns:
        ``tau = J_theta1 (J_theta1^T J_theta1)^-1 (Y pi + known)`` ``(N, 6)`` (N*m).
    """
    J = regressor.J_theta1
    rhs = regressor.predict(pi)
    x = np.linalg.solve(np.swapaxes(J, 1, 2) @ J, rhs[..., None])[..., 0]
    return np.einsum("nkj,nj->nk", J, x)


#: The optimiser aims this far (normalised) inside the margins: the penalty is soft, and the
#: check samples finer than the optimiser's grid.
SAFETY = 0.05


def _condition_numbers(base: BaseParameters, regressor, groups: int) -> np.ndarray:
    """``condition_number`` of ``groups`` equal consecutive runs of samples, ``(groups,)``.

    A QR per run (a loop: faster here than numpy's stacked QR), then one stacked SVD of the
    small triangular factors; not the Gram matrix, whose rounding ``eps cond^2`` would drown
    the differences the optimiser takes at ``cond ~ 1e7``.
    """
    A = whitened_base_regressor(base, regressor).reshape(groups, -1, base.size)
    R = np.stack([np.linalg.qr(a, mode="r") for a in A])
    sv = np.linalg.svd(R, compute_uv=False)
    with np.errstate(divide="ignore"):
        return np.where(sv[:, -1] > 0, sv[:, 0] / sv[:, -1], np.inf)


def _penalty(margins: dict) -> float:
    total = 0.0
    for v in margins.values():
        v = np.where(np.isfinite(v), v + SAFETY, 1e3)
        total += float(np.sum(np.maximum(v, 0.0) ** 2))
    return total


@dataclass(frozen=True)
class Excitation:
    """An optimised excitation.

    Attributes:
        series: the Fourier series.
        periods: whole periods in the duration.
        condition_number: of the whitened scaled base regressor on the sampled trajectory.
        initial_condition_number: of the seeded starting series (on the optimiser's grid).
        worst_margin: ``name -> largest normalised violation`` over every sample (``<= 0``).
        iterations: optimiser iterations; evaluations: objective evaluations.
    """

    series: FourierExcitation
    periods: int
    condition_number: float
    initial_condition_number: float
    worst_margin: dict
    iterations: int
    evaluations: int

    def trajectory(self, rate: float) -> Trajectory:
        """The excitation sampled from rest to rest, zero bite force.

        Args:
            rate: sampling rate (Hz).

        Returns:
            The ``Trajectory`` (source ``"excitation"``).
        """
        duration = self.periods / self.series.base_frequency
        n = int(round(duration * rate))
        t = np.linspace(0.0, duration, n + 1)
        q, qd, qdd = self.series.evaluate(t)
        return Trajectory(t, q, qd, qdd, source="excitation")


def _period_grid(frequency: float, harmonics: int) -> np.ndarray:
    n = EVAL_PER_HARMONIC * harmonics
    return np.arange(n) / (n * frequency)


def check_excitation_options(duration: float, harmonics: int, rate: float | None = None) -> None:
    """Refuse an excitation too long, with too many harmonics or too many samples.

    Checked before any work (``--duration 1e9`` would otherwise optimise, then fail to
    allocate the samples).

    Args:
        duration: s, in ``(0, MAX_DURATION]``.
        harmonics: an integer in ``[2, MAX_HARMONICS]``.
        rate: sampling rate of the written files (Hz), or None; at most ``MAX_SAMPLES``.

    Raises:
        OptionError: naming the option and its bound.
    """
    if not (np.isfinite(duration) and 0 < duration <= MAX_DURATION):
        raise OptionError(
            f"duration must be a number of seconds in (0, {MAX_DURATION:g}], got {duration!r}"
        )
    if int(harmonics) != harmonics or not 2 <= harmonics <= MAX_HARMONICS:
        raise OptionError(
            f"harmonics must be an integer from 2 (rest at both ends takes two) to "
            f"{MAX_HARMONICS}, got {harmonics!r}"
        )
    if rate is not None and duration * rate > MAX_SAMPLES:
        raise OptionError(
            f"duration {duration:g} s at {rate:g} Hz gives {duration * rate:.3g} samples, more "
            f"than {MAX_SAMPLES:.0e}: shorten the duration or lower the rate"
        )


def optimise_excitation(
    mech: Mechanism,
    base: BaseParameters,
    *,
    duration: float,
    base_frequency: float = 0.5,
    harmonics: int = 5,
    seed: int = 0,
    max_iter: int = 30,
    progress: Callable[[int, float], None] | None = None,
) -> Excitation:
    """The Fourier excitation of best conditioning inside the workspace margins.

    The base frequency is rounded so that ``duration`` holds a whole number of periods
    (at least one): ``F = round(duration F) / duration``.

    Args:
        mech: the mechanism (its torque limits, when given, bound the motion).
        base: its base parameters.
        duration: of the trajectory (s).
        base_frequency: ``F`` (Hz) before rounding.
        harmonics: ``K >= 2``.
        seed: of the random starting coefficients.
        max_iter: iterations of L-BFGS-B.
        progress: ``progress(iteration, condition_number)`` after each iteration.

    Returns:
        The ``Excitation``.

    Raises:
        OptionError: bad duration, frequency or harmonics.
        WorkspaceError: no start inside the workspace, or the result leaves it.
    """
    check_excitation_options(duration, harmonics)
    if not (np.isfinite(base_frequency) and base_frequency > 0):
        raise OptionError(f"base frequency must be positive (Hz), got {base_frequency!r}")
    harmonics = int(harmonics)
    periods = max(1, int(round(duration * base_frequency)))
    F = periods / duration
    t = _period_grid(F, harmonics)
    n_free = 8 * (harmonics - 1)

    N = t.size
    limited = mech.torque_limits is not None

    def objectives(X, feasible=None):
        """``log cond + PENALTY * penalty`` of each row of free coefficients ``X (m, n)``.

        All rows in one batch of the kinematics and the regressor (their samples stacked).
        ``feasible`` (a list) receives whether each row has crank solutions everywhere.
        """
        X = np.atleast_2d(X)
        m = X.shape[0]
        motions = [FourierExcitation.from_free(F, x, harmonics).evaluate(t) for x in X]
        q, qd, qdd = (np.concatenate([mo[k] for mo in motions]) for k in range(3))
        margins = {k: v.reshape(m, N, -1) for k, v in excitation_margins(mech, q).items()}
        pen = np.array([_penalty({k: v[i] for k, v in margins.items()}) for i in range(m)])
        # no crank solution or singular somewhere: nothing to evaluate, only the way back
        ok = np.all([np.isfinite(v).all(axis=(1, 2)) for v in margins.values()], axis=0)
        ok &= margins["crank"].max(axis=(1, 2)) < 1.0
        out = 1e3 + PENALTY * np.minimum(pen, 1e6)
        if feasible is not None:
            feasible.extend(ok.tolist())
        if not ok.any():
            return out
        rows = np.repeat(ok, N)
        reg = denoc_regressor(mech, q[rows], qd[rows], qdd[rows], w=base.w, check=False)
        good = np.isfinite(reg.Y).reshape(int(ok.sum()), -1).all(axis=1)
        if limited:
            tau = excitation_margins(mech, q[rows], qd[rows], qdd[rows], reg)["torque"]
            tau = tau.reshape(int(ok.sum()), N, -1)
            pen[ok] += [_penalty({"torque": v}) for v in tau]
        cond = np.full(int(ok.sum()), np.inf)
        if good.all():
            cond = _condition_numbers(base, reg, int(ok.sum()))
        else:  # a NaN in one motion: evaluate the others one by one
            for i in np.nonzero(good)[0]:
                sl = slice(i * N, (i + 1) * N)
                one = ProjectedRegressor(
                    reg.Y[sl], reg.known[sl], reg.J_theta1[sl], reg.theta_d[sl]
                )
                cond[i] = _condition_numbers(base, one, 1)[0]
        finite = np.isfinite(cond)
        idx = np.nonzero(ok)[0]
        out[idx[finite]] = np.log(cond[finite]) + PENALTY * pen[idx[finite]]
        return out

    def objective(x):
        return float(objectives(x)[0])

    def objective_and_gradient(x):
        # forward differences of the outer objective, all in one batch (module docstring)
        h = FD_STEP
        v = objectives(np.vstack([x, x + h * np.eye(x.size)]))
        return float(v[0]), (v[1:] - v[0]) / h

    rng = np.random.default_rng(seed)
    x0 = rng.normal(size=n_free)
    # random deviations of START_FRACTION of the typical amplitude (the rest conditions are
    # linear in the coefficients) about an opening and closing from home to START_PEAK
    dev = FourierExcitation.from_free(F, x0, harmonics)
    peak = np.abs(dev.evaluate(t)[0] - dev.centre).max(0)
    x0 *= np.tile(START_FRACTION * AMPLITUDE / peak, 2 * (harmonics - 1))
    b2 = 4 * (harmonics - 1) + np.arange(4) * (harmonics - 1)  # b_j2 in x
    x0[b2] += START_PEAK / 8.0 / AMPLITUDE  # 3 - 4 cos + cos 2: 0 at home, peak 8 b_2
    start_ok: list[bool] = []
    f0 = float(objectives(x0, start_ok)[0])
    if not start_ok[0]:
        raise WorkspaceError("excitation: the starting series leaves the workspace")
    state = {"it": 0}

    iterates = [(f0, x0)]

    def callback(xk):
        state["it"] += 1
        f = objective(xk)
        iterates.append((f, np.array(xk)))
        if progress is not None:
            progress(state["it"], float(np.exp(min(f, 700.0))))

    res = scipy.optimize.minimize(
        objective_and_gradient,
        x0,
        jac=True,
        method="L-BFGS-B",
        callback=callback,
        options={"maxiter": max_iter},
    )
    iterates.append((objective(res.x), res.x))
    q, qd, qdd = FourierExcitation.from_free(F, x0, harmonics).evaluate(t)
    cond0 = condition_number(base, denoc_regressor(mech, q, qd, qdd, w=base.w, check=False))
    # the best iterate that passes the check on every sample (the penalty is soft: an
    # unconverged iterate may still lean over a margin)
    first_error = None
    for _, x in sorted(iterates, key=lambda fx: fx[0]):
        exc = FourierExcitation.from_free(F, x, harmonics)
        try:
            return _checked(
                mech, base, Excitation(exc, periods, np.nan, cond0, {}, int(res.nit), int(res.nfev))
            )
        except WorkspaceError as exc_error:
            first_error = first_error or exc_error
    raise first_error


#: Sampling rate of the final check and condition number (Hz).
CHECK_RATE = 200.0


def _checked(mech: Mechanism, base: BaseParameters, exc: Excitation) -> Excitation:
    """The excitation with its condition number and worst margins on a fine sampling.

    Raises:
        WorkspaceError: a sample outside the workspace or its margins.
    """
    traj = exc.trajectory(CHECK_RATE)
    check_workspace(mech, traj.q, traj.t, "excitation")
    reg = denoc_regressor(mech, traj.q, traj.qd, traj.qdd, w=base.w)
    margins = excitation_margins(mech, traj.q, traj.qd, traj.qdd, reg)
    worst = {k: float(np.max(v)) for k, v in margins.items()}
    bad = [k for k, v in worst.items() if v > 0.0]
    if bad:
        raise WorkspaceError(
            f"excitation: the optimised series violates the {bad[0]} margin "
            f"(normalised {worst[bad[0]]:.3g} > 0); try fewer harmonics or a lower frequency"
        )
    return Excitation(
        exc.series,
        exc.periods,
        condition_number(base, reg),
        exc.initial_condition_number,
        worst,
        exc.iterations,
        exc.evaluations,
    )
