"""Never worse than the nominal file, per task coordinate, on the data (issue 22).

The defect: noise-free data of the nominal robot itself, angles only (rates and accelerations
from the spline), were fitted worse than the nominal file explains them (10 s excitation: the
written model's roll residual 0.64 % against the nominal's 0.007 %, refused; on the 2 s
excitation here 7 to 22 times the nominal's residual in every coordinate, accepted because below
the 0.1 % floor). Now the estimate is constrained per coordinate and the file's bodies are
blended toward the nominal where they would fit worse.
"""

import json

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin.identification import mechanism_parameters
from rapm_pin.identification.checks import validation_cause
from rapm_pin.identification.estimation import _never_worse, largest_blend
from rapm_pin.identification.run import excite, identify_files
from rapm_pin.io import write_csv

#: Rounding allowance of "never worse" (relative residuals compared).
ROUNDING = 1e-9


@pytest.fixture(scope="module")
def nominal_angles(mech, tmp_path_factory):
    """A short excitation of the nominal robot: its exact angles (no rates) and torques."""
    root = tmp_path_factory.mktemp("nominal")
    robot = rp.mechanism.reference_mechanism_path()
    excite(robot, root / "exc", duration=2.0, harmonics=3, max_iter=3)
    traj = rp.read_trajectory_csv(root / "exc" / "trajectory.csv")
    sol = rp.inverse_dynamics(mech, traj)
    names = mech.chain_names
    write_csv(root / "joints.csv", ["t", *[f"theta_{n}" for n in names]], [sol.t, sol.theta])
    write_csv(root / "torques.csv", ["t", *names], [sol.t, sol.tau])
    report = identify_files(robot, root / "joints.csv", root / "torques.csv", root / "out")
    return root, report


def test_nominal_robot_angles_only_is_accepted_and_never_worse(mech, nominal_angles):
    """Accepted, and every coordinate fitted at least as well as by the nominal file.

    The identified base parameters and the written file's bodies alike, by the report and by
    the written file's own parameters on the job's regression.
    """
    root, report = nominal_angles
    assert (root / "out" / "identified.toml").exists()
    assert report["warnings"] == []
    fit = report["fit_errors"]
    for c in ("X", "Y", "alpha", "beta"):
        nominal = fit["nominal"]["by_coordinate"][c]
        assert fit["identified"]["by_coordinate"][c] <= nominal * (1 + ROUNDING), c
        assert fit["consistent"]["by_coordinate"][c] <= nominal * (1 + ROUNDING), c
    assert json.loads((root / "out" / "identification.json").read_text()) == report
    held = report["prior"]["never_worse"]
    assert set(held) == {"multipliers", "binding", "estimate_blend", "consistent_blend"}
    assert 0.0 <= held["consistent_blend"] <= 1.0 and 0.0 <= held["estimate_blend"] <= 1.0
    assert report["prior"]["from_prior"] + report["prior"]["from_data"] == 42
    # the file holds what the report calls consistent: its masses between nominal and fit
    identified = rp.load_mechanism(root / "out" / "identified.toml")
    t = held["consistent_blend"]
    assert identified.end_effector.mass == pytest.approx(
        mech.end_effector.mass * (1 - t) + t * identified.end_effector.mass
    )
    assert np.all(mechanism_parameters(identified)[:1] > 0)


def test_the_estimate_is_held_where_a_coordinate_would_be_worse():
    """The constrained estimate: no coordinate fitted worse than by ``x0``.

    Coordinate 0 carries an effect of its own (a shift ``v`` of the parameters only it sees)
    and dominates the objective: unconstrained, the neglected coordinate 1 is fitted worse than
    by ``x0``. Constrained: every coordinate at most as far as ``x0``'s, a binding one (positive
    multiplier) exactly as far, and the objective above the unconstrained minimum.
    """
    rng = np.random.default_rng(3)
    N, n = 400, 6
    Ys = rng.standard_normal((N, 4, n))
    x_true = rng.standard_normal(n)
    y = Ys @ x_true + 0.1 * rng.standard_normal((N, 4))
    y[:, 0] += Ys[:, 0, :] @ (0.5 * rng.standard_normal(n))
    weights = np.array([1.0, 1e-3, 1.0, 1.0])
    A = (Ys * np.sqrt(weights)[None, :, None]).reshape(-1, n)
    b = (y * np.sqrt(weights)).reshape(-1)
    H0 = A.T @ A
    x_free = np.linalg.solve(H0, A.T @ b)
    x0 = x_true + 0.01 * rng.standard_normal(n)  # a good nominal

    def sq(x):
        return np.sum((Ys @ x - y) ** 2, 0)

    assert sq(x_free)[1] > sq(x0)[1]  # the defect: the neglected coordinate is worse
    x, mu, t, H = _never_worse(Ys, y, H0, x_free, x0)
    assert np.all(sq(x) <= sq(x0) * (1 + ROUNDING))
    assert np.any(mu > 0) and t == pytest.approx(1.0, abs=1e-6)
    for j in range(4):
        if mu[j] > 0:  # binding: exactly as well as x0
            assert sq(x)[j] == pytest.approx(sq(x0)[j], rel=1e-6)
    assert (x - x_free) @ H0 @ (x - x_free) > 0
    assert H.shape == (n, n) and np.all(np.linalg.eigvalsh(H) > 0)
    # already never worse: unchanged
    x2, mu2, t2, _ = _never_worse(Ys, y, H0, x0, x0)
    assert np.array_equal(x2, x0) and not mu2.any() and t2 == 1.0


def test_largest_blend():
    """``|r0 + t d| <= |r0|`` per column, with equality at the binding one."""
    rng = np.random.default_rng(1)
    r0 = rng.standard_normal((200, 3))
    d = rng.standard_normal((200, 3))
    d[:, 0] = -0.5 * r0[:, 0]  # improves column 0 at every t <= 1
    t = largest_blend(r0, d)
    norms = np.linalg.norm(r0 + t * d, axis=0) / np.linalg.norm(r0, axis=0)
    assert 0 < t < 1 and np.all(norms <= 1 + 1e-12) and norms.max() == pytest.approx(1.0)
    assert largest_blend(r0, -0.5 * r0) == 1.0
    assert largest_blend(r0, r0) == 0.0  # worse at any step: the nominal itself


def test_validation_cause():
    """Models that miss alike by a downward bite force: named; a model that fits: no hint."""
    rng = np.random.default_rng(2)
    N = 300
    bite_map = rng.standard_normal((N, 4, 3))
    force = np.column_stack(
        [0.1 * rng.standard_normal(N), 0.1 * rng.standard_normal(N), -np.ones(N)]
    )
    model = rng.standard_normal((N, 4))
    measured = model + np.einsum("nij,nj->ni", bite_map, force)
    predicted = {"identified": model * 1.01, "nominal": model}
    hint = validation_cause(measured, predicted, bite_map, bite_given=False)
    assert "a bite force was present but not given?" in hint and "alike" in hint
    assert "bite force was present" not in validation_cause(measured, predicted, bite_map, True)
    assert (
        validation_cause(measured, {"identified": measured, "nominal": model}, bite_map, False)
        is None
    )
