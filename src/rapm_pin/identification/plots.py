"""PNG plots of an identification: measured vs predicted projected torques, base parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..plots import _figure, _save
from .estimation import Estimate

#: The four projected equations, one per task coordinate of ``q_EE``.
EQUATIONS = ("X (N)", "Y (N)", "alpha (N m)", "beta (N m)")
#: Most samples drawn per curve (evenly strided).
PLOT_POINTS = 2500


def plot_projected_torques(
    path: Path,
    t: np.ndarray,
    measured: np.ndarray,
    predicted: np.ndarray,
    nominal: np.ndarray | None = None,
) -> Path:
    """``J_theta1^T tau`` measured and predicted (and by the nominal model), one panel each.

    Args:
        path: PNG file to write (atomically).
        t: ``(N,)`` times (s).
        measured: ``(N, 4)`` projected measured torques.
        predicted: ``(N, 4)`` the identified model's.
        nominal: ``(N, 4)`` the nominal model's, or None.

    Returns:
        ``path``.
    """
    # a page is ~1000 pixels wide: more points than PLOT_POINTS only cost drawing time
    step = max(1, t.shape[0] // PLOT_POINTS)
    t, measured, predicted = t[::step], measured[::step], predicted[::step]
    nominal = None if nominal is None else nominal[::step]
    fig, axes = _figure(4, height=2.4)
    for k, ax in enumerate(axes):
        ax.plot(t, measured[:, k], lw=0.8, color="0.5", label="measured")
        ax.plot(t, predicted[:, k], lw=1.0, color="C0", label="identified")
        if nominal is not None:
            ax.plot(t, nominal[:, k], lw=0.8, ls="--", color="C3", label="nominal")
        ax.set_ylabel(EQUATIONS[k])
        ax.grid(alpha=0.3)
    axes[0].set_title("projected torques J_theta1^T tau")
    axes[0].legend(ncol=3, fontsize=8)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def plot_base_parameters(path: Path, est: Estimate, truth: ArrayLike | None = None) -> Path:
    """Each base parameter over its scale with 3-sigma bars (and the truth when known).

    Args:
        path: PNG file to write (atomically).
        est: the estimate.
        truth: ``(n_b,)`` true base parameters, or None.

    Returns:
        ``path``.
    """
    s = est.base.scale
    k = np.arange(est.base.size)
    fig, axes = _figure(1, height=4.0, width=max(9.0, 0.22 * k.size))
    ax = axes[0]
    ax.errorbar(
        k, est.values / s, yerr=3 * est.std / s, fmt="o", ms=3, lw=1, label="identified +- 3 std"
    )
    if truth is not None:
        ax.plot(k, np.asarray(truth) / s, "x", color="C3", label="truth")
    ax.set_xticks(k, est.base.names, rotation=90, fontsize=6)
    ax.set_ylabel("value / scale")
    ax.set_title(f"{est.base.size} base parameters (condition number {est.condition_number:.3g})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
