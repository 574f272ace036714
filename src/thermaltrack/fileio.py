"""Output files written atomically, with the user's usual file mode; small JSON inputs read.

Every writer of the package goes through here: data goes to a temporary file in the
destination's folder, then ``os.replace`` puts it over the destination, so a reader
never sees half a file and an interrupted run leaves the previous file intact. The
temporary file's private mode (``mkstemp``'s 0600) is replaced by the mode of the file it
replaces or, for a new file, ``0666`` less the process's umask, as ``open()`` would give.
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import threading
from collections.abc import Iterator
from pathlib import Path

__all__ = ["write_atomic", "atomic_path", "deferred_sync", "new_file_mode", "read_json_object"]

#: the commits of the innermost :func:`deferred_sync` of this thread's context, or None
_DEFERRED: contextvars.ContextVar[list | None] = contextvars.ContextVar("thermaltrack_deferred_sync", default=None)


def read_json_object(path: str | os.PathLike, what: str, hint: str = "") -> tuple[Path, dict]:
    """A JSON file holding one object (a task, a mission): ``(path, object)``; an unreadable
    file or another JSON value is one ``ConfigurationError`` naming the file and ``what``."""
    import json

    from .errors import ConfigurationError

    p = Path(path)
    try:
        d = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigurationError(f"{p}: cannot read the {what}: {exc}") from None
    if not isinstance(d, dict):
        raise ConfigurationError(f"{p}: a {what} is a JSON object{hint}")
    return p, d


def new_file_mode() -> int:
    """The mode ``open(path, "w")`` gives a new file here: 0o666 less the umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _new_temporary(dest: Path) -> str:
    """A new empty file ``.NAME.XXXXXXXX.tmp`` beside ``dest``, mode 0600, as
    ``tempfile.mkstemp`` makes it (exclusive create, a random name, tried again if taken),
    without tempfile's import (shutil, random, bz2, lzma: 2-4 ms of ``thermaltrack track``'s start)."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        name = os.path.join(dest.parent, f".{dest.name}.{os.urandom(4).hex()}.tmp")
        try:
            os.close(os.open(name, flags, 0o600))
            return name
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name beside {dest}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` to write; on success it replaces ``path`` (with the
    usual mode), on any error it is removed and ``path`` is untouched. Parents are created."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_temporary(dest)
    try:
        yield Path(tmp)
        os.chmod(tmp, dest.stat().st_mode & 0o7777 if dest.exists() else new_file_mode())
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


class _Commit(threading.Thread):
    """A written temporary file's fsync, then (after the previous commit's, if it succeeded)
    its mode and its rename over the destination; the temporary file is removed if not renamed."""

    def __init__(self, fd: int, tmp: str, dest: Path, before: _Commit | None, new_mode: int):
        super().__init__(name=f"commit {dest.name}", daemon=True)
        self.fd, self.tmp, self.dest, self.before, self.new_mode = fd, tmp, dest, before, new_mode
        self.error: BaseException | None = None
        self.done = False

    def run(self) -> None:
        try:
            try:
                os.fsync(self.fd)
            finally:
                os.close(self.fd)
            if self.before is not None:
                self.before.join()
            if self.before is None or self.before.done:  # as serially: nothing after a failed file
                os.chmod(self.tmp, self.dest.stat().st_mode & 0o7777 if self.dest.exists() else self.new_mode)
                os.replace(self.tmp, self.dest)
                self.done = True
        except BaseException as exc:  # noqa: BLE001 -- raised by deferred_sync in its thread
            self.error = exc
        finally:
            if not self.done:
                with contextlib.suppress(OSError):
                    os.unlink(self.tmp)


@contextlib.contextmanager
def deferred_sync() -> Iterator[None]:
    """Within it, :func:`write_atomic` (in this thread) returns once the data is written to
    the temporary file; its fsync and the rename over the destination run in a thread of
    their own, while the caller goes on (the disk's wait, 1-15 ms a file, overlapped with
    the next file's formatting: ``thermaltrack track``'s exports). Each file is still on
    disk before it replaces the destination, and the files replace theirs in the order
    written; the context's end waits for every one, then raises the first error (a file
    that failed, and every file after it, is not renamed and its temporary file removed,
    as serially nothing after the failed file would have been written)."""
    commits: list[_Commit] = []
    token = _DEFERRED.set(commits)
    try:
        yield
    finally:
        _DEFERRED.reset(token)
        for c in commits:
            c.join()
    for c in commits:
        if c.error is not None:
            raise c.error


def _write_deferred(dest: Path, payload: bytes, commits: list[_Commit]) -> Path:
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_temporary(dest)
    try:
        fd = os.open(tmp, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
        try:
            view = memoryview(payload)
            while view:
                view = view[os.write(fd, view):]
        except BaseException:
            os.close(fd)
            raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    # the umask read here, not in the thread (new_file_mode sets it for a moment: a folder
    # made meanwhile by this thread would get the wrong mode)
    commit = _Commit(fd, tmp, dest, commits[-1] if commits else None, new_file_mode())
    commits.append(commit)
    commit.start()
    return dest


def write_atomic(path: str | os.PathLike, data: bytes | str, *, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text encoded with ``encoding``) to ``path`` atomically and
    on disk (fsync before the rename). Returns the path written. Within
    :func:`deferred_sync` the fsync and the rename run beside the caller."""
    payload = data.encode(encoding) if isinstance(data, str) else bytes(data)
    commits = _DEFERRED.get()
    if commits is not None:
        return _write_deferred(Path(path), payload, commits)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)
