"""The public entry point ``rp.inverse_dynamics`` and its ``Solution``."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import kinematics
from .errors import ImplausibleResultError, OptionError, WorkspaceError
from .mechanism import Mechanism
from .sanity import SANITY_FACTOR, static_scales
from .trajectory import Trajectory
from .validation import check_choice, check_distribution, check_positive_int, check_sanity_factor

#: The inverse-dynamics methods, name -> one-line description: the one list that the CLI's
#: ``--method`` choices, ``rapm demo`` and ``--check-methods`` read (iterating gives the names).
METHODS: dict[str, str] = {
    "denoc": "the paper's joint-space DeNOC (Eqs. 21-38)",
    "lagrange": "Lagrange's equations in the task coordinates (an independent derivation)",
    "pinocchio": "the URDF tree in Pinocchio with loop-closure and HKP-plane constraints",
}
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

    @property
    def F(self) -> float:
        """Eq. (39): the mean over samples of ``||tau||_2``."""
        return float(np.mean(np.linalg.norm(self.tau, axis=1)))

    @property
    def n_samples(self) -> int:
        """Number of trajectory samples ``N``."""
        return self.t.shape[0]


def task_motion_6d(mech: Mechanism, traj: Trajectory):
    """The 6-D motion ``x6, x6_d, x6_dd`` of the RAPM (Eq. 5 and its derivatives).

    The 6RSS counterpart follows this motion.
    """
    parts = []
    for a in range(0, traj.n_samples, DEFAULT_CHUNK):  # chunks bound the memory of long runs
        b = a + DEFAULT_CHUNK
        m = kinematics.ee_motion(mech, traj.q[a:b], traj.qd[a:b], traj.qdd[a:b])
        parts.append((m.x6, m.x6_d, m.x6_dd))
    return tuple(np.concatenate(p) for p in zip(*parts))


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

    ``method``: ``"denoc"`` (the paper's joint-space DeNOC), ``"lagrange"`` (task-space Lagrange)
    or ``"pinocchio"`` (URDF tree + Pinocchio constraint models). ``counterpart=True`` solves the
    6RSS without HKPs on the same 6-D motion. Samples are processed in chunks of ``chunk_size``;
    ``progress(done, total)`` is called after each chunk. Workspace problems raise
    ``WorkspaceError`` naming the first bad sample and its time; ``allow_near_singular`` turns
    the near-singular condition-number error into a ``NearSingularWarning`` listing the samples.

    ``distribution`` picks the torques among the redundant family (``rapm_pin.distribution``:
    ``min-norm`` (default, Eq. 38), ``weighted``, ``min-max``, ``bounded``, ``compressive-hkp``,
    ``min-hkp-load``); ``distribution_options`` holds ``weights``, ``torque_limit`` (default: the
    mechanism file's), ``margin`` and ``fallback``. HKP and loop forces follow the chosen torques.

    With friction in the mechanism file (``hkp.friction``, the chains' ``viscous_friction`` and
    ``coulomb_friction``; issue 16, ``rapm_pin.friction``) ``sol.tau`` are the torques the motors
    deliver and ``sol.tau_friction`` their motor friction part; every distribution is solved
    exactly over the sign quadrants of the normal forces, by every method.

    ``sanity_factor`` bounds the result (``rapm_pin.sanity``): a torque beyond ``sanity_factor *
    tau_s`` or an HKP force beyond ``sanity_factor * F_s`` raises ``ImplausibleResultError``
    naming the sample (``None`` or ``inf``: no bound).

    Raises:
        OptionError: an unknown method or distribution, bad options, a non-positive chunk size,
            friction with solver "library".
        WorkspaceError: a pose outside the workspace (``ImplausibleResultError``: an absurd result).
        TrajectoryError: raised when ``traj`` was built.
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
    options = check_distribution(
        distribution,
        distribution_options,
        counterpart=counterpart,
        n_chains=mech.n_chains,
        mechanism_limits=mech.torque_limits,
    )
    _check_friction_support(mech, method, options)
    # with friction every strategy is solved exactly over the sign quadrants by the solvers
    searched = mech.has_friction
    friction_kw: dict = {}
    if searched and distribution == "weighted":
        from .distribution import _weight_matrix

        friction_kw["weights"] = _weight_matrix(options.get("weights"))
    elif searched and distribution != "min-norm":
        friction_kw.update(
            distribution=distribution,
            torque_limit=options.get("torque_limit"),
            margin=float(options.get("margin", 0.0)),
        )
    N = traj.n_samples
    if counterpart:
        x, xd, xdd = task_motion_6d(mech, traj)
    else:
        x, xd, xdd = traj.q, traj.qd, traj.qdd
    f = traj.bite_force
    keys = ("tau", "hkp", "theta", "theta_d", "theta_dd", "loop", "z", "flag", "tau_friction")
    parts: dict[str, list] = {k: [] for k in keys}
    solver = _solver(mech, method)
    # one sample first: loading the compiled kernels from numba's cache (about 0.3 s in a new
    # process) is not part of the solve's time (Table 1 compares those times)
    solver(x[:1], xd[:1], xdd[:1], f[:1], counterpart=counterpart, check=False, **friction_kw)
    start = time.perf_counter()
    for a in range(0, N, chunk_size):
        b = min(N, a + chunk_size)
        try:
            out = solver(
                x[a:b],
                xd[a:b],
                xdd[a:b],
                f[a:b],
                counterpart=counterpart,
                sample_offset=a,
                check=check,
                allow_near_singular=allow_near_singular,
                **friction_kw,
            )
        except WorkspaceError as exc:
            raise exc.with_time(traj.t) from None
        if out.get("tau_friction") is None:
            out["tau_friction"] = np.zeros_like(out["tau"])
        if out.get("flag") is not None:
            from .distribution import _check_feasible

            _check_feasible(
                distribution, out["flag"], bool(options.get("fallback", False)), traj.t[a:b], a
            )
        if distribution != "min-norm" and not searched:
            out.update(
                _distribute(
                    mech, distribution, options, out, x[a:b], xd[a:b], xdd[a:b], traj.t[a:b], a
                )
            )
        if sanity_factor is not None:
            check_sanity(mech, out["tau"], out.get("hkp"), f[a:b], traj.t, sanity_factor, a)
        for k in parts:
            parts[k].append(out.get(k))
        if progress is not None:
            progress(b, N)
    elapsed = time.perf_counter() - start

    def cat(k):
        return None if parts[k][0] is None else np.concatenate(parts[k])

    extras = {}
    if distribution != "min-norm":
        extras = {
            "distribution": distribution,
            "z": cat("z"),
            "infeasible": cat("flag"),
            "options": options,
        }
    return Solution(
        method=method,
        counterpart=counterpart,
        t=traj.t,
        tau=cat("tau"),
        hkp_force=cat("hkp"),
        theta=cat("theta"),
        theta_d=cat("theta_d"),
        theta_dd=cat("theta_dd"),
        elapsed=elapsed,
        loop_forces=cat("loop"),
        chain_names=mech.chain_names,
        extras=extras,
        tau_friction=cat("tau_friction"),
    )


def _check_friction_support(mech: Mechanism, method: str, options: dict) -> None:
    """Refuse the methods and options the friction model (issue 16) is not built in yet."""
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
    t: np.ndarray,
    factor: float = SANITY_FACTOR,
    sample_offset: int = 0,
) -> None:
    """Raise ``ImplausibleResultError`` at the first sample beyond ``factor`` static scales.

    Args:
        mech: the mechanism (its static scales, ``rapm_pin.sanity.static_scales``).
        tau: ``(n, 6)`` torques (N*m) of samples ``sample_offset ...``.
        hkp_force: ``(n, 2)`` HKP normal forces (N), or None (6RSS).
        bite_force: ``(n, 3)`` bite force (N).
        t: ``(N,)`` times of the whole trajectory (for the message).
        factor: the bound, in static scales.
        sample_offset: index of the first row.
    """
    tau_s, F_s = static_scales(mech, bite_force)
    ratio = np.max(np.abs(tau), axis=1) / tau_s
    hkp_ratio = np.zeros_like(ratio)
    if hkp_force is not None:
        hkp_ratio = np.max(np.abs(hkp_force), axis=1) / F_s
    bad = (ratio > factor) | (hkp_ratio > factor)
    if not np.any(bad):
        return
    n = int(np.argmax(bad))
    k = n + sample_offset
    if ratio[n] > factor:
        what = f"|tau| = {np.max(np.abs(tau[n])):.4g} N*m is {ratio[n]:.3g} times"
    else:
        what = f"|N| = {np.max(np.abs(hkp_force[n])):.4g} N is {hkp_ratio[n]:.3g} times"
    raise ImplausibleResultError(
        f"sample {k} (t = {float(t[k]):.6g} s): {what} the static scale "
        f"(bound {factor:g}, rapm_pin.sanity): "
        f"look for near-duplicate time stamps, a jump in the path or wrong units "
        f"(sanity_factor / --sanity-factor raises the bound)",
        k,
    )


def _distribute(mech, strategy, options, out, x, xd, xdd, t, offset) -> dict:
    """Re-distribute the minimum-norm torques of one chunk; HKP and loop forces follow."""
    from . import denoc
    from .distribution import distribute, null_space_basis

    ck = out.get("ck") or kinematics.chain_kinematics(
        mech, kinematics.ee_motion(mech, x, xd, xdd), check=False
    )
    N2 = null_space_basis(ck.J_theta1)
    d = distribute(
        strategy,
        out["tau"],
        out["hkp"],
        N2,
        denoc.hkp_sensitivity(mech, ck, N2),
        t=t,
        sample_offset=offset,
        **options,
    )
    res = {"tau": d.tau, "hkp": d.hkp_force, "z": d.z, "flag": d.infeasible}
    if out.get("loop") is not None:
        res["loop"] = denoc.loop_forces(mech, ck, d.tau)
    return res


def _solver(mech: Mechanism, method: str):
    if method == "denoc":
        from . import denoc

        def run(x, xd, xdd, f, **kw):
            r = denoc.solve(mech, x, xd, xdd, f, **kw)
            ck = r.chains
            return dict(
                tau=r.tau,
                hkp=r.hkp_force,
                theta=ck.theta,
                theta_d=ck.theta_d,
                theta_dd=ck.theta_dd,
                ck=ck,
                tau_friction=r.tau_friction,
                flag=r.infeasible if "distribution" in kw else None,
            )

        return run
    if method == "lagrange":
        from . import lagrange

        def run(x, xd, xdd, f, **kw):
            r = lagrange.solve(mech, x, xd, xdd, f, **kw)
            # the Lagrangian model works with velocities only; crank accelerations from Eq. (25)
            ck = r.chains
            m = kinematics.ee_motion(mech, x, xd, xdd, six_dof=kw["counterpart"])
            theta_dd = np.einsum("nkj,nj->nk", ck.J_theta1, np.asarray(xdd)) + np.einsum(
                "nkj,nj->nk",
                kinematics.J_theta1_dot(mech, kinematics.chain_kinematics(mech, m, check=False)),
                np.asarray(xd),
            )
            return dict(
                tau=r.tau,
                hkp=r.hkp_force,
                theta=ck.theta,
                theta_d=ck.theta_d,
                theta_dd=theta_dd,
                tau_friction=r.tau_friction,
                flag=r.infeasible if "distribution" in kw else None,
            )

        return run
    from .pinocchio_model import PinocchioRAPM

    model = PinocchioRAPM.from_mechanism(mech)

    def run(x, xd, xdd, f, **kw):
        r = model.inverse_dynamics(x, xd, xdd, f, **kw)
        return dict(
            tau=r.tau,
            hkp=r.hkp_force,
            theta=r.theta,
            theta_d=r.theta_d,
            theta_dd=r.theta_dd,
            loop=r.loop_forces,
            tau_friction=r.tau_friction,
            flag=r.infeasible if "distribution" in kw else None,
        )

    return run
