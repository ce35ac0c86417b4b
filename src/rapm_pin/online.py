"""Single-sample inverse dynamics for a controller: encoder state in, torques and HKP forces out.

``OnlineInverseDynamics`` runs one compiled kernel per call (``kernels.online``): warm-started
forward kinematics from the crank angles, the task rates from ``theta_d = J_theta1 qd`` and
``theta_dd = J_theta1 qdd + J_theta1_dot qd`` (Eq. 25 and its derivative, least squares: six
equations, four unknowns), the workspace and conditioning checks, the DeNOC (Eq. 38) and the HKP
forces, all in preallocated arrays. The kernels are compiled (or loaded from numba's cache) at
construction (``warmup``), so a control loop never meets a JIT compile.

Two calls:

- ``compute(theta, theta_d, theta_dd, bite, tau_out, hkp_out) -> status`` writes into the given
  arrays and never raises: it returns a ``Status`` code. Every array is checked per call
  (shape, dtype, layout, writability, finite values; docs/realtime.md): an input that is not
  the one warmed signature (float64, C-contiguous, writable, 1-D) is copied into a
  preallocated buffer first, so the compiled call never meets a new signature (no JIT compile
  in the loop), and a bad reading returns a status and keeps the warm start;
- ``solve(...)`` / ``__call__(...)`` return an ``OnlineResult`` and raise the same
  ``WorkspaceError`` as the batch path (``rapm_pin.denoc.solve``) on a bad state.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import IntEnum

import numba
import numpy as np
from numpy.typing import ArrayLike

from . import denoc, kinematics
from .distribution import STRATEGIES, check_feasible, strategy_limits, weight_matrix
from .errors import OptionError, WorkspaceError
from .kernels import online as kernel
from .kernels.params import pack
from .mechanism import Mechanism
from .sanity import SANITY_FACTOR, static_scales
from .validation import check_distribution, check_positive_int, check_sanity_factor


class Status(IntEnum):
    """Result of ``OnlineInverseDynamics.compute`` (0 is success)."""

    OK = kernel.OK
    #: a coupler cannot reach its crank circle (no real crank solution)
    NO_CRANK_SOLUTION = kernel.NO_CRANK_SOLUTION
    #: a condyle is outside ``hkp.x_range`` / ``hkp.y_abs_range``
    CONDYLE_OUT_OF_RANGE = kernel.CONDYLE_OUT_OF_RANGE
    #: a coupler in the plane of its crank shaft (``theta_d`` unbounded)
    DEAD_POINT = kernel.DEAD_POINT
    #: a coupler along the first universal-joint axis of the URDF tree
    UJOINT_LOCK = kernel.UJOINT_LOCK
    #: ``cond(J_theta1) >= COND_LIMIT`` (or singular)
    NEAR_SINGULAR = kernel.NEAR_SINGULAR
    #: the forward kinematics did not converge or leaves a loop residual above its limit
    FK_NOT_CONVERGED = kernel.FK_NOT_CONVERGED
    #: a torque or HKP force beyond ``SANITY_FACTOR`` times the static scale (``rapm_pin.sanity``)
    BEYOND_SANITY_BOUND = kernel.BEYOND_SANITY_BOUND
    #: the distribution chosen at construction has no solution at this state
    INFEASIBLE_DISTRIBUTION = kernel.INFEASIBLE_DISTRIBUTION
    #: a NaN or an infinity in an input (or in the warm start ``q``); the warm start is kept
    NON_FINITE_INPUT = kernel.NON_FINITE_INPUT
    #: an input of the wrong shape, or not real numbers
    INVALID_INPUT = kernel.INVALID_INPUT
    #: an output that is not a writable float64 array of its shape (``(6,)``, ``(2,)``, ``(4,)``)
    INVALID_OUTPUT = kernel.INVALID_OUTPUT
    #: no regular solution ``Z, gamma`` of the HKP surface equations on second-order surfaces
    #: (Newton did not converge or ``dF/d(Z, gamma)`` is singular) at the pose or at an iterate
    #: of the forward kinematics; the warm start is kept
    PARASITIC_SOLVE_FAILED = kernel.PARASITIC_SOLVE_FAILED


_F64 = np.dtype(np.float64)
#: ``ndarray.flags.num`` bits of the compiled signature: NPY_ARRAY_C_CONTIGUOUS (0x1),
#: NPY_ARRAY_ALIGNED (0x100) and NPY_ARRAY_WRITEABLE (0x400), tested at once
_SIGNATURE_FLAGS = 0x1 | 0x100 | 0x400


def _warmed(a) -> bool:
    """True when ``a`` has the compiled call's one signature (float64, C-contiguous, 1-D)."""
    return (
        type(a) is np.ndarray
        and a.dtype == _F64
        and a.ndim == 1
        and a.flags.num & _SIGNATURE_FLAGS == _SIGNATURE_FLAGS
    )


def _to_buffer(a, buf: np.ndarray) -> bool:
    """Copy ``a`` (any array-like of real numbers of ``buf``'s shape) into ``buf``."""
    if type(a) is np.ndarray and a.dtype == _F64 and a.shape == buf.shape:
        buf[:] = a  # e.g. a read-only row of a trajectory's arrays
        return True
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError):
        return False
    if arr.dtype.kind not in "iuf" or arr.shape != buf.shape:
        return False
    buf[:] = arr
    return True


def _output_ok(a, n: int) -> bool:
    """True when ``a`` can receive the result: a writable float64 array of shape ``(n,)``."""
    return isinstance(a, np.ndarray) and a.dtype == _F64 and a.shape == (n,) and a.flags.writeable


def _compiled_function(dispatcher, args: tuple):
    """The machine code numba compiled for exactly the types of ``args``, or the dispatcher.

    Calling it skips numba's type dispatch (the typing of each argument, ~0.5 us a call for
    the online call's 8 arguments), so it must only ever get arguments of those types: the
    online call passes its own buffers or arrays checked by ``_warmed``.

    Args:
        dispatcher: an ``@njit`` function, already compiled for these argument types.
        args: example arguments.

    Returns:
        The compiled entry point (a C function), or ``dispatcher`` when it holds no
        compilation for these types (or numba's internals differ).
    """
    try:
        return dispatcher.overloads[tuple(numba.typeof(a) for a in args)].entry_point
    except (AttributeError, KeyError):
        return dispatcher


def _vector(what: str, value, n: int) -> np.ndarray:
    """``value`` as ``n`` finite floats (C-contiguous), or ``OptionError`` naming ``what``."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"{what} must be {n} numbers, got {value!r}") from None
    if a.shape != (n,):
        raise OptionError(f"{what} must have shape ({n},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise OptionError(f"{what} must be finite, got {a.tolist()}")
    return a


def _positive(what: str, value, *, allow_inf: bool = False) -> float:
    """``value`` as a float > 0 (finite unless ``allow_inf``), or ``OptionError``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{what} must be a number > 0, got {value!r}") from None
    if isinstance(value, bool) or not v > 0 or (math.isinf(v) and not allow_inf):
        kind = "a number" if allow_inf else "a finite number"
        raise OptionError(f"{what} must be {kind} > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class OnlineResult:
    """One call's result (``OnlineInverseDynamics.solve``).

    Attributes:
        tau: ``(6,)`` crank torques (N*m).
        hkp_force: ``(2,)`` HKP normal forces (N).
        q: ``(4,)`` the task pose it was computed at (m, rad).
        qd: ``(4,)`` its rate.
        qdd: ``(4,)`` its acceleration.
        tau_friction: ``(6,)`` the motor friction part of ``tau`` (N*m, issue 16); zeros
            without friction.
    """

    tau: np.ndarray
    hkp_force: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau_friction: np.ndarray | None = None


class OnlineInverseDynamics:
    """Joint-space inverse dynamics one state at a time (the paper's use: encoders only).

    Args:
        mech: the mechanism.
        q0: the first warm start of the forward kinematics ``(4,)`` (default home).
        step_tol, max_iter, residual_limit: forward kinematics (see
            ``kinematics.forward_kinematics``).
        cond_limit: ``cond(J_theta1)`` at or above this is ``NEAR_SINGULAR``.
        sanity_factor: multiple of the static scale beyond which a result is absurd.
        distribution: a strategy of ``rapm_pin.distribution`` (default the paper's minimum norm),
            solved exactly in the compiled call.
        distribution_options: its options (``torque_limit``, ``margin``, ``weights``; ``fallback``
            keeps the minimum-norm torques where it is infeasible, as in the batch path).
        warmup: compile (or load from cache) the kernels now.

    Attributes:
        q: ``(1, 4)`` the last task pose ``[X, Y, alpha, beta]`` (m, rad), a view of the warm
            start of the next call (write it to restart the forward kinematics elsewhere).
        warmup_seconds: seconds the construction spent compiling or loading the kernels
            (None with ``warmup=False``).

    Raises:
        OptionError: an unknown distribution or distribution option, missing or non-positive
            torque limits for ``bounded`` / ``min-hkp-load`` (the mechanism file's are the
            default, as in ``rp.inverse_dynamics``), bad weights, ``solver`` other than exact;
            ``q0`` not 4 finite numbers, ``max_iter`` not a positive integer, ``step_tol`` or
            ``residual_limit`` not a finite number > 0, ``cond_limit`` not > 1,
            ``sanity_factor`` not > 0 (None or inf: no bound).
    """

    def __init__(
        self,
        mech: Mechanism,
        q0: ArrayLike | None = None,
        *,
        step_tol: float = 1e-9,
        max_iter: int = 30,
        residual_limit: float = kinematics.FK_RESIDUAL_LIMIT,
        cond_limit: float = kinematics.COND_LIMIT,
        sanity_factor: float = SANITY_FACTOR,
        distribution: str = "min-norm",
        distribution_options: dict | None = None,
        warmup: bool = True,
    ):
        """Pack the options and the workspace; compile the kernel unless ``warmup=False``."""
        if not isinstance(mech, Mechanism):
            raise OptionError(
                f"mech must be a Mechanism (rapm_pin.load_mechanism), got {type(mech).__name__}"
            )
        step_tol = _positive("step_tol", step_tol)
        max_iter = check_positive_int("max_iter", max_iter)
        residual_limit = _positive("residual_limit", residual_limit)
        cond_limit = _positive("cond_limit", cond_limit, allow_inf=True)
        if not cond_limit > 1:  # cond(J) >= 1: a limit of 1 or less refuses every state
            raise OptionError(f"cond_limit must be > 1 (cond(J_theta1) >= 1), got {cond_limit!r}")
        factor = check_sanity_factor(sanity_factor)
        sanity_factor = math.inf if factor is None else factor
        q0 = None if q0 is None else _vector("q0", q0, 4)
        self.mech = mech
        self._packed = pack(mech)
        self._opts = np.zeros(kernel.N_OPT)
        self._opts[kernel.OPT_STEP_TOL] = step_tol
        self._opts[kernel.OPT_MAX_ITER] = max_iter
        self._opts[kernel.OPT_RESIDUAL_LIMIT] = residual_limit
        self._opts[kernel.OPT_COND_LIMIT] = cond_limit
        self._opts[kernel.OPT_SANITY_FACTOR] = sanity_factor
        self.residual_limit = residual_limit
        self.sanity_factor = sanity_factor
        self._flags = np.zeros(6, dtype=np.int64)
        self._work = kernel.new_workspace(self._packed.P, self._packed.C, self._opts, self._flags)
        # the batch path's validation: the same messages, the mechanism's limits by default
        opts = check_distribution(
            distribution,
            distribution_options,
            n_chains=mech.n_chains,
            mechanism_limits=mech.torque_limits,
        )
        if opts.get("solver", "exact") != "exact":
            raise OptionError(
                f"distribution option solver={opts['solver']!r}: the online call solves the "
                f"distributions exactly (solver 'exact')"
            )
        self.distribution = distribution
        self._opts[kernel.OPT_STRATEGY] = STRATEGIES.index(distribution)
        self._opts[kernel.OPT_MARGIN] = float(opts.get("margin", 0.0))
        self._opts[kernel.OPT_FALLBACK] = float(bool(opts.get("fallback", False)))
        limits = strategy_limits(opts.get("torque_limit"), distribution)
        self._opts[kernel.OPT_LIMIT : kernel.OPT_LIMIT + 6] = limits
        arrays = self._work.arrays
        arrays["W_weights"][:] = weight_matrix(opts.get("weights"))
        if mech.has_friction:  # issue 16: every strategy over the sign quadrants of N
            self._opts[kernel.OPT_FRICTION] = 1.0
            if distribution == "weighted":
                arrays["L_T"][:] = np.linalg.cholesky(arrays["W_weights"]).T
        self._state = np.zeros((3, 4))
        self._tau = np.zeros(6)
        self._hkp = np.zeros(2)
        self._bite = np.zeros(3)
        # the buffers of inputs and outputs not of the warmed signature (copied, never compiled)
        self._in = (np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(3))
        self._q_out = np.zeros(4)
        #: the last task pose ``(1, 4)`` (a view of the warm start of the next call)
        self.q = self._state[0:1]
        if q0 is not None:
            self.q[0] = q0
        #: the compiled call: numba's dispatcher until ``warmup`` finds the compiled function
        self._inverse_dynamics = kernel.inverse_dynamics
        self.warmup_seconds = self.warmup() if warmup else None

    def warmup(self) -> float:
        """Compile (or load from numba's cache) the kernel with a call at the warm start.

        The warm start is left as it was.

        Returns:
            The seconds it took.
        """
        t = time.perf_counter()
        saved = self._state.copy()
        theta = np.zeros(6)
        theta[:] = kinematics.inverse_kinematics(self.mech, self.q[0], check=False)
        self.compute(theta, np.zeros(6), np.zeros(6), self._bite, self._tau, self._hkp)
        self.forward_kinematics(theta, self._q_out)
        self._state[:] = saved
        self._inverse_dynamics = _compiled_function(
            kernel.inverse_dynamics,
            (self._work, theta, theta, theta, self._bite, self._state, self._tau, self._hkp),
        )
        return time.perf_counter() - t

    def compute(
        self,
        theta: np.ndarray,
        theta_d: np.ndarray,
        theta_dd: np.ndarray,
        bite: np.ndarray,
        tau_out: np.ndarray,
        hkp_out: np.ndarray,
    ) -> int:
        """Torques and HKP forces into ``tau_out (6,)`` and ``hkp_out (2,)`` (float64 arrays).

        Inputs of the compiled signature (float64, C-contiguous, writable ``(n,)`` arrays) go
        straight to the kernel; other real arrays or lists of the right length (read-only,
        float32, int, strided) are first copied into preallocated buffers. A non-finite input
        returns ``NON_FINITE_INPUT`` and keeps the warm start: the next valid sample recovers.

        Args:
            theta: crank angles (rad), ``(6,)``.
            theta_d: crank rates (rad/s), ``(6,)``.
            theta_dd: crank accelerations (rad/s^2), ``(6,)``.
            bite: bite force on the mandible (N), ``(3,)``.
            tau_out: the torques (N*m), a writable float64 ``(6,)`` array written in place
                (meaningless unless the status is OK; untouched on an input or output status).
            hkp_out: the HKP normal forces (N), a writable float64 ``(2,)`` array.

        Returns:
            A ``Status`` code (an int; 0 is OK): ``INVALID_INPUT`` for an input of the wrong
            shape or type, ``INVALID_OUTPUT`` for an output that cannot receive the result.
            Never raises; allocates nothing for inputs of the compiled signature.
        """
        buffers = self._in  # only an input not of the signature is copied (a read-only one too)
        if not _warmed(theta):
            theta = buffers[0] if _to_buffer(theta, buffers[0]) else None
        if not _warmed(theta_d):
            theta_d = buffers[1] if _to_buffer(theta_d, buffers[1]) else None
        if not _warmed(theta_dd):
            theta_dd = buffers[2] if _to_buffer(theta_dd, buffers[2]) else None
        if not _warmed(bite):
            bite = buffers[3] if _to_buffer(bite, buffers[3]) else None
        if theta is None or theta_d is None or theta_dd is None or bite is None:
            return Status.INVALID_INPUT
        tau, hkp = tau_out, hkp_out
        if not (_warmed(tau_out) and _warmed(hkp_out)):
            if not (_output_ok(tau_out, 6) and _output_ok(hkp_out, 2)):
                return Status.INVALID_OUTPUT
            tau, hkp = self._tau, self._hkp  # strided outputs: computed here, copied out
        # every array here has the warmed signature (checked above, or a buffer of ours), the
        # one the compiled function was found for
        status = self._inverse_dynamics(
            self._work, theta, theta_d, theta_dd, bite, self._state, tau, hkp
        )
        if tau is not tau_out:
            tau_out[:] = tau
            hkp_out[:] = hkp
        return status

    def forward_kinematics(self, theta: np.ndarray, q_out: np.ndarray) -> int:
        """Warm-started forward kinematics alone (the loop equations, Eqs. 9-10, by Gauss-Newton).

        The warm start is the last pose, which this call does not change.

        Args:
            theta: crank angles (rad), ``(6,)`` (copied first unless float64, C-contiguous and
                writable, as in ``compute``).
            q_out: the task pose ``[X, Y, alpha, beta]`` (m, rad), a writable float64 ``(4,)``
                array, written in place.

        Returns:
            ``Status.OK``, ``Status.FK_NOT_CONVERGED``, ``NON_FINITE_INPUT``, ``INVALID_INPUT``
            or ``INVALID_OUTPUT``. Never raises.
        """
        if not _warmed(theta):
            if not _to_buffer(theta, self._in[0]):
                return Status.INVALID_INPUT
            theta = self._in[0]
        if not _output_ok(q_out, 4):
            return Status.INVALID_OUTPUT
        q = q_out if _warmed(q_out) else self._q_out
        q[:] = self._state[0]
        status = kernel.forward_kinematics(self._work, theta, q)
        if q is not q_out:
            q_out[:] = q
        return status

    def solve(
        self,
        theta: ArrayLike,
        theta_d: ArrayLike,
        theta_dd: ArrayLike,
        bite_force: ArrayLike | None = None,
    ) -> OnlineResult:
        """Torques and HKP forces for one joint-space state (``compute`` that raises).

        Args:
            theta: crank angles ``(6,)`` (rad).
            theta_d: crank rates ``(6,)`` (rad/s).
            theta_dd: crank accelerations ``(6,)`` (rad/s^2).
            bite_force: force of the food on the mandible ``(3,)`` (N, in ``{S}``; default 0).

        Returns:
            An ``OnlineResult``: ``tau (6,)`` (N*m, Eq. 38 with the chosen distribution),
            ``hkp_force (2,)`` (N), the task state ``q, qd, qdd (4,)`` it was computed at and
            ``tau_friction (6,)``.

        Raises:
            OptionError: an argument that is not finite numbers of its shape (named).
            WorkspaceError: the state is outside the workspace (the message of the batch path),
                the forward kinematics failed, or the result is beyond the sanity bound.
            DistributionError: the distribution has no solution at this state.
        """
        th = _vector("theta", theta, 6)
        thd = _vector("theta_d", theta_d, 6)
        thdd = _vector("theta_dd", theta_dd, 6)
        f = np.zeros(3) if bite_force is None else _vector("bite_force", bite_force, 3)
        if not np.all(np.isfinite(self._state[0])):
            raise OptionError(f"the warm start q must be finite, got {self._state[0].tolist()}")
        tau, hkp = np.empty(6), np.empty(2)
        q_prev = self._state[0].copy()
        status = self.compute(th, thd, thdd, f, tau, hkp)
        if status != Status.OK:
            self._raise(Status(status), th, f, q_prev, tau, hkp)
        friction = self._work.arrays["tau_friction"]
        tau_friction = friction.copy() if self.mech.has_friction else np.zeros(6)
        return OnlineResult(
            tau,
            hkp,
            self._state[0].copy(),
            self._state[1].copy(),
            self._state[2].copy(),
            tau_friction,
        )

    def __call__(
        self,
        theta: ArrayLike,
        theta_d: ArrayLike,
        theta_dd: ArrayLike,
        bite_force: ArrayLike | None = None,
    ) -> OnlineResult:
        """``solve``: torques and HKP forces for one joint-space state.

        Args:
            theta: crank angles ``(6,)`` (rad).
            theta_d: crank rates ``(6,)`` (rad/s).
            theta_dd: crank accelerations ``(6,)`` (rad/s^2).
            bite_force: force of the food on the mandible ``(3,)`` (N; default 0).

        Returns:
            The ``OnlineResult`` of ``solve`` (which also lists the errors raised).
        """
        return self.solve(theta, theta_d, theta_dd, bite_force)

    def _raise(self, status: Status, theta, f, q_prev, tau, hkp):
        """Raise the batch path's error for a bad status (the batch code names the chain)."""
        if status == Status.INFEASIBLE_DISTRIBUTION:
            check_feasible(self.distribution, np.array([True]))
        if status == Status.FK_NOT_CONVERGED:
            kinematics.forward_kinematics(
                self.mech,
                theta,
                q0=q_prev,
                step_tol=self._opts[kernel.OPT_STEP_TOL],
                max_iter=int(self._opts[kernel.OPT_MAX_ITER]),
                residual_limit=self.residual_limit,
            )
        elif status != Status.BEYOND_SANITY_BOUND:
            q, qd, qdd = (self._state[i][None] for i in range(3))
            denoc.solve(self.mech, q, qd, qdd, f[None])
        else:
            tau_s, F_s = static_scales(self.mech, f[None])
            raise WorkspaceError(
                f"sample 0: result beyond the sanity bound (max |tau| = "
                f"{np.max(np.abs(tau)):.3e} N*m, max |N| = {np.max(np.abs(hkp)):.3e} N; bound "
                f"{self.sanity_factor:g} x the static scale tau_s = {tau_s[0]:.3e} N*m, "
                f"F_s = {F_s[0]:.3e} N): the state is not a physical one",
                0,
            )
        what = status.name.lower().replace("_", " ")
        if status == Status.PARASITIC_SOLVE_FAILED:  # at an iterate of the forward kinematics
            what = (
                "no regular solution Z, gamma of the HKP surface equations at an iterate of the "
                "forward kinematics from the warm start q = "
                f"{np.array2string(q_prev, precision=6)} (Newton did not converge or "
                "dF/d(Z, gamma) is singular)"
            )
        raise WorkspaceError(f"sample 0: {what} (status {int(status)})", 0)
