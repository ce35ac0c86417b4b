"""The public entry point ``rp.inverse_dynamics`` and its ``Solution``."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import kinematics, physical
from .distribution import check_feasible
from .errors import (
    DistributionError,
    ImplausibleResultError,
    NearSingularWarning,
    OptionError,
    RapmError,
    SampleError,
)
from .mechanism import Mechanism
from .methods import METHODS, MethodResult
from .sanity import SANITY_FACTOR, first_beyond, scale_weight, static_scales
from .trajectory import Trajectory
from .validation import check_choice, check_distribution, check_positive_int, check_sanity_factor

__all__ = ["DEFAULT_CHUNK", "METHODS", "Solution", "check_sanity", "inverse_dynamics"]
#: Samples per chunk: bounds the memory of long trajectories (a few hundred MB at most).
DEFAULT_CHUNK = 2000


@dataclass(frozen=True)
class Solution:
    """Inverse-dynamics result on a trajectory (chain order of the mechanism file)."""

    method: str
    counterpart: bool
    t: np.ndarray  # (N,)
    tau: np.ndarray  # (N, 6) N*m
    hkp_force: np.ndarray | None  # (N, 2) N, left/right, positive along +n (None for the 6RSS)
    theta: np.ndarray  # (N, 6) rad
    theta_d: np.ndarray
    theta_dd: np.ndarray
    elapsed: float  # s spent in the solve
    loop_forces: np.ndarray | None = (
        None  # (N, 6, 3) N: force of coupler i on the end effector at M_i, in {S}
    )
    chain_names: tuple[str, ...] = ()
    extras: dict = field(default_factory=dict, repr=False)
    #: (N, 6) N*m: the motor friction part of ``tau`` (``b theta_d + c tanh(theta_d / w)``, issue
    #: 16); zeros without friction. ``tau - tau_friction`` are the torques the chains receive.
    tau_friction: np.ndarray | None = None
    #: (6,) N*m: the torque limits the answer is checked against (``--torque-limit`` or the
    #: mechanism file's ``torque_limit``), None without limits.
    torque_limit: np.ndarray | None = None

    @property
    def F(self) -> float:
        """Eq. (39): the mean over samples of ``||tau||_2``."""
        return float(np.mean(np.linalg.norm(self.tau, axis=1)))

    @property
    def n_samples(self) -> int:
        """Number of trajectory samples ``N``."""
        return self.t.shape[0]

    def physical_issues(self) -> dict:
        """Where the answer is not physical (``rapm_pin.physical.issues``).

        Returns:
            ``hkp_tension`` (``{"samples", "first_t", "min_force"}``, None for the 6RSS),
            ``torque_limit_exceeded`` (``{"samples", "first_t", "max_abs_torque", "limit"}``,
            None without ``torque_limit``) and ``fallback_samples``; ``samples == 0`` means
            none.
        """
        return physical.issues(self, self.torque_limit)

    def physical_warnings(self) -> list[str]:
        """``physical_issues`` as one line of text per problem (empty when physical).

        Returns:
            The lines (``rapm_pin.physical.warning_lines``).
        """
        return physical.warning_lines(
            self.physical_issues(), self.n_samples, self.extras.get("distribution", "min-norm")
        )


def task_motion_6d(mech: Mechanism, traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 6-D motion ``x6, x6_d, x6_dd`` of the RAPM (Eq. 5 and its derivatives).

    The 6RSS counterpart follows this motion.

    Args:
        mech: the mechanism (its HKP planes give the parasitic motions ``Z``, ``gamma``).
        traj: the task trajectory ``q_EE`` (Eq. 6).

    Returns:
        ``x6, x6_d, x6_dd``, each ``(N, 6)`` ``[X, Y, Z, alpha, beta, gamma]`` (m, rad) and its
        first and second time derivatives.
    """
    N = traj.n_samples
    out = tuple(np.empty((N, 6)) for _ in range(3))
    for a in range(0, N, DEFAULT_CHUNK):  # chunks bound the memory of long runs
        b = a + DEFAULT_CHUNK
        m = kinematics.ee_motion(mech, traj.q[a:b], traj.qd[a:b], traj.qdd[a:b])
        for whole, part in zip(out, (m.x6, m.x6_d, m.x6_dd)):
            whole[a:b] = part
    return out


#: The kinds of solve whose kernels this process has loaded: (method, counterpart,
#: distribution, distribution solver, curved HKPs, friction).
_LOADED: set[tuple] = set()


def inverse_dynamics(
    mech: Mechanism,
    traj: Trajectory,
    method: str = "denoc",
    *,
    counterpart: bool = False,
    chunk_size: int = DEFAULT_CHUNK,
    progress: Callable[[int, int], None] | None = None,
    check: bool = True,
    allow_near_singular: bool = False,
    distribution: str = "min-norm",
    distribution_options: dict | None = None,
    sanity_factor: float | None = SANITY_FACTOR,
) -> Solution:
    """Actuator torques (and HKP normal forces) of ``mech`` along ``traj``.

    ``method``: a name of the registry ``rapm_pin.methods.METHODS`` (``"denoc"``, the paper's
    joint-space DeNOC; ``"lagrange"``, task-space Lagrange; ``"pinocchio"``, URDF tree +
    Pinocchio constraint models). ``counterpart=True`` solves the 6RSS without HKPs on the same
    6-D motion. Samples are processed in chunks of ``chunk_size`` by the method's chunk solver
    (built once, ``Method.prepare``); ``progress(done, total)`` is called after each chunk.
    Workspace problems raise ``WorkspaceError`` naming the first bad sample and its time;
    ``allow_near_singular`` turns the near-singular condition-number error into a
    ``NearSingularWarning`` listing the samples.

    ``distribution`` picks the torques among the redundant family (``rapm_pin.distribution``:
    ``min-norm`` (default, Eq. 38), ``weighted``, ``min-max``, ``bounded``, ``compressive-hkp``,
    ``min-hkp-load``); ``distribution_options`` holds ``weights``, ``torque_limit`` (default: the
    mechanism file's), ``margin``, ``fallback`` and ``solver``. HKP and loop forces follow the
    chosen torques, from the asked method's own model.

    With friction in the mechanism file (``hkp.friction``, the chains' ``viscous_friction`` and
    ``coulomb_friction``; issue 16, ``rapm_pin.friction``) ``sol.tau`` are the torques the motors
    deliver and ``sol.tau_friction`` their motor friction part; every distribution is solved
    exactly over the sign quadrants of the normal forces, by every method.

    ``sanity_factor`` bounds the result (``rapm_pin.sanity``): a torque beyond ``sanity_factor *
    tau_s`` or an HKP force beyond ``sanity_factor * F_s`` raises ``ImplausibleResultError``
    naming the sample (``None`` or ``inf``: no bound).

    Args:
        mech: the mechanism (``rapm_pin.load_mechanism``).
        traj: the task trajectory: ``N`` samples of ``q_EE = [X, Y, alpha, beta]`` (m, rad;
            Eq. 6), its rates and accelerations, and the bite force ``(N, 3)`` (N).
        method: a name of ``rapm_pin.methods.METHODS``.
        counterpart: solve the 6RSS counterpart on the RAPM's 6-D motion (no HKPs).
        chunk_size: samples per call of the method's chunk solver.
        progress: ``progress(done, total)`` after each chunk, or None.
        check: run the workspace checks (reach, conditioning, ...).
        allow_near_singular: warn instead of raising at near-singular samples.
        distribution: a strategy of ``rapm_pin.distribution.STRATEGIES``.
        distribution_options: ``weights``, ``torque_limit``, ``margin``, ``fallback``,
            ``solver`` (``rapm_pin.validation.check_distribution``).
        sanity_factor: bound of the result in static scales, or None/``inf``.

    Returns:
        The ``Solution``: ``tau (N, 6)`` (N*m), ``hkp_force (N, 2)`` (N; None for the 6RSS),
        crank angles, rates and accelerations ``(N, 6)``, ``loop_forces (N, 6, 3)`` (N) when
        the method computes them, ``tau_friction``, the solve time and, for a distribution
        other than ``min-norm``, its ``z`` and ``infeasible`` samples in ``extras``.

    Raises:
        OptionError: an unknown method or distribution, bad options, a non-positive chunk size,
            friction with solver "library".
        WorkspaceError: a pose outside the workspace (``ImplausibleResultError``: an absurd result).
        DistributionError: the distribution is infeasible at some samples (without
            ``fallback``).
        TrajectoryError: raised when ``traj`` was built.

    Warns:
        NearSingularWarning: near-singular samples (``allow_near_singular=True``), with their
            indices in the whole trajectory.
    """
    if not isinstance(mech, Mechanism):
        raise OptionError(
            f"mech must be a Mechanism (rapm_pin.load_mechanism), got {type(mech).__name__}"
        )
    if not isinstance(traj, Trajectory):
        raise OptionError(
            f"traj must be a Trajectory (rapm_pin.Trajectory, read_trajectory_csv), "
            f"got {type(traj).__name__}"
        )
    check_choice("method", method, METHODS)
    chunk_size = check_positive_int("chunk_size", chunk_size)
    sanity_factor = check_sanity_factor(sanity_factor)
    bound = np.inf if sanity_factor is None else sanity_factor
    options = check_distribution(
        distribution,
        distribution_options,
        counterpart=counterpart,
        n_chains=mech.n_chains,
        mechanism_limits=mech.torque_limits,
    )
    _check_friction_solver(mech, options)
    keywords = dict(
        counterpart=counterpart,
        distribution=distribution,
        weights=options.get("weights"),
        torque_limit=options.get("torque_limit"),
        margin=float(options.get("margin", 0.0)),
        solver=options.get("solver", "exact"),
    )
    fallback = bool(options.get("fallback", False))
    N = traj.n_samples
    if counterpart:
        x, xd, xdd = task_motion_6d(mech, traj)
    else:
        x, xd, xdd = traj.q, traj.qd, traj.qdd
    f = traj.bite_force
    solve_chunk = METHODS[method].prepare(mech)
    # one sample first: loading (or, on a fresh install, compiling) the kernels of the solve and
    # of the sanity bound is not part of the solve's time (Table 1 compares those times); once
    # per kind of solve and process (on the chew it cost 0.12-0.15 rnea units a sample on the
    # Pinocchio method, 0.01 on the DeNOC)
    loaded = (
        method,
        counterpart,
        distribution,
        keywords["solver"],
        mech.hkp.curved,
        mech.has_friction,
    )
    if loaded not in _LOADED:
        try:
            r = solve_chunk(x[:1], xd[:1], xdd[:1], f[:1], check=False, **keywords)
            check_sanity(mech, r.tau, r.hkp_force, f[:1], bound)
            _LOADED.add(loaded)
        except RapmError:
            pass  # a bad first sample: the chunk loop raises it with its index and time

    def solve_checked(a: int, b: int) -> MethodResult:
        """Samples ``a:b`` solved and checked; errors name the earliest bad sample of them."""
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", NearSingularWarning)
                r = solve_chunk(
                    x[a:b],
                    xd[a:b],
                    xdd[a:b],
                    f[a:b],
                    check=check,
                    allow_near_singular=allow_near_singular,
                    **keywords,
                )
        except SampleError as exc:
            if exc.sample:  # an absurd or infeasible result before it is the earlier error
                solve_checked(a, a + exc.sample)
            raise
        _rewarn(caught, a)
        if r.infeasible is not None:
            check_feasible(distribution, r.infeasible, fallback)
        check_sanity(mech, r.tau, r.hkp_force, f[a:b], bound)  # always: NaN is never valid
        return r

    # the results go into arrays of the whole trajectory as each chunk is solved; the chunk's
    # intermediates (its chain kinematics, ~1.6 kB a sample) are dropped with it (issue 24)
    results: dict[str, np.ndarray | None] = {}
    start = time.perf_counter()
    for a in range(0, N, chunk_size):
        b = min(N, a + chunk_size)
        try:
            r = solve_checked(a, b)
        except (SampleError, DistributionError) as exc:
            # the chunk's errors number samples from 0: shifted once, here
            raise exc.shifted(a).with_time(traj.t) from None
        if not results:
            results = {
                name: None if v is None else np.empty((N,) + v.shape[1:], v.dtype)
                for name in _RESULT_FIELDS
                for v in [getattr(r, name)]
            }
        for name, whole in results.items():
            if whole is not None:
                whole[a:b] = getattr(r, name)
        del r
        if progress is not None:
            progress(b, N)
    elapsed = time.perf_counter() - start

    def cat(name: str):
        return results.get(name)

    extras = {}
    if distribution != "min-norm":
        extras = {
            "distribution": distribution,
            "z": cat("z"),
            "infeasible": cat("infeasible"),
            "options": options,
        }
    return Solution(
        method=method,
        counterpart=counterpart,
        t=traj.t,
        tau=cat("tau"),
        hkp_force=cat("hkp_force"),
        theta=cat("theta"),
        theta_d=cat("theta_d"),
        theta_dd=cat("theta_dd"),
        elapsed=elapsed,
        loop_forces=cat("loop_forces"),
        chain_names=mech.chain_names,
        extras=extras,
        tau_friction=cat("tau_friction"),
        torque_limit=(
            np.asarray(options["torque_limit"], float)
            if options.get("torque_limit") is not None
            else mech.torque_limits
        ),
    )


#: The fields of a chunk's ``MethodResult`` that the ``Solution`` keeps.
_RESULT_FIELDS = (
    "tau",
    "hkp_force",
    "theta",
    "theta_d",
    "theta_dd",
    "loop_forces",
    "tau_friction",
    "z",
    "infeasible",
)


def _rewarn(caught: list, offset: int) -> None:
    """Emit the chunk's warnings again, ``NearSingularWarning`` with global sample indices."""
    for w in caught:
        message = w.message
        if isinstance(message, NearSingularWarning):
            message = message.shifted(offset)
        warnings.warn_explicit(message, w.category, w.filename, w.lineno, source=w.source)


def _check_friction_solver(mech: Mechanism, options: dict) -> None:
    """With friction, refuse ``solver="library"``: only the exact quadrant search is built."""
    if not mech.has_friction:
        return
    if options.get("solver", "exact") != "exact":
        raise OptionError(
            f"distribution option solver={options['solver']!r}: with friction the distributions "
            f"are solved by the exact quadrant enumeration only (solver 'exact')"
        )


def check_sanity(
    mech: Mechanism,
    tau: np.ndarray,
    hkp_force: np.ndarray | None,
    bite_force: np.ndarray,
    factor: float = SANITY_FACTOR,
) -> None:
    """Raise ``ImplausibleResultError`` at the first sample beyond ``factor`` static scales.

    A NaN or infinite torque or HKP force is beyond any bound (``nan > factor`` is False, so the
    comparison is written the other way round).

    Args:
        mech: the mechanism (its static scales, ``rapm_pin.sanity.static_scales``).
        tau: ``(n, 6)`` torques (N*m).
        hkp_force: ``(n, 2)`` HKP normal forces (N), or None (6RSS).
        bite_force: ``(n, 3)`` bite force (N).
        factor: the bound, in static scales (``inf``: only non-finite results are refused).

    Raises:
        ImplausibleResultError: naming the sample by its row (``"sample n: "``; the chunk loop
            shifts it and adds its time).
    """
    f = np.atleast_2d(np.asarray(bite_force, float))
    if (
        isinstance(tau, np.ndarray)
        and tau.dtype == np.float64
        and tau.ndim == 2
        and f.shape[0] in (1, tau.shape[0])
        and (hkp_force is None or np.shape(hkp_force) == (tau.shape[0], 2))
    ):  # the compiled test first: the numpy path below only for a message
        hkp = np.empty((0, 2)) if hkp_force is None else np.asarray(hkp_force, float)
        contiguous = (np.ascontiguousarray(a) for a in (tau, hkp, f))
        weight, radius = scale_weight(mech), float(np.max(mech.crank_radius))
        if first_beyond(weight, radius, *contiguous, float(factor)) < 0:
            return
    tau_s, F_s = static_scales(mech, bite_force)
    finite = np.all(np.isfinite(tau), axis=1)
    ratio = np.max(np.abs(tau), axis=1) / tau_s
    hkp_ratio = np.zeros_like(ratio)
    if hkp_force is not None:
        finite &= np.all(np.isfinite(hkp_force), axis=1)
        hkp_ratio = np.max(np.abs(hkp_force), axis=1) / F_s
    bad = ~finite | ~(ratio <= factor) | ~(hkp_ratio <= factor)
    if not np.any(bad):
        return
    n = int(np.argmax(bad))
    if not finite[n]:
        forces = "" if hkp_force is None else f", N = {np.asarray(hkp_force[n]).tolist()}"
        raise ImplausibleResultError(
            f"sample {n}: the result is not finite (tau = {np.asarray(tau[n]).tolist()}"
            f"{forces}): look for extreme weights or options, or a degenerate state",
            n,
        )
    if not ratio[n] <= factor:
        what = f"|tau| = {np.max(np.abs(tau[n])):.4g} N*m is {ratio[n]:.3g} times"
    else:
        what = f"|N| = {np.max(np.abs(hkp_force[n])):.4g} N is {hkp_ratio[n]:.3g} times"
    raise ImplausibleResultError(
        f"sample {n}: {what} the static scale "
        f"(bound {factor:g}, rapm_pin.sanity): "
        f"look for near-duplicate time stamps, a jump in the path or wrong units "
        f"(sanity_factor / --sanity-factor raises the bound)",
        n,
    )
