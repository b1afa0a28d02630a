"""Writing output files safely: one atomic writer for the whole package.

An output replaces only a regular file: a directory, a device, a FIFO or a symlink at the path is
an OutputError (run as root, a rename over /dev/full would turn the device into a file). The data
go to a temporary file beside the target, are flushed to disk and renamed over it only when
complete; the temporary file is removed on any error or interrupt, and a write error (a full
disk) is an OutputError naming the file."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

from .errors import OutputError

TEMP_PREFIX = ".sumo-crossroads-"


def check_output_target(path: str | os.PathLike) -> Path:
    """`path` as a Path if it is absent or a regular file (not a symlink); else OutputError."""
    target = Path(path)
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        raise OutputError(f"{target} is a symlink: outputs replace only regular files")
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{target} is a directory: outputs replace only regular files")
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{target} is not a regular file (a device or a pipe): outputs replace only regular files")
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, data: str | bytes | Callable[[str], None]) -> Path:
    """Write `data` (text, bytes, or a function writing the file whose name it is given) to
    `path` through a temporary file renamed over it when complete; return the path."""
    target = check_output_target(path)
    folder = target.parent
    if not folder.is_dir():
        raise OutputError(f"cannot write {target}: folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{target.name}.", suffix=target.suffix or ".tmp", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    try:
        try:
            if callable(data):
                os.close(fd)
                fd = -1
                data(tmp)
                fd = os.open(tmp, os.O_RDONLY)
            else:
                raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
                view = memoryview(raw)
                while view:
                    view = view[os.write(fd, view):]
            os.fsync(fd)  # a full disk shows here at the latest, not as a truncated file later
        finally:
            if fd >= 0:
                os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the file the usual mode
        check_output_target(target)  # a symlink or device may have appeared meanwhile
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


class DirLock:
    """An exclusive lock on a folder (fcntl.flock on a lock file in it, removed on release), for
    one run at a time in a run directory. `acquire` raises OutputError naming the folder when
    another process holds it."""

    NAME = ".sumo-crossroads.lock"

    def __init__(self, folder: str | os.PathLike):
        self.path = Path(folder) / self.NAME
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        import fcntl

        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
            except OSError as exc:
                raise OutputError(f"cannot lock {self.path.parent}: {exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise OutputError(f"{self.path.parent} is in use by another run (locked by {self.NAME}); "
                                  "wait for it or choose another output directory") from None
            except BaseException:
                os.close(fd)
                raise
            try:  # the holder before us may have removed the file after we opened it: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                return self
            os.close(fd)

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        except OSError:  # a vanished or read-only folder: the lock ends with the descriptor anyway
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
