"""How the package compiles its kernels: the two numba decorators, listed once.

``kernel``: a per-sample kernel, compiled without numba's reference counting (its runtime,
NRT). With the runtime, every array a compiled function receives costs an atomic increment at
entry and a decrement at exit, and numba does not prune them across calls: in the DeNOC batch
they were about 40 % of the time (issue 25: 0.85 against 0.52 ``rnea`` units a sample, the same
numbers bit for bit). Such a kernel only borrows the arrays of its caller, which keeps them
alive for the call: it creates no array and returns none (numba refuses to compile one that
does), and it copies arrays element by element (``a[:] = b`` needs the runtime).

``runtime_kernel``: a kernel that needs the runtime: it creates arrays (the loops over samples
and their scratch, the quadric's parasitic solve, the workspace) or reads the workspace
structref (``kernels.online``, ``kernels.plant``: its attribute access takes a reference). Both
set the runtime explicitly: a compiled callee that does not inherits its caller's setting.

Both cache their machine code (``numba_cache`` guards it) and take numpy's division model
(NaN/inf, flagged by the checks; a kernel never raises) unless told otherwise.
"""

from __future__ import annotations

from collections.abc import Callable

from numba import njit

_KERNEL = {"cache": True, "error_model": "numpy", "_nrt": False}
_RUNTIME = {"cache": True, "error_model": "numpy", "_nrt": True}


def kernel(fn: Callable | None = None, /, **options) -> Callable:
    """``@kernel`` or ``@kernel(error_model=...)``: a per-sample kernel (no reference counting)."""
    compile_ = njit(**{**_KERNEL, **options})
    return compile_ if fn is None else compile_(fn)


def runtime_kernel(fn: Callable | None = None, /, **options) -> Callable:
    """``@runtime_kernel`` or ``@runtime_kernel(...)``: a kernel that needs numba's runtime."""
    compile_ = njit(**{**_RUNTIME, **options})
    return compile_ if fn is None else compile_(fn)
