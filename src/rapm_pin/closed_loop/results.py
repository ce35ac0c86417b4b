"""What the generic layer returns: a completed state and the inverse-dynamics results.

Forces follow the stacking of :mod:`.rows` (``slices`` by constraint name) and Pinocchio's sign
``M a + h = S^T tau + J_c^T lambda`` (:mod:`.model`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class CompletedState:
    """A full state on the constraints and how well it satisfies them.

    Attributes:
        q: ``(nq,)`` configuration.
        v: ``(nv,)`` velocity (``J_c v = 0``).
        a: ``(nv,)`` acceleration (``J_c a + drift = 0``).
        J: ``(n_rows, nv)`` constraint rows at ``q``.
        residuals: ``position``, ``velocity``, ``acceleration``: max abs of ``phi(q)``,
            ``J_c v`` and ``J_c a + drift``.

    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    J: np.ndarray
    residuals: dict = field(default_factory=dict)


@dataclass(frozen=True)
class InverseDynamicsResult:
    """Actuator torques and constraint forces of one state (the equations of :mod:`.model`).

    Attributes:
        tau: ``(na,)`` torques (N*m) or forces (N) of the actuated joints, in their order.
        constraint_forces: ``lambda`` of each constraint by name, in its reference frame.
        residual: max abs of ``b - S^T tau - J_c^T lambda`` (N, N*m): zero up to rounding.
        rank: independent constraint rows; ``n_rows - rank`` force directions are minimum-norm.
        mobility: ``nv - rank``, the dimension of the motion space.
        internal: dimension of the internal torques ``tau`` is minimal against (redundancy).
        lam: ``(n_rows,)`` all constraint forces stacked in constraint order.

    """

    tau: np.ndarray
    constraint_forces: dict
    residual: float
    rank: int
    mobility: int
    internal: int
    lam: np.ndarray

    @property
    def minimum_norm_rows(self) -> int:
        """Number of force directions that rigid bodies leave undetermined (dependent rows)."""
        return self.lam.size - self.rank


@dataclass(frozen=True)
class InverseDynamicsSamples:
    """:class:`InverseDynamicsResult` of ``N`` samples, as arrays.

    Attributes:
        tau: ``(N, na)`` actuator torques.
        lam: ``(N, n_rows)`` constraint forces, stacked in constraint order.
        residual: ``(N,)`` max abs of ``b - S^T tau - J_c^T lambda``.
        rank: ``(N,)`` independent constraint rows.
        internal: ``(N,)`` internal-torque directions (redundancy).
        slices: constraint name -> its slice of the rows of ``lam``.

    """

    tau: np.ndarray
    lam: np.ndarray
    residual: np.ndarray
    rank: np.ndarray
    internal: np.ndarray
    slices: dict

    @property
    def constraint_forces(self) -> dict:
        """``lambda`` by constraint name, ``(N, dim)`` each."""
        return {name: self.lam[:, s] for name, s in self.slices.items()}
