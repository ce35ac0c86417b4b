"""Checks of the arguments of :class:`~.model.ConstrainedModel`'s methods, before Pinocchio runs.

Every public method converts its arrays here: numbers only (no strings, no ragged lists), the
shape it needs, finite values, configurations with unit quaternions, frame ids of the model,
the same sample count across a batch. A failure is an :class:`~rapm_pin.errors.ArgumentError`
whose message starts with ``"<method>: <argument>: "``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..errors import ArgumentError

if TYPE_CHECKING:
    from .rows import ConstraintStack

#: quaternions of a configuration must have unit norm to this (``pin.isNormalized``)
QUATERNION_TOL = 1e-8


def numbers(where: str, name: str, x: object, shape: tuple) -> np.ndarray:
    """``x`` as a float array of ``shape``, finite (``-1`` in ``shape``: any size there).

    Args:
        where: the method, for the message.
        name: the argument, for the message.
        x: what the caller passed.
        shape: the expected shape.

    Returns:
        A float array (a copy only when ``x`` is not one already).

    Raises:
        ArgumentError: not an array of numbers, another shape, NaN or infinite values.

    """
    if isinstance(x, np.ndarray) and x.dtype == np.float64:
        array = x
    else:
        try:
            array = np.asarray(x)
        except (ValueError, TypeError) as exc:
            raise ArgumentError(f"{where}: {name}: not an array of numbers ({exc})") from exc
        if array.dtype.kind not in "iuf":
            raise ArgumentError(
                f"{where}: {name}: not an array of numbers (ragged or of {array.dtype} values)"
            )
        array = array.astype(float)
    if array.ndim != len(shape) or any(e not in (-1, g) for e, g in zip(shape, array.shape)):
        expected = "(" + ", ".join("N" if e == -1 else str(e) for e in shape)
        expected += ",)" if len(shape) == 1 else ")"
        raise ArgumentError(f"{where}: {name}: shape {array.shape}, expected {expected}")
    if not np.isfinite(array).all():
        index = np.unravel_index(int(np.argmax(~np.isfinite(array))), array.shape)
        where_bad = index[0] if len(index) == 1 else tuple(int(i) for i in index)
        raise ArgumentError(f"{where}: {name}: not finite ({array[index]} at index {where_bad})")
    return array


def configurations(where: str, name: str, model: pin.Model, Q: object, batch: bool) -> np.ndarray:
    """Configurations: ``(nq,)`` (or ``(N, nq)`` with ``batch``), finite, unit quaternions.

    Args:
        where: the method.
        name: the argument.
        model: the tree.
        Q: what the caller passed.
        batch: one configuration per row.

    Returns:
        The float array.

    Raises:
        ArgumentError: see :func:`numbers`; a quaternion of non-unit norm (sample named).

    """
    Q = numbers(where, name, Q, (-1, model.nq) if batch else (model.nq,))
    if model.nq != model.nv:  # only then are there quaternions (or unit complex numbers)
        for n, q in enumerate(Q if batch else [Q]):
            if not pin.isNormalized(model, q, QUATERNION_TOL):
                sample = f"sample {n}: " if batch else ""
                raise ArgumentError(
                    f"{where}: {name}: {sample}a quaternion of the configuration does not have "
                    "unit norm (normalize it, e.g. with pin.normalize)"
                )
    return Q


def positive(where: str, name: str, x: object) -> float:
    """A positive finite number.

    Args:
        where: the method.
        name: the argument.
        x: what the caller passed.

    Returns:
        ``float(x)``.

    Raises:
        ArgumentError: not a number, or not positive and finite.

    """
    if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
        raise ArgumentError(f"{where}: {name}={x!r}: not a number")
    if not (math.isfinite(float(x)) and x > 0):
        raise ArgumentError(f"{where}: {name}={x!r}: not positive and finite")
    return float(x)


def point_forces(
    where: str, cm: ConstraintStack, forces: Iterable, n_samples: int | None
) -> list[tuple[int, np.ndarray]]:
    """External point forces ``[(frame_id, f)]``: frames of the model, ``f (3,)`` or ``(N, 3)``.

    Args:
        where: the method.
        cm: the model (its frames).
        forces: what the caller passed.
        n_samples: ``None`` for one state (``f (3,)``), else the batch's ``N``.

    Returns:
        The forces with ``int`` frame ids and float arrays.

    Raises:
        ArgumentError: not a list of pairs, an unknown frame, a force of the wrong shape.

    """
    try:
        pairs = list(forces)
    except TypeError as exc:
        raise ArgumentError(f"{where}: forces: not a list of (frame_id, force) pairs") from exc
    checked = []
    for k, pair in enumerate(pairs):
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            raise ArgumentError(f"{where}: forces[{k}]: not a (frame_id, force) pair")
        frame_id, f = pair
        if isinstance(frame_id, bool) or not isinstance(frame_id, (int, np.integer)):
            raise ArgumentError(f"{where}: forces[{k}]: frame id {frame_id!r} is not an integer")
        if not 0 <= frame_id < cm.model.nframes:
            raise ArgumentError(
                f"{where}: forces[{k}]: no frame {frame_id} in the model "
                f"(ids 0..{cm.model.nframes - 1})"
            )
        shape = (3,) if n_samples is None else (n_samples, 3)
        checked.append((int(frame_id), numbers(where, f"forces[{k}] force", f, shape)))
    return checked
