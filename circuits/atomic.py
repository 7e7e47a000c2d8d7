"""Files written whole or not at all: a temporary file beside the target, then a rename."""
from __future__ import annotations

import os
import tempfile
import threading
from pathlib import Path

__all__ = ["atomic_write_bytes", "file_mode", "atomic_directory", "atomic_files", "check_output_dir",
           "remove_stale_staging"]


def file_mode() -> int:
    """The mode a new file gets under the process's umask (0o644 under the usual 022).

    ``tempfile.mkstemp`` creates its files 0600 whatever the umask; a report copied to a shared
    folder must be readable as any other file the user writes.
    """
    return 0o666 & ~_umask()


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




def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    return fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def check_output_dir(path: Path | str, marker: str | None = None) -> Path:
    """Check that ``path`` can receive a multi-file output, before any work starts.

    It must be a folder (or not exist yet, below a writable folder) that is empty or holds an
    earlier output of the same kind (its ``marker`` file): the swap of :func:`atomic_directory`
    replaces the folder whole, so a folder of other files (``--out .``) is refused.

    Raises
    ------
    ValueError
        Naming the path and what is wrong with it.
    """
    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise ValueError(f"output folder must be a path, got {path!r}")
    p = Path(path)
    if "\x00" in str(p):
        raise ValueError(f"output folder {str(p)!r} holds a NUL character")
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise ValueError(f"output folder {str(p)!r} exists and is not a folder")
        if not os.access(p.parent if str(p.parent) else ".", os.W_OK | os.X_OK):
            raise ValueError(f"output folder {str(p)!r}: its parent {str(p.parent)!r} is not writable")
        if marker is not None and any(p.iterdir()) and not (p / marker).is_file():
            raise ValueError(f"output folder {str(p)!r} holds other files and no earlier {marker}; it is "
                             "replaced whole, so give an empty or new folder")
        return p
    ancestor = p.parent
    while not ancestor.exists():
        if ancestor == ancestor.parent:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"output folder {str(p)!r}: {str(ancestor)!r} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"output folder {str(p)!r}: {str(ancestor)!r} is not writable")
    return p


class atomic_directory:
    """Build a multi-file output in a temporary folder beside ``target``; swap it in whole on success.

    ``with atomic_directory("out/report", marker="report.json") as tmp:`` write everything into
    ``tmp``; when the block ends normally, ``tmp`` replaces ``target`` in one rename (an exchange
    on Linux; elsewhere two renames, the old folder kept aside until the new one is in place).
    An exception or an interrupt in the block removes ``tmp`` and leaves ``target`` as it was:
    the previous output, whole, or nothing.
    """

    def __init__(self, target: Path | str, marker: str | None = None):
        self.target = check_output_dir(target, marker)
        self.tmp: Path | None = None

    def __enter__(self) -> Path:
        import tempfile

        parent = self.target.parent
        parent.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(self.target)
        with _signals_held():  # an interrupt here would leave the folder behind
            self.tmp = Path(tempfile.mkdtemp(dir=parent, prefix=_staging_prefix(self.target), suffix=".tmp"))
            os.chmod(self.tmp, 0o777 & ~_umask())
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        with _signals_held():  # the swap and the clean-up run to their end; Ctrl-C comes after
            return self._finish(exc_type)

    def _finish(self, exc_type):
        import shutil

        tmp, target = self.tmp, self.target
        if exc_type is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            return False
        try:
            if target.is_dir() and not target.is_symlink():
                if _exchange(tmp, target):
                    shutil.rmtree(tmp, ignore_errors=True)  # now the old output
                    return False
                old = tmp.with_name(tmp.name[:-4] + ".old")
                os.replace(target, old)
                os.replace(tmp, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return False


def _staging_prefix(target: Path) -> str:
    # the writer's process id in the name: a folder left by a process that is gone (SIGKILL, a
    # power cut) is recognised, and removed, by the next run (remove_stale_staging)
    return f".{target.name}.{os.getpid()}-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0   # another user's process (or a number no process has): left alone if plausible
    return True


def remove_stale_staging(target: Path | str) -> list[Path]:
    """Remove the staging folders of ``target`` (:class:`atomic_directory`, :class:`atomic_files`)
    that a process no longer running left beside it; return what was removed. A SIGTERM or Ctrl-C
    cleans its own staging folder; only a SIGKILL or a crash of the machine leaves one."""
    import re
    import shutil

    target = Path(target)
    pattern = re.compile(r"\." + re.escape(target.name) + r"\.(\d+)-.*\.(tmp|old)")
    removed = []
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if not m or int(m.group(1)) == os.getpid() or _alive(int(m.group(1))):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink() and entry.stat().st_uid == os.geteuid():
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
        except OSError:
            pass
    return removed


class atomic_files:
    """Write a set of files into the folder ``target`` whole or not at all, beside what it holds.

    ``with atomic_files("out/identify") as tmp:`` write the set into ``tmp`` (a staging folder
    beside ``target``); when the block ends normally, each file is moved into ``target`` (renames
    on one file system, with the signals held: no space needed, no interrupt between them), and
    files of ``target`` that are not in the set are left alone (``identify swing`` and ``identify
    ramp`` share a folder). A failure while writing (a full disk) or an interrupt removes ``tmp``
    and leaves ``target`` as it was. Subfolders of ``tmp`` are moved as wholes.
    """

    def __init__(self, target: Path | str):
        self.target = Path(target)
        if self.target.exists() and not self.target.is_dir():
            raise ValueError(f"output folder {str(self.target)!r} exists and is not a folder")
        check_output_dir(self.target)
        self.tmp: Path | None = None
        self.moved: list[Path] = []

    def __enter__(self) -> Path:
        self.target.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(self.target)
        with _signals_held():
            self.tmp = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=_staging_prefix(self.target),
                                             suffix=".tmp"))
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        import shutil

        with _signals_held():
            try:
                if exc_type is None:
                    for entry in sorted(self.tmp.iterdir()):
                        dest = self.target / entry.name
                        if entry.is_dir() and dest.is_dir() and not dest.is_symlink():
                            shutil.rmtree(dest)
                        os.replace(entry, dest)
                        self.moved.append(dest)
            finally:
                shutil.rmtree(self.tmp, ignore_errors=True)
        return False


class _signals_held:
    """Hold SIGINT, SIGTERM, SIGALRM and SIGHUP (main thread, POSIX) for a short critical section."""

    SIGNALS = ("SIGINT", "SIGTERM", "SIGALRM", "SIGHUP")

    def __enter__(self):
        import signal
        import threading

        self.old = None
        if hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread():
            sigs = {getattr(signal, n) for n in self.SIGNALS if hasattr(signal, n)}
            self.old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            import signal

            signal.pthread_sigmask(signal.SIG_SETMASK, self.old)
        return False


_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    """The process's umask, read without changing it where the kernel says it (Linux 4.7+:
    /proc/self/status). os.umask can only be read by setting it: between its two calls every
    thread's new files get umask 0, and a report writing from several threads wrote a figure 0666."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:  # elsewhere: the swap, at least not raced by this module's other writers
        mask = os.umask(0)
        os.umask(mask)
    return mask
