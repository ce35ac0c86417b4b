"""Read-only arrays for the frozen dataclasses (``Mechanism``, ``Trajectory``, ...).

Its own module, importing numpy only: ``mechanism`` (which must stay below the kernels) and
``trajectory`` both use it, and ``spatial`` (geometry) pulls in the compiled kernels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def frozen_array(a: ArrayLike) -> np.ndarray:
    """A float copy of ``a`` that cannot be written to.

    Args:
        a: anything ``np.array`` accepts (array, nested sequence, number).

    Returns:
        A new float array of ``a``'s shape with ``writeable = False``, so a frozen dataclass
        that holds it stays immutable and its cached properties stay valid.
    """
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out
