"""Writing output files atomically: bytes, text, JSON and matplotlib figures.

Every writer writes to a temporary file in the destination's directory and then
``os.replace``-s it over the destination, so a reader never sees half a file and an
interrupted run leaves the previous file intact. Parent directories are created.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_atomic", "write_json", "to_jsonable", "save_figure"]


def write_atomic(path: str | os.PathLike, data: bytes | str, *, encoding: str = "utf-8") -> Path:
    """Write ``data`` (bytes, or text encoded with ``encoding``) to ``path`` atomically.

    Returns the path written. The temporary file lives in the same directory, so the
    final ``os.replace`` never crosses a file system.
    """
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    payload = data.encode(encoding) if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file private (0600); give it the usual 0644, or keep the mode
        # of the file it replaces
        os.chmod(tmp, dest.stat().st_mode & 0o7777 if dest.exists() else 0o644)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return dest


def to_jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays, tuples, paths and dataclasses made JSON-ready.

    Non-finite floats become ``None`` (JSON has no NaN; ``null`` is what a reader in
    any language understands).
    """
    if is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def write_json(path: str | os.PathLike, obj: Any, *, indent: int = 2) -> Path:
    """Write ``obj`` as JSON (via :func:`to_jsonable`) atomically; returns the path."""
    text = json.dumps(to_jsonable(obj), indent=indent, sort_keys=False, allow_nan=False) + "\n"
    return write_atomic(path, text)


def save_figure(fig, path: str | os.PathLike, *, dpi: int = 100, close: bool = True) -> Path:
    """Save a matplotlib figure atomically (format from the suffix); closes it by default."""
    import io

    dest = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=dest.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return write_atomic(dest, buf.getvalue())
