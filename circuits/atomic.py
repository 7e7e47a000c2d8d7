"""Files written whole or not at all: a temporary file beside the target, then a rename."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "file_mode"]


def file_mode() -> int:
    """The mode a new file gets under the process's umask (0o644 under the usual 022).

    ``tempfile.mkstemp`` creates its files 0600 whatever the umask; a report copied to a shared
    folder must be readable as any other file the user writes.
    """
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path | str, data: bytes):
    """Write ``data`` to ``path`` through a temporary file and a rename: never half a file.

    The one implementation in the project (``pendulab.analysis.jsonio`` re-exports it); it lives here, the
    lowest layer, because writing the decks needs it and ``circuits`` imports nothing above it. The file
    gets the mode the user's umask gives a new file (:func:`file_mode`), not mkstemp's 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, file_mode())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


