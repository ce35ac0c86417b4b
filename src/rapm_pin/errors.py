"""Exceptions raised for bad input: each message names where the problem is and why."""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from typing import Self


class RapmError(Exception):
    """Base class of every error the package raises on purpose."""


class MechanismError(RapmError, ValueError):
    """A mechanism file is missing a field, has a wrong shape or describes an unphysical body."""


class SampleError(RapmError, ValueError):
    """An error at one sample of a trajectory or batch.

    ``sample`` is the index of the first bad sample (None: not known); the message then starts
    with ``"sample N: "``. Functions that work on a chunk number its samples from 0; the chunk
    loop of ``rp.inverse_dynamics`` calls ``shifted`` and ``with_time`` once, so that no function
    below it needs to know where its chunk starts.
    """

    def __init__(self, message: str, sample: int | None = None):
        """Keep the index of the first bad sample beside the message.

        Args:
            message: one line, ``"sample N: ..."`` when ``sample`` is given.
            sample: the index of the first bad sample, or None.
        """
        super().__init__(message)
        self.sample = sample

    def _rewritten(self, message: str, sample: int | None):
        """A copy of this error (same class, same other fields) with a new message and index."""
        err = copy.copy(self)
        err.args = (message,)
        err.sample = sample
        return err

    def shifted(self, offset: int) -> Self:
        """The same error with its sample index (and the message's ``sample N``) shifted.

        Args:
            offset: the index of the chunk's first sample in the whole trajectory.

        Returns:
            An error of the same class naming sample ``sample + offset`` (itself when there is
            no index or ``offset`` is 0).
        """
        if self.sample is None or offset == 0:
            return self
        prefix = f"sample {self.sample}"
        msg = str(self)
        if msg.startswith(prefix):
            msg = f"sample {self.sample + offset}" + msg[len(prefix) :]
        return self._rewritten(msg, self.sample + offset)

    def with_time(self, t: Sequence[float] | None) -> Self:
        """The same error with ``(t = ... s)`` after the sample index.

        Args:
            t: ``(N,)`` times (s) of the whole trajectory, or None.

        Returns:
            An error of the same class (itself when there is no index or no ``t``).
        """
        if self.sample is None or t is None:
            return self
        prefix = f"sample {self.sample}: "
        msg = str(self)
        if not msg.startswith(prefix):
            return self
        msg = f"sample {self.sample} (t = {float(t[self.sample]):.6g} s): " + msg[len(prefix) :]
        return self._rewritten(msg, self.sample)


class WorkspaceError(SampleError):
    """A pose is outside the workspace.

    No real crank solution, condyle off limits, or a singular Jacobian. ``sample`` is the index
    of the first bad sample (when known), see ``SampleError``.
    """


class NearSingularWarning(UserWarning):
    """Samples whose Jacobian condition number exceeds the limit, accepted on request.

    The message ends with ``"samples: i, j, ..."`` (chunk-local indices until ``shifted``).
    """

    def shifted(self, offset: int) -> NearSingularWarning:
        """The same warning with the listed sample indices shifted by ``offset``.

        Args:
            offset: the index of the chunk's first sample in the whole trajectory.

        Returns:
            A warning listing the global indices (itself when ``offset`` is 0 or the message
            lists no samples).
        """
        msg = str(self)
        head, sep, listed = msg.rpartition("samples: ")
        if offset == 0 or not sep:
            return self
        more = listed.endswith(" ...")
        numbers = listed.removesuffix(" ...").split(", ")
        if not all(n.isdigit() for n in numbers):
            return self
        listed = ", ".join(str(int(n) + offset) for n in numbers) + (" ..." if more else "")
        return type(self)(head + sep + listed)


class TrajectoryError(RapmError, ValueError):
    """A trajectory file or array is malformed (shape, NaN, non-increasing time, missing column)."""


class InfeasibleMotionError(SampleError):
    """The actuators cannot produce the asked motion.

    Under-actuation, or a state off the constraints; ``residual`` is the norm of what is left
    unbalanced, ``sample`` the first such sample of a batch (see ``SampleError``).
    """

    def __init__(self, message: str, residual: float | None = None, sample: int | None = None):
        """Keep the unbalanced residual and the sample beside the message.

        Args:
            message: one line naming the constraint or the actuated joints.
            residual: the norm of what is left unbalanced.
            sample: the index of the sample in a batch, or None.
        """
        super().__init__(message, sample)
        self.residual = residual


class ConstraintModelError(RapmError, ValueError):
    """A closed-loop model or file is not usable.

    Unsupported constraint, unknown joint or frame, a field the loader cannot represent; the
    message names the constraint, file or field.
    """


class ClosureError(RapmError, ValueError):
    """The loops cannot be closed from the given configuration.

    The message names the worst constraint; ``residual`` is its residual.
    """

    def __init__(self, message: str, residual: float | None = None):
        """Keep the residual beside the message.

        Args:
            message: one line naming the worst constraint.
            residual: that constraint's residual.
        """
        super().__init__(message)
        self.residual = residual


class SingularDynamicsError(RapmError, ValueError):
    """The forward dynamics has no unique answer.

    The mass matrix is singular on the motion space of the constraints (e.g. massless bodies
    without armature); the message names the joints that move without inertia.
    """


class OptionError(RapmError, ValueError):
    """An argument of an API call or a command-line option is invalid.

    Unknown name, wrong shape, out of range; the message names the argument and the accepted
    values.
    """


class OutputDirError(RapmError):
    """An output file or directory cannot be used.

    It exists without ``--force``, holds files no previous run's manifest lists, is claimed by
    another run, or is not writable.
    """


class ImplausibleResultError(WorkspaceError):
    """A torque or HKP force is beyond ``sanity_factor`` times the mechanism's static scale.

    The scale is ``rapm_pin.sanity``'s; such a result is the sign of bad input, not of physics.
    ``sample`` is the first offending sample.
    """


class IrregularSamplingWarning(UserWarning):
    """The time steps of a trajectory differ by more than ``IRREGULAR_TOLERANCE`` of the median."""


class IdentificationError(RapmError, ValueError):
    """Measurements that cannot identify the base parameters.

    Bad shapes, too few samples, or no excitation of some base parameter.
    """


class DistributionError(RapmError):
    """A torque distribution is infeasible at some samples.

    ``strategy`` is the distribution, ``samples`` the infeasible sample indices (numbered from 0
    in the chunk until the chunk loop calls ``shifted``) and ``times`` their times (s) once
    ``with_time`` has given them; the message lists the first ten.
    """

    def __init__(self, strategy: str, samples: Iterable[int], times: Iterable[float] | None = None):
        """Keep the strategy, the sample indices and their times beside the message.

        Args:
            strategy: the distribution (``distribution.STRATEGIES``).
            samples: the infeasible sample indices.
            times: their times (s), or None.
        """
        self.strategy = strategy
        self.samples = tuple(int(i) for i in samples)
        self.times = None if times is None else tuple(float(t) for t in times)
        listed = ", ".join(
            f"{i}" + (f" (t = {self.times[k]:.4g} s)" if self.times is not None else "")
            for k, i in enumerate(self.samples[:10])
        )
        more = " ..." if len(self.samples) > 10 else ""
        super().__init__(
            f"{strategy}: infeasible at samples {listed}{more} (fallback=True / --fallback keeps "
            f"the minimum-norm torques there and flags the samples)"
        )

    def __reduce__(self):
        """Pickle by the structured fields (the message is rebuilt from them)."""
        return (DistributionError, (self.strategy, self.samples, self.times))

    def shifted(self, offset: int) -> DistributionError:
        """The same error with its sample indices shifted by ``offset`` (see ``SampleError``).

        Args:
            offset: the index of the chunk's first sample in the whole trajectory.

        Returns:
            The error naming the global indices.
        """
        return DistributionError(self.strategy, [i + offset for i in self.samples], self.times)

    def with_time(self, t: Sequence[float] | None) -> DistributionError:
        """The same error with the time ``t[i]`` of each listed sample.

        Args:
            t: ``(N,)`` times (s) of the whole trajectory, or None.

        Returns:
            The error with the times (itself when ``t`` is None).
        """
        if t is None:
            return self
        return DistributionError(self.strategy, self.samples, [t[i] for i in self.samples])


class IncisorRollWarning(UserWarning):
    """An incisor path without its roll: 3 of the 4 task coordinates are fixed by the path.

    ``trajectory.incisor_to_task`` then chooses ``alpha`` by minimum-norm steps from the
    previous pose (a roll of the jaw becomes part sideways shift); an ``alpha`` column fixes it.
    """


class ArgumentError(RapmError, ValueError):
    """An argument of a closed-loop model's method has the wrong kind, shape or values.

    Not numbers, a ragged batch, another shape, NaN or infinite values, a non-unit quaternion,
    an unknown frame; the message starts with ``"<method>: <argument>: "``.
    """


class FitRejectedError(IdentificationError):
    """An identification whose result fails its credibility checks (no model is written).

    The message lists what is wrong and the likely cause (``identification.checks``);
    ``rapm identify --force-fit`` writes the model anyway, the failures as warnings in the JSON.
    """
