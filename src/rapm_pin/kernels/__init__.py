"""One source of the per-sample mathematics, as numba kernels (``jit``: how they are compiled).

- ``jit``: how a kernel is compiled (``kernel``: no reference counting; ``runtime_kernel``);
- ``layout``: the column layout of the packed arrays (compile-time constants; imports nothing);
- ``params``: the mechanism's constants packed once into contiguous arrays (``pack``);
- ``task``: Eq. (5) with its derivatives and the end-effector motion;
- ``chains``: closed-form crank inverse kinematics (home branch) and the chain quantities;
- ``checks``: workspace and conditioning checks as flags (kernels never raise);
- ``dynamics``: DeNOC terms, minimum-norm torques (Eq. 38), HKP forces, 6RSS torques;
- ``fk``: warm-started Gauss-Newton forward kinematics;
- ``batch``: the same kernels looped over samples (``rapm_pin.kinematics``/``denoc`` call these);
- ``workspace``: the single-sample kernels' workspace, one structref listed once (``FIELDS``);
- ``online``: one compiled call from encoder state to torques (``rapm_pin.online``);
- ``plant``: the lean plant's forward dynamics with friction (``simulation.LeanPlant``);
- ``points``: the Pinocchio layer's point rows on Pinocchio's outputs (``closed_loop.points``:
  frame positions, row Jacobians, joint and point motions; no kinematics of its own).

Kernels write into arrays they are given and allocate nothing; the division-by-zero model is
numpy's (NaN/inf, flagged by the checks) so a kernel never raises.

Development note: numba's cache (``__pycache__/*.nbi, *.nbc`` here) is invalidated by numba only
when the file that defines a compiled function changes, not when a kernel it calls from another
file or ``layout``'s constants change; ``rapm_pin.numba_cache`` (run by ``import rapm_pin``)
covers that: a stamp of the SHA-256 of every kernel source in each cache directory, and an
emptied cache where it differs (the next run then compiles again, 80-90 s).
"""


def cache_is_cold() -> bool:
    """Whether the next solve compiles the kernels (numba's on-disk cache holds none yet).

    Looks for the cache index of a few kernels every command runs (``batch.denoc``,
    ``batch.chain_kinematics``, ``online.inverse_dynamics``) where numba keeps it (next to the
    sources, or ``NUMBA_CACHE_DIR``). A fresh install compiles for ~85 s on first use.

    Returns:
        True when an index is missing or empty (False also when numba's cache cannot be
        inspected).
    """
    try:
        from . import batch, online

        dispatchers = (batch.denoc, batch.chain_kinematics, online.inverse_dynamics)
        # an index that is missing or empty (``numba_cache.refresh`` flushes a stale one to empty)
        return any(not d._cache._cache_file._load_index() for d in dispatchers)
    except Exception:  # numba's private cache layout changed: no message rather than a wrong one
        return False
