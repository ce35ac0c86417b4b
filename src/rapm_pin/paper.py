"""The figures the paper publishes (Table 1 and the text around it), in one place.

Every report that sets our results beside the paper's (``rapm compare``, ``rapm demo``, the
benchmark) reads them from here, with ``PROVENANCE``: what the paper gives and what it does not,
so that nobody expects the packaged reference robot to reproduce the paper's ``F``
(docs/reference.md tells the whole story).
"""

from __future__ import annotations

#: Matlab run time (s) of the DeNOC over the 5 s chew at 1 kHz (Table 1; i7-8700K, 3.7 GHz).
TIME_S = {"RAPM": 22.709, "6RSS": 2.526}
#: Samples of that run (5 s at 1 kHz, both ends included).
SAMPLES = 5001
#: Figure of merit ``F`` of Eq. (39): the mean over samples of ``||tau||_2`` (N*m, Table 1).
F = {"RAPM": 0.1985, "6RSS": 0.2727}
#: ``F_6RSS / F_RAPM`` as the paper states it ("1.37 times").
F_RATIO = 1.37
#: Table 1's "number of matrices decomposed from the NOC" (Eq. 26: ``T_h T_d J_theta1`` for the
#: RAPM, ``T_h T_d`` for the 6RSS).
NOC_MATRICES = {"RAPM": 3, "6RSS": 2}

#: What the paper publishes of its robot and its run, and what it does not.
PROVENANCE = {
    "paper_gives": [
        "the structure (six RSS chains, two point-contact HKPs, 4 DOF)",
        "the condyle planes and their ranges (Eq. 1)",
        "the model (Eqs. 2-38) and F (Eq. 39)",
        "Table 1",
        "the incisor path and the bite force as plots only (Figs. 2, 3)",
    ],
    "paper_does_not_give": [
        "masses or inertias",
        "chain geometry (G, axis, S0, M)",
        "condyle, incisor or bite points",
        "chew as numbers",
    ],
    "this_package": (
        "the reference robot (models/rapm_reference.toml: the planes of Eq. 1, every other "
        "number chosen for a jaw-sized robot) and the reference chew "
        "(rapm_pin.trajectory.reference_trajectory, analytic) are this package's own, so F is "
        "not the paper's: only F_RAPM < F_6RSS carries over"
    ),
}


def table_1() -> dict:
    """The paper's Table 1 as JSON-ready data.

    Returns:
        ``time_s`` (MATLAB, per mechanism), ``samples``, ``F`` (N*m, Eq. 39), ``F_ratio`` and
        ``noc_matrices``.
    """
    return {
        "time_s": dict(TIME_S),
        "samples": SAMPLES,
        "F": dict(F),
        "F_ratio": F_RATIO,
        "noc_matrices": dict(NOC_MATRICES),
    }
