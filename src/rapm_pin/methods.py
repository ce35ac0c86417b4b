"""The inverse-dynamics methods: one registry, one contract, one result type.

Every method is a module ``rapm_pin.<module>`` that exposes the same two functions:

- ``prepare(mech) -> ChunkSolver``: whatever the method builds once per mechanism (the
  Pinocchio models of ``pinocchio_model``; nothing for ``denoc`` and ``lagrange``), returned as
  the function that solves one chunk of samples;
- ``solve(mech, x, xd, xdd, bite_force, **keywords) -> MethodResult``, the same as
  ``prepare(mech)(x, xd, xdd, bite_force, **keywords)`` for a one-off call.

A ``ChunkSolver`` is called as ``solver(x, xd, xdd, bite_force, *, counterpart=False,
check=True, allow_near_singular=False, distribution="min-norm", weights=None,
torque_limit=None, margin=0.0, solver="exact")``. ``x, xd, xdd`` are ``(n, 4)`` samples of the
task motion ``q_EE`` (Eq. 6) or, with ``counterpart=True``, ``(n, 6)`` samples of the 6-D motion
``x6`` of the 6RSS; ``bite_force`` is ``(n, 3)`` (N). The distribution keywords are those of
``rapm_pin.distribution``: without friction every method computes the minimum-norm torques
(Eq. 38) and the HKP-force sensitivity ``Lambda`` from its own equations and hands them to
``distribution.distribute``; with friction (``mech.has_friction``) each builds its own torque
family ``a + sum_k (G_k N_k + mu |N_k| H_k)`` and solves the strategy over the sign quadrants
(``rapm_pin.friction``). HKP and loop forces always come from the method's own model.

Errors name samples by their index in the chunk (0 = the chunk's first sample); the chunk loop
of ``rapm_pin.solve.inverse_dynamics`` shifts them once (``WorkspaceError.shifted``). Infeasible
distribution samples are flagged (``MethodResult.infeasible``), not raised: the chunk loop
raises ``DistributionError`` unless ``fallback`` is set.

The registry is lazy, like ``robot_descriptions``: a method's module is imported on first use,
so that ``import rapm_pin`` does not load Pinocchio.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .kinematics import ChainKinematics
from .mechanism import Mechanism


@dataclass(frozen=True, kw_only=True)
class MethodResult:
    """Inverse dynamics of one chunk of ``n`` samples, the same for every method.

    Chain order of the mechanism file; everything in ``{S}``.

    Attributes:
        tau: ``(n, 6)`` motor torques (N*m), motor friction included.
        hkp_force: ``(n, 2)`` HKP normal forces (N), left/right, positive along ``+n``; None for
            the 6RSS counterpart.
        theta: ``(n, 6)`` crank angles (rad).
        theta_d: ``(n, 6)`` crank rates (rad/s, Eq. 25).
        theta_dd: ``(n, 6)`` crank accelerations (rad/s^2, the derivative of Eq. 25).
        x6: ``(n, 6)`` 6-D motion ``[X, Y, Z, alpha, beta, gamma]`` (m, rad; Eq. 5).
        x6_d: ``(n, 6)`` its rates.
        x6_dd: ``(n, 6)`` its accelerations.
        tau_friction: ``(n, 6)`` motor friction part of ``tau`` (N*m); zeros without friction.
        loop_forces: ``(n, 6, 3)`` force of coupler ``i`` on the end effector at ``M_i`` (N), or
            None where the method does not compute joint reactions (DeNOC and Lagrange:
            ``denoc.loop_forces`` gives them from the chains' Newton-Euler equations).
        infeasible: ``(n,)`` bool, samples where the asked distribution has no solution (they
            keep the minimum-norm torques); None for ``min-norm``.
        z: ``(n, 2)`` null-space coordinates of the distributed torques,
            ``tau = tau_min + N2 z`` (``distribution.null_space_basis``); None for ``min-norm``
            and with friction (the family is then not affine).
        chains: the ``ChainKinematics`` of the chunk when the method built them (for reuse).
        R: ``(n, k)`` right-hand side of Eq. (37) (``k = 4`` RAPM, ``6`` 6RSS) when computed;
            Lagrange with friction gives its 6-coordinate ``R6`` for both.
        quadrant: ``(n,)`` row of ``friction.QUADRANTS`` chosen (HKP friction), else None.
        residuals: largest constraint residuals of the state completion (Pinocchio), else None.
    """

    tau: np.ndarray
    hkp_force: np.ndarray | None
    theta: np.ndarray
    theta_d: np.ndarray
    theta_dd: np.ndarray
    x6: np.ndarray
    x6_d: np.ndarray
    x6_dd: np.ndarray
    tau_friction: np.ndarray
    loop_forces: np.ndarray | None = None
    infeasible: np.ndarray | None = None
    z: np.ndarray | None = None
    chains: ChainKinematics | None = None
    R: np.ndarray | None = None
    quadrant: np.ndarray | None = None
    residuals: dict | None = None


#: ``solver(x, xd, xdd, bite_force, **keywords) -> MethodResult`` for one chunk.
ChunkSolver = Callable[..., MethodResult]


@dataclass(frozen=True)
class Method:
    """One inverse-dynamics method of the registry.

    Attributes:
        name: the name ``--method`` and ``rp.inverse_dynamics(method=...)`` take.
        description: one line, shown by ``rapm solve --help`` and the README's table.
        module: the module of ``rapm_pin`` that implements the contract (``prepare``,
            ``solve``).
    """

    name: str
    description: str
    module: str

    def __str__(self) -> str:
        """The description (what the CLI's help prints beside the name)."""
        return self.description

    def load(self) -> ModuleType:
        """The method's module, imported on first use.

        Returns:
            The module ``rapm_pin.<module>`` (its ``prepare`` and ``solve``).
        """
        return importlib.import_module(f"{__package__}.{self.module}")

    def prepare(self, mech: Mechanism) -> ChunkSolver:
        """The chunk solver of ``mech`` (builds the method's per-mechanism state once).

        Args:
            mech: the mechanism.

        Returns:
            ``solver(x, xd, xdd, bite_force, **keywords) -> MethodResult`` for chunks of
            samples (the keywords are listed in the module docstring).
        """
        return self.load().prepare(mech)

    def solve(
        self,
        mech: Mechanism,
        x: ArrayLike,
        xd: ArrayLike,
        xdd: ArrayLike,
        bite_force: ArrayLike,
        **keywords: Any,
    ) -> MethodResult:
        """One call of the method on ``mech``: ``prepare(mech)(x, xd, xdd, bite_force, ...)``.

        Args:
            mech: the mechanism.
            x: ``(n, 4)`` task motion ``q_EE`` (m, rad; Eq. 6), or ``(n, 6)`` 6-D motion ``x6``
                (Eq. 5) with ``counterpart=True``.
            xd: its rates, same shape.
            xdd: its accelerations, same shape.
            bite_force: ``(n, 3)`` bite force on the end effector in ``{S}`` (N).
            **keywords: the chunk solver's keywords (``counterpart``, ``check``,
                ``allow_near_singular``, ``distribution``, ``weights``, ``torque_limit``,
                ``margin``, ``solver``; see the module docstring).

        Returns:
            The chunk's ``MethodResult``.

        Raises:
            WorkspaceError: a sample outside the workspace, numbered from 0 in this chunk.
        """
        return self.load().solve(mech, x, xd, xdd, bite_force, **keywords)


def _registry(*methods: Method) -> Mapping[str, Method]:
    return {m.name: m for m in methods}


#: The inverse-dynamics methods, name -> ``Method``, in the order the CLI, the demo, the
#: benchmark and the README list them (iterating gives the names).
METHODS: Mapping[str, Method] = _registry(
    Method("denoc", "the paper's joint-space DeNOC (Eqs. 21-38)", "denoc"),
    Method(
        "lagrange",
        "Lagrange's equations in the task coordinates (an independent derivation)",
        "lagrange",
    ),
    Method(
        "pinocchio",
        "the URDF tree in Pinocchio with loop-closure and HKP-plane constraints",
        "pinocchio_model",
    ),
)
