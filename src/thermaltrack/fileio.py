"""Output files written atomically, with the user's usual file mode; small JSON inputs read.

Every writer of the package goes through here: data goes to a temporary file in the
destination's folder, then ``os.replace`` puts it over the destination, so a reader
never sees half a file and an interrupted run leaves the previous file intact. The
temporary file's private mode (``mkstemp``'s 0600) is replaced by the mode of the file it
replaces or, for a new file, ``0666`` less the process's umask, as ``open()`` would give.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["write_atomic", "atomic_path", "new_file_mode", "read_json_object"]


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


def write_atomic(path: str | os.PathLike, data: bytes | str, *, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text encoded with ``encoding``) to ``path`` atomically and
    on disk (fsync before the rename). Returns the path written."""
    payload = data.encode(encoding) if isinstance(data, str) else bytes(data)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)
