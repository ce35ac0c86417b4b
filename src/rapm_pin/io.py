"""Atomic output: write to a temporary file in the target directory, then rename.

The temporary file is created with mode ``0o666`` filtered by the process umask (as ``open``
does), so results get the permissions the user's umask asks for; it is removed on any
exception, including ``KeyboardInterrupt`` and the ``Terminated`` the CLI raises on SIGTERM.
"""

from __future__ import annotations

import io
import os
import secrets
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: Suffix of the temporary files ``atomic_write`` creates beside their target.
TMP_SUFFIX = ".tmp"


def _temporary_path(path: Path) -> Path:
    """Create an empty, exclusive temporary file beside ``path`` (mode 0o666 & ~umask)."""
    while True:
        tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{TMP_SUFFIX}"
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and move the result onto ``path``; nothing is left on failure.

    Args:
        path: the target file (its directory is created).
        write: writes the content to the temporary path it is given (same directory).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = _temporary_path(path)
    try:
        write(tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Args:
        path: the target file.
        text: its content.
    """
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    Args:
        path: the target file.
        data: its content.
    """
    atomic_write(path, lambda p: p.write_bytes(data))


#: Rows formatted at a time by ``write_csv``: the text and the stacked block stay a few MB.
CSV_CHUNK_ROWS = 16384


def write_csv(
    path: Path,
    header: list[str],
    columns: list[np.ndarray],
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Write the same table as ``csv_text`` to ``path`` atomically, streamed to the file.

    The columns are stacked and formatted ``CSV_CHUNK_ROWS`` rows at a time, so the memory
    beyond the columns themselves is bounded (no copy of the whole table, no text of it).

    Args:
        path: the target file.
        header: the column names.
        columns: arrays ``(N,)`` or ``(N, k)``, stacked side by side (``N`` rows).
        progress: ``progress(rows_written, N)`` after each chunk, or None.
    """
    n = np.shape(columns[0])[0]

    def write(p: Path) -> None:
        with open(p, "w", encoding="utf-8", newline="") as f:
            f.write(",".join(header) + "\n")
            row = None
            for a in range(0, n, CSV_CHUNK_ROWS):
                data = np.column_stack([c[a : a + CSV_CHUNK_ROWS] for c in columns])
                if row is None:  # one %-format of the whole block: savetxt's text, faster
                    row = ",".join(["%.17g"] * data.shape[1]) + "\n"
                f.write((row * data.shape[0]) % tuple(data.ravel().tolist()))
                if progress is not None:
                    progress(min(n, a + CSV_CHUNK_ROWS), n)

    atomic_write(path, write)


def csv_text(header: list[str], columns: list[np.ndarray]) -> str:
    """A CSV table: the header line, then the columns at full precision (``%.17g``).

    Args:
        header: the column names.
        columns: arrays ``(N,)`` or ``(N, k)``, stacked side by side (``N`` rows).

    Returns:
        The text.
    """
    data = np.column_stack(columns)
    out = io.StringIO()
    out.write(",".join(header) + "\n")
    np.savetxt(out, data, delimiter=",", fmt="%.17g")
    return out.getvalue()
