"""One sample or a batch: the input convention of every function of ``rapm_pin.kinematics``.

Each function accepts one sample ``(width,)`` or ``N`` samples ``(N, width)`` and answers in
kind; the arrays handed to the kernels always carry the leading sample axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import OptionError


def as_batch(a: ArrayLike, width: int, name: str) -> tuple[np.ndarray, bool]:
    """Return ``a`` as a float ``(N, width)`` array and whether it was a single sample.

    Args:
        a: array-like of shape ``(width,)`` (one sample) or ``(N, width)``.
        width: the number of columns expected (4 for ``q``, 6 for ``x6`` or ``theta``).
        name: the argument's name, for the message.

    Returns:
        ``(batch, single)``: the ``(N, width)`` float array and True for a ``(width,)`` input.

    Raises:
        OptionError: ``a`` has another shape or is not numbers (the message names ``name``).
    """
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be numbers of shape ({width},) or (N, {width})") from None
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise OptionError(f"{name} must have shape ({width},) or (N, {width}), got {np.shape(a)}")
    return arr, single


def unbatch(x: np.ndarray, single: bool) -> np.ndarray:
    """Undo ``as_batch`` on a result.

    Args:
        x: ``(N, ...)`` result.
        single: the flag returned by ``as_batch`` for the input.

    Returns:
        ``x[0]`` for a single-sample input, else ``x``.
    """
    return x[0] if single else x
