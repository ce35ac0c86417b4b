"""Exceptions raised for bad input: each message names where the problem is and why."""


class RapmError(Exception):
    """Base class of every error the package raises on purpose."""


class MechanismError(RapmError, ValueError):
    """A mechanism file is missing a field, has a wrong shape or describes an unphysical body."""


class WorkspaceError(RapmError, ValueError):
    """A pose is outside the workspace: no real crank solution, condyle off limits, singular Jacobian."""


class TrajectoryError(RapmError, ValueError):
    """A trajectory file or array is malformed (shape, NaN, non-increasing time, missing column)."""
