"""numba's on-disk cache, invalidated by a hash of every kernel's source (issue 25).

numba keys a cached function by the modification time and size of the file that defines it
(numba's documentation, "Cache invalidation"): a change of a kernel it calls from another file,
or of the compile-time constants of ``kernels.layout``, goes unseen, and the cached machine
code of the caller, with the old callee inlined, runs on. So every cache directory that holds
this package's kernels carries a stamp, ``rapm_pin_kernels.sha256``: the SHA-256 of the sources
of ``KERNEL_MODULES``. ``refresh`` (run by ``import rapm_pin``, before any kernel is called)
compares it with the sources in use and, where it differs, empties the cache index of every
kernel in that directory (numba's ``flush``: the next call compiles again and writes a fresh
index) and writes the new stamp. The check costs the hashing of ~200 kB of source at import.

Every directory numba caches in is covered (``__pycache__`` beside the sources, or
``NUMBA_CACHE_DIR``, or the user-wide cache), as numba's own locator reports it.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from numba.core.dispatcher import Dispatcher

#: The modules whose sources the compiled kernels depend on: every module that defines a cached
#: kernel, and ``kernels.layout`` (the column constants the kernels compile in).
KERNEL_MODULES = (
    "rapm_pin.friction",
    "rapm_pin.sanity",
    "rapm_pin.kernels.layout",
    "rapm_pin.kernels.jit",
    "rapm_pin.kernels.workspace",
    "rapm_pin.kernels.params",
    "rapm_pin.kernels.task",
    "rapm_pin.kernels.chains",
    "rapm_pin.kernels.checks",
    "rapm_pin.kernels.dynamics",
    "rapm_pin.kernels.distribution",
    "rapm_pin.kernels.fk",
    "rapm_pin.kernels.batch",
    "rapm_pin.kernels.online",
    "rapm_pin.kernels.plant",
    "rapm_pin.kernels.points",
    "rapm_pin.kernels.closed_loop",
)

#: The stamp's file name in each cache directory.
STAMP = "rapm_pin_kernels.sha256"


def source_salt(modules: Sequence[ModuleType]) -> str:
    """The SHA-256 of the modules' source files, in the order given.

    Args:
        modules: imported modules.

    Returns:
        The hex digest over each module's name and source bytes.
    """
    digest = hashlib.sha256()
    for module in modules:
        digest.update(module.__name__.encode())
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()


def cached_kernels(modules: Sequence[ModuleType]) -> list[Dispatcher]:
    """The ``@njit(cache=True)`` functions that the modules define (not those they import).

    Args:
        modules: imported modules.

    Returns:
        The numba dispatchers with an on-disk cache.
    """
    found = []
    for module in modules:
        for value in vars(module).values():
            if (
                isinstance(value, Dispatcher)
                and value.__module__ == module.__name__
                and hasattr(value._cache, "_cache_path")  # NullCache: cache=False
            ):
                found.append(value)
    return found


def refresh(module_names: Sequence[str] = KERNEL_MODULES) -> list[str]:
    """Empty the cache of the kernels wherever its stamp is not the hash of today's sources.

    Args:
        module_names: the modules hashed and whose kernels' caches are checked.

    Returns:
        The cache directories that were emptied (their stamp was missing or different).
    """
    modules = [importlib.import_module(name) for name in module_names]
    salt = source_salt(modules)
    by_directory: dict[str, list[Dispatcher]] = {}
    for kernel in cached_kernels(modules):
        by_directory.setdefault(kernel._cache._cache_path, []).append(kernel)
    emptied = []
    for directory, kernels in by_directory.items():
        stamp = Path(directory) / STAMP
        try:
            if stamp.read_text().strip() == salt:
                continue
        except OSError:
            pass  # no stamp yet: whatever is cached there may be stale
        try:
            for kernel in kernels:
                kernel._cache.flush()  # an empty index: the next call compiles and re-indexes
            stamp.parent.mkdir(parents=True, exist_ok=True)
            partial = stamp.with_name(f"{STAMP}.{os.getpid()}.tmp")
            partial.write_text(salt + "\n")
            os.replace(partial, stamp)
        except OSError:
            continue  # a read-only cache directory: numba cannot write there either
        emptied.append(directory)
    return emptied
