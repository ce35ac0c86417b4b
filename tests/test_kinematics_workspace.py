"""``kinematics.workspace``: the kernels' flags and condition numbers as ``WorkspaceError``.

Messages name the first bad sample by its local index (0 = the first row given); a caller on a
slice shifts it once with ``WorkspaceError.shifted``.
"""

import numpy as np
import pytest

import rapm_pin as rp
from rapm_pin import kinematics


def test_workspace_errors(mech):
    q = np.zeros((3, 4))
    q[2, 0] = 0.05  # far beyond what the couplers reach
    with pytest.raises(rp.WorkspaceError, match=r"^sample 2: chain \w+: no real crank solution"):
        kinematics.inverse_kinematics(mech, q)
    q = np.zeros((2, 4))
    q[1, 0] = -0.003  # condyles pushed behind x_range
    with pytest.raises(
        rp.WorkspaceError,
        match=r"^sample 1: left condyle at X = -0\.029 m, Y = 0\.072 m is outside hkp\.x_range",
    ):
        kinematics.inverse_kinematics(mech, q)
    J = np.tile(np.eye(6), (3, 1, 1))
    Jt = np.tile(np.eye(6)[:, :4], (3, 1, 1))
    Jt[2, :, 3] = Jt[2, :, 2]
    with pytest.raises(
        rp.WorkspaceError, match=r"^sample 2: all chains: J_theta1 is singular \(cond = "
    ) as err:
        kinematics.check_conditioning(mech, J, Jt)
    assert err.value.sample == 2


def test_errors_on_a_slice_carry_local_indices_shifted_once(mech):
    q = np.zeros((5, 4))
    q[3, 0] = 0.05
    with pytest.raises(rp.WorkspaceError) as whole:
        kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q))
    with pytest.raises(rp.WorkspaceError) as part:
        kinematics.chain_kinematics(mech, kinematics.ee_motion(mech, q[2:]))
    assert (whole.value.sample, part.value.sample) == (3, 1)
    assert str(part.value).startswith("sample 1: chain ")
    shifted = part.value.shifted(2)
    assert (str(shifted), shifted.sample) == (str(whole.value), 3)
