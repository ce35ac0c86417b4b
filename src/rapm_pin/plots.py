"""PNG plots of solutions (matplotlib, Agg backend; every figure is written atomically)."""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .io import atomic_write

if TYPE_CHECKING:  # the type only: plots stays below the solvers
    from .mechanism import Mechanism
    from .solve import Solution


#: Most points a plotted line gets: longer series are drawn as their min/max envelope over
#: equal blocks of samples, the same picture at the PNG's resolution (a 1e6-sample run is drawn
#: in seconds and ~100 MB less memory; the data files keep every sample).
MAX_PLOT_POINTS = 20000


def _thin(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t (N,)`` and ``y (N, ...)`` reduced to at most ``MAX_PLOT_POINTS`` envelope points."""
    t, y = np.asarray(t), np.asarray(y)
    N = t.shape[0]
    if N <= MAX_PLOT_POINTS:
        return t, y
    k = MAX_PLOT_POINTS // 2
    edges = np.linspace(0, N, k + 1).astype(np.int64)
    lo = np.minimum.reduceat(y, edges[:-1], axis=0)
    hi = np.maximum.reduceat(y, edges[:-1], axis=0)
    tt = np.column_stack([t[edges[:-1]], t[edges[1:] - 1]]).ravel()
    return tt, np.stack([lo, hi], axis=1).reshape((2 * k,) + y.shape[1:])


def _quiet(plot):
    """Run a plot function without matplotlib's UserWarnings on the console (issue 24).

    Matplotlib warns (e.g. a log axis with no positive value: two identical methods) about the
    picture, not the results; the data files hold the numbers.
    """

    @functools.wraps(plot)
    def run(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return plot(*args, **kwargs)

    return run


def _figure(rows: int = 1, cols: int = 1, height: float = 3.2, width: float = 9.0):
    import matplotlib  # ~0.2 s to import: only when a figure is drawn (same below)

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=(width, height * rows), squeeze=False, sharex=True)
    return fig, axes[:, 0] if cols == 1 else axes


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    atomic_write(Path(path), lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)


@_quiet
def plot_torques(
    path: Path,
    t: np.ndarray,
    series: dict[str, np.ndarray],
    names: Sequence[str],
    limit: np.ndarray | None = None,
) -> Path:
    """Torques over time per chain; one panel per entry of ``series`` (e.g. RAPM and 6RSS).

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        series: panel title -> torques ``(N, 6)`` (N*m).
        names: the chain names (the legend).
        limit: torque limits ``(6,)`` (N*m) drawn as dashed lines at ``+-limit``, or None.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(len(series))
    for ax, (label, tau) in zip(axes, series.items()):
        for k, name in enumerate(names):
            ax.plot(*_thin(t, tau[:, k]), lw=1.0, label=name)
        _limit_lines(ax, limit)
        ax.set_ylabel("torque (N m)")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=3, fontsize=8)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def _limit_lines(ax, limit: np.ndarray | None) -> None:
    """Dashed red lines at each distinct ``+-limit`` (N*m)."""
    if limit is None:
        return
    for k, value in enumerate(sorted(set(np.asarray(limit, float).ravel().tolist()))):
        for sign in (1.0, -1.0):
            ax.axhline(
                sign * value,
                color="tab:red",
                ls="--",
                lw=0.8,
                label="torque limit" if k == 0 and sign > 0 else None,
            )


@_quiet
def plot_torque_norm(
    path: Path, t: np.ndarray, series: dict[str, np.ndarray], limit: np.ndarray | None = None
) -> Path:
    """``||tau||_2`` over time, the quantity whose mean is ``F`` (Eq. 39), with ``F`` drawn.

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        series: label -> torques ``(N, 6)`` (N*m), one curve each.
        limit: torque limits ``(6,)`` (N*m): the largest is drawn as the bound of ``max |tau|``.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(1)
    ax = axes[0]
    for label, tau in series.items():
        norm = np.linalg.norm(tau, axis=1)
        (line,) = ax.plot(*_thin(t, norm), lw=1.0, label=f"{label}: ||tau||_2")
        ax.axhline(
            norm.mean(), color=line.get_color(), ls=":", lw=1.0, label=f"F = {norm.mean():.4g} N m"
        )
        ax.plot(
            *_thin(t, np.abs(tau).max(axis=1)), lw=0.6, alpha=0.6, label=f"{label}: max_i |tau_i|"
        )
    if limit is not None:
        ax.axhline(
            float(np.max(limit)), color="tab:red", ls="--", lw=0.8, label="limit of max_i |tau_i|"
        )
    ax.set_ylabel("torque (N m)")
    ax.set_xlabel("t (s)")
    ax.set_title("torque norm (F is its mean, Eq. 39)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


@_quiet
def plot_differences(
    path: Path,
    t: np.ndarray,
    reference: np.ndarray,
    others: dict[str, np.ndarray],
    names: Sequence[str],
    title: str = "torque differences",
) -> Path:
    """``other - reference`` per chain, one panel per other method (the paper's Fig. 4).

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        reference: the reference torques ``(N, 6)`` (N*m).
        others: panel label -> torques ``(N, 6)`` (N*m).
        names: the chain names (the legend).
        title: the panels' title prefix.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(len(others))
    for ax, (label, tau) in zip(axes, others.items()):
        for k, name in enumerate(names):
            ax.plot(*_thin(t, tau[:, k] - reference[:, k]), lw=0.8, label=name)
        ax.set_ylabel("difference (N m)")
        ax.set_title(f"{title}: {label}")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    axes[0].legend(ncol=3, fontsize=8)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


@_quiet
def plot_hkp(path: Path, t: np.ndarray, hkp: np.ndarray) -> Path:
    """HKP normal forces over time.

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        hkp: the forces ``(N, 2)`` (N, left/right, positive along ``+n``).

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(1)
    axes[0].plot(*_thin(t, hkp[:, 0]), label="left condyle")
    axes[0].plot(*_thin(t, hkp[:, 1]), label="right condyle")
    axes[0].axhline(0.0, color="k", lw=0.6)
    axes[0].set_ylabel("normal force (N), + along n")
    axes[0].set_xlabel("t (s)")
    axes[0].legend()
    axes[0].grid(alpha=0.3)
    return _save(fig, path)


@_quiet
def plot_pose(path: Path, t: np.ndarray, x6: np.ndarray) -> Path:
    """``q_EE`` and the parasitic ``Z, gamma`` (mm, deg).

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        x6: the 6-D motion ``(N, 6)`` (m, rad).

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(2)
    for k, name in ((0, "X"), (1, "Y"), (2, "Z (parasitic)")):
        axes[0].plot(*_thin(t, x6[:, k] * 1e3), label=name, ls="--" if k == 2 else "-")
    axes[0].set_ylabel("position (mm)")
    for k, name in ((3, "alpha"), (4, "beta"), (5, "gamma (parasitic)")):
        axes[1].plot(*_thin(t, np.degrees(x6[:, k])), label=name, ls="--" if k == 5 else "-")
    axes[1].set_ylabel("angle (deg)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return _save(fig, path)


@_quiet
def plot_bite_force(path: Path, t: np.ndarray, f: np.ndarray) -> Path:
    """Bite force on the mandible and its magnitude over time.

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        f: the force ``(N, 3)`` (N, in ``{S}``).

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(1)
    for k, name in enumerate(("Fx", "Fy", "Fz")):
        axes[0].plot(*_thin(t, f[:, k]), label=name)
    axes[0].plot(*_thin(t, np.linalg.norm(f, axis=1)), "k", lw=0.8, label="|F|")
    axes[0].set_ylabel("bite force on the mandible (N)")
    axes[0].set_xlabel("t (s)")
    axes[0].legend(fontsize=8)
    axes[0].grid(alpha=0.3)
    return _save(fig, path)


@_quiet
def plot_solution(
    out: Path,
    names: Sequence[str],
    t: np.ndarray,
    x6: np.ndarray,
    bite_force: np.ndarray,
    torque_series: dict,
    reference: Solution | None = None,
    others: dict | None = None,
    progress: Callable[[int, int], None] | None = None,
    torque_limit: np.ndarray | None = None,
) -> None:
    """The plots of a solve into directory ``out``.

    ``torques.png`` (one panel per entry of ``torque_series``, label -> ``Solution``),
    ``torque_norm.png`` (``||tau||_2``, whose mean is F),
    ``method_differences.png`` (``others``, label -> ``Solution``, minus ``reference``),
    ``hkp_forces.png`` (the first solution with HKP forces), ``pose.png`` (``x6``, ``(N, 6)``)
    and ``bite_force.png`` (``(N, 3)``, N).

    Args:
        out: the output directory.
        names: the chain names.
        t: times ``(N,)`` (s).
        x6: the 6-D motion ``(N, 6)`` (m, rad).
        bite_force: ``(N, 3)`` (N).
        torque_series: label -> ``Solution``, one torque panel each.
        reference: the ``Solution`` the differences are taken from.
        others: label -> ``Solution`` compared with ``reference`` (None or empty: no plot).
        progress: ``progress(plots_done, plots)`` after each figure, or None.
        torque_limit: torque limits ``(6,)`` (N*m) drawn on ``torques.png`` and
            ``torque_norm.png``, or None.
    """
    sol_hkp = next((s for s in torque_series.values() if s.hkp_force is not None), None)
    series = {k: s.tau for k, s in torque_series.items()}
    figures = [
        lambda: plot_torques(out / "torques.png", t, series, names, torque_limit),
        lambda: plot_torque_norm(out / "torque_norm.png", t, series, torque_limit),
    ]
    if others:
        figures.append(
            lambda: plot_differences(
                out / "method_differences.png",
                t,
                reference.tau,
                {k: s.tau for k, s in others.items()},
                names,
            )
        )
    if sol_hkp is not None:
        figures.append(lambda: plot_hkp(out / "hkp_forces.png", t, sol_hkp.hkp_force))
    figures.append(lambda: plot_pose(out / "pose.png", t, x6))
    figures.append(lambda: plot_bite_force(out / "bite_force.png", t, bite_force))
    for k, draw in enumerate(figures):
        draw()
        if progress is not None:
            progress(k + 1, len(figures))


@_quiet
def plot_distributions(path: Path, t: np.ndarray, sols: dict) -> Path:
    """Strategies side by side: largest |torque| over time, HKP forces, and F / peak bars.

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        sols: strategy -> ``Solution``.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(2, height=2.8)
    import matplotlib.pyplot as plt

    fig.set_size_inches(9.0, 8.4)
    gs = fig.add_gridspec(3, 1)
    for k in range(2):
        axes[k].set_subplotspec(gs[k])
    axes = [axes[0], axes[1], fig.add_subplot(gs[2])]
    del plt
    for name, sol in sols.items():
        axes[0].plot(*_thin(t, np.abs(sol.tau).max(axis=1)), lw=1.0, label=name)
        axes[1].plot(*_thin(t, sol.hkp_force[:, 0]), lw=1.0, label=f"{name}")
    axes[0].set_ylabel("max_i |tau_i| (N m)")
    axes[1].set_ylabel("left HKP force (N)")
    axes[1].axhline(0.0, color="k", lw=0.6)
    names = list(sols)
    x = np.arange(len(names))
    axes[2].bar(x - 0.2, [sols[n].F for n in names], 0.4, label="F (N m)")
    axes[2].bar(x + 0.2, [np.abs(sols[n].tau).max() for n in names], 0.4, label="peak |tau| (N m)")
    axes[2].set_xticks(x, names, fontsize=8)
    axes[2].legend(fontsize=8)
    axes[1].tick_params(labelbottom=True)
    axes[0].legend(fontsize=7, ncol=3)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("t (s)")
    return _save(fig, path)


@_quiet
def plot_tracking(path: Path, results: dict) -> Path:
    """Task tracking errors (mm, mrad) and incisor error of each simulated controller.

    Args:
        path: the PNG file.
        results: controller -> ``simulation.SimulationResult``.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(3, height=2.6)
    for name, r in results.items():
        e = r.x - r.x_ref
        axes[0].plot(*_thin(r.t, np.linalg.norm(e[:, :2], axis=1) * 1e3), lw=1.0, label=name)
        angles = e[:, 2:4] if e.shape[1] == 4 else e[:, 3:]
        axes[1].plot(*_thin(r.t, np.linalg.norm(angles, axis=1) * 1e3), lw=1.0, label=name)
        incisor = np.linalg.norm(r.incisor - r.incisor_ref, axis=1) * 1e3
        axes[2].plot(*_thin(r.t, incisor), lw=1.0, label=name)
    axes[0].set_ylabel("|X, Y error| (mm)")
    axes[1].set_ylabel("angle error (mrad)")
    axes[2].set_ylabel("incisor error (mm)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)


@_quiet
def plot_tangential(path: Path, t: np.ndarray, T: np.ndarray) -> Path:
    """HKP friction forces over time, one panel per side.

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        T: ``(N, 2, 3)``, the forces (N, in ``{S}``: components and magnitude are drawn), or
            ``(N, 2)``, their magnitudes only.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(2, height=2.8)
    for k, side in enumerate(("left", "right")):
        if T.ndim == 3:
            for j, c in enumerate("xyz"):
                axes[k].plot(*_thin(t, T[:, k, j]), lw=0.9, label=f"T_{c}")
        size = np.linalg.norm(T[:, k], axis=1) if T.ndim == 3 else T[:, k]
        axes[k].plot(*_thin(t, size), "k", lw=0.8, label="|T|")
        axes[k].set_ylabel(f"{side} HKP friction (N)")
        axes[k].grid(alpha=0.3)
        axes[k].legend(fontsize=8, ncol=4)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def plot_surfaces(path: Path, t: np.ndarray, sols: dict, poses: dict) -> Path:
    """Plane vs quadric HKPs (issue 26): HKP forces and the parasitic motion over time.

    Args:
        path: the PNG file.
        t: times ``(N,)`` (s).
        sols: surface ("plane", "quadric") -> ``Solution``.
        poses: surface -> the 6-D poses ``x6 (N, 6)`` (m, rad).

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    fig, axes = _figure(3, height=2.6)
    for name, sol in sols.items():
        for s, side in enumerate(("left", "right")):
            ls = "-" if s == 0 else "--"
            axes[0].plot(t, sol.hkp_force[:, s], lw=1.0, ls=ls, label=f"{name} {side}")
        axes[1].plot(t, 1e3 * poses[name][:, 2], lw=1.0, label=name)
        axes[2].plot(t, np.degrees(poses[name][:, 5]), lw=1.0, label=name)
    axes[0].set_ylabel("HKP force (N)")
    axes[0].axhline(0.0, color="k", lw=0.6)
    axes[1].set_ylabel("parasitic Z (mm)")
    axes[2].set_ylabel("parasitic gamma (deg)")
    axes[2].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_workspace(path: Path, mech: Mechanism, condyles: np.ndarray) -> Path:
    """The HKP surfaces over their ranges with the condyle paths (``rapm check --plot``).

    Top, per condyle: its surface of the condyle centre (Eq. 1's plane or the quadric of issue
    26) over ``hkp.x_range`` and its ``y_abs_range``, with the path of the condyle centre.
    Below, the side view: the surface's profile at the home condyle's ``Y`` and the path
    ``(X, Z)``, both as heights above the surface's tangent plane at the home contact
    (``Z - f(X0, Y0) - f_x(X0, Y0) (X - X0)``), where a plane is 0 and a quadric shows its bend.

    Args:
        path: the PNG file.
        mech: the mechanism.
        condyles: ``(N, 2, 3)`` condyle centres along the motion in ``{S}`` (m), left, right.

    Returns:
        ``path`` as a ``Path`` (PNG, written atomically).
    """
    import matplotlib

    from .surfaces import gradient, height, patch, side_y_range

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(9.0, 7.5))
    xs = np.linspace(*mech.hkp.x_range, 41)
    kind = "quadric" if mech.hkp.curved else "plane"
    for s, (side, colour) in enumerate((("left", "tab:green"), ("right", "tab:purple"))):
        c = mech.hkp.coefficients[s]
        P = 1e3 * condyles[:, s]
        ax3 = fig.add_subplot(2, 2, 1 + s, projection="3d")
        vertices, faces = patch(c, mech.hkp.x_range, side_y_range(mech.hkp.y_abs_range, s))
        v = 1e3 * vertices
        ax3.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=faces, color=colour, alpha=0.4)
        ax3.plot(P[:, 0], P[:, 1], P[:, 2], color="k", lw=1.2)
        ax3.set_title(f"{side} condyle: {kind} and the condyle path", fontsize=9)
        ax3.set_xlabel("X (mm)", fontsize=8)
        ax3.set_ylabel("Y (mm)", fontsize=8)
        ax3.set_zlabel("Z (mm)", fontsize=8)
        ax3.tick_params(labelsize=7)
        x0, y0 = (float(v) for v in mech.hkp.condyles[s, :2])
        z0, slope = float(height(c, x0, y0)), float(gradient(c, x0, y0)[0])

        def above(x, z):
            return 1e3 * (z - z0 - slope * (x - x0))

        ax = fig.add_subplot(2, 2, 3 + s)
        ax.plot(
            1e3 * xs,
            above(xs, height(c, xs, np.full_like(xs, y0))),
            color=colour,
            lw=2.0,
            label=f"surface at Y = {1e3 * y0:g} mm",
        )
        ax.plot(
            P[:, 0],
            above(condyles[:, s, 0], condyles[:, s, 2]),
            color="k",
            lw=1.0,
            label="condyle centre",
        )
        ax.set_xlabel("X (mm)")
        ax.set_ylabel("Z above the home tangent plane (mm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)
