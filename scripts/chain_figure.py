"""Draw one chain of the reference robot, labelled: ``docs/chain.png``.

The left masseter chain seen from the left (the X-Z plane of {S}; its shaft is almost along Y, so
the crank turns in the picture's plane), at the home pose, from the coordinates of
``models/rapm_reference.toml``: the actuator shaft at G with its axis Z_C, the crank G -> S0, the
coupler S0 -> M, the mandible with its condyle on the HKP plane, the frames {S} = {M} at home
and {C_i}. Run from the repository root: ``python scripts/chain_figure.py [OUT.png]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rapm_pin as rp  # noqa: E402

MM = 1000.0  # the figure is in millimetres


def main(out: Path) -> None:
    """Draw the figure into ``out``."""
    mech = rp.load_mechanism()
    chain = mech.chains[0]  # masseter_L
    ee, hkp = mech.end_effector, mech.hkp
    xz = lambda p: np.asarray(p)[[0, 2]] * MM  # noqa: E731  ({S} = {M} at home)
    G, S0, M = xz(chain.G), xz(chain.S0), xz(chain.M)
    T, incisor, bite = xz(hkp.condyle_left), xz(ee.incisor), xz(ee.bite_point)
    R_C = chain.R_C0  # columns X_C, Y_C, Z_C in {S}

    fig, ax = plt.subplots(figsize=(9, 7.2), dpi=120)
    # the HKP plane Z = p1 X + p2 over x_range (and a little beyond, dashed)
    xs = np.array(hkp.x_range)
    ax.plot(xs * MM, (hkp.p1 * xs + hkp.p2) * MM, color="tab:green", lw=4, solid_capstyle="butt")
    xw = np.array([hkp.x_range[0] - 0.008, hkp.x_range[1] + 0.008])
    ax.plot(xw * MM, (hkp.p1 * xw + hkp.p2) * MM, color="tab:green", lw=1, ls="--")
    ax.annotate(
        "HKP plane\nZ = p1 X + p2 (Eq. 1):\nthe condyle slides on it",
        xy=((xs.mean() + 0.004) * MM, (hkp.p1 * (xs.mean() + 0.004) + hkp.p2) * MM),
        xytext=(-44, 17),
        color="tab:green",
        arrowprops=dict(arrowstyle="-", color="tab:green"),
    )
    # the mandible (schematic outline through its real points)
    outline = np.array([T, [T[0] + 4, T[1] - 25], [T[0] + 14, -14], [30, -14], incisor])
    ax.plot(outline[:, 0], outline[:, 1], color="burlywood", lw=7, alpha=0.6, zorder=1)
    ax.add_patch(plt.Circle(T, 4, color="burlywood", zorder=2))
    # the chain: crank and coupler
    ax.plot(*np.column_stack([G, S0]), color="tab:blue", lw=5, zorder=3)
    ax.plot(*np.column_stack([S0, M]), color="tab:red", lw=3, zorder=3)
    ax.add_patch(plt.Circle(G, 2.2, fc="white", ec="k", lw=1.5, zorder=4))
    ax.plot(*G, "k.", ms=5, zorder=5)  # the shaft Z_C points (almost) out of the page
    for p in (S0, M):
        ax.add_patch(plt.Circle(p, 1.3, fc="k", zorder=5))

    # frames: {S} (= {M} at home) at O_M, {C_i} at G
    def arrow(origin, d, colour, label, length=10.0, shift=(0.0, 0.0)):
        d = np.asarray(d, float)
        ax.annotate(
            "",
            xy=origin + length * d,
            xytext=origin,
            arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.8),
            zorder=6,
        )
        ax.text(
            *(origin + (length + 2.5) * d + shift), label, color=colour, ha="center", va="center"
        )

    O = np.zeros(2)
    arrow(O, [1, 0], "k", "X")
    arrow(O, [0, 1], "k", "Z")
    ax.plot(*O, "ko", ms=4)
    ax.text(3, -3, "O_M: origin of {S} and {M}\n(they coincide at home)", va="top", fontsize=9)
    x_c = R_C[[0, 2], 0] / np.linalg.norm(R_C[[0, 2], 0])
    y_c = R_C[[0, 2], 1] / np.linalg.norm(R_C[[0, 2], 1])
    arrow(G, x_c, "tab:purple", "X_C (to S0)", 9, shift=(0.0, -5.0))
    arrow(G, y_c, "tab:purple", "Y_C", 9)
    ax.text(G[0] + 3.5, G[1] + 3.5, "{C_1} at G\nZ_C = axis (out of page)", color="tab:purple")

    def label(p, text, dx, dy, **kw):
        ax.annotate(text, xy=p, xytext=(p[0] + dx, p[1] + dy), fontsize=10, **kw)

    label(G, "G: actuator shaft", 4, -6)
    label(S0, "S0: crank tip at home\n(spherical joint S)", -17, 8)
    label(M, "M: coupler on the mandible\n(spherical joint)", 3, -9)
    label(T, "condyle T_L", -14, -9)
    label(incisor, "incisor", -8, 5)
    ax.plot(*bite, "x", color="saddlebrown", ms=8, mew=2)
    ax.plot(*incisor, "o", color="saddlebrown", ms=6)
    label(bite, "bite point", 2, -7)
    mid = 0.5 * (G + S0)
    ax.text(mid[0] + 1, mid[1] + 4.5, "crank", color="tab:blue", fontsize=11, weight="bold")
    mid = S0 + 0.3 * (M - S0)
    ax.text(mid[0] + 2, mid[1], "coupler", color="tab:red", fontsize=11, weight="bold")
    ax.set_aspect("equal")
    ax.set_xlabel("X (mm, anterior)")
    ax.set_ylabel("Z (mm, up)")
    ax.set_title(
        f"Chain {chain.name} of the reference robot at home, seen from the left (X-Z of {{S}})"
    )
    ax.grid(alpha=0.25)
    ax.set_xlim(-45, 80)
    ax.set_ylim(-30, 60)
    fig.tight_layout()
    fig.savefig(out)
    print(out)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/chain.png"))
