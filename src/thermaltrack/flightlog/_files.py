"""Reading a log file's bytes with the one error every reader gives when it cannot."""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError

__all__ = ["read_log_bytes"]


def read_log_bytes(path: str | os.PathLike[str], *, limit: int | None = None, what: str = "file") -> tuple[bytes, str]:
    """The file's bytes (the first ``limit`` when given) and its name as the error source.

    Raises
    ------
    InputError
        Naming the file: a directory, missing, unreadable (``cannot read <what> (...)``).
    """
    p = Path(path)
    source = str(p)
    try:
        with open(p, "rb") as fh:
            data = fh.read() if limit is None else fh.read(limit)
    except IsADirectoryError as exc:
        raise InputError(f"is a directory, not a {what}", source=source) from exc
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror})", source=source) from exc
    return data, source
