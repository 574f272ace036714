"""Writing output files atomically: bytes, text, JSON and matplotlib figures.

All of them go through :func:`thermaltrack.fileio.write_atomic` (temporary file in the
destination's folder, then ``os.replace``; parents created; the usual file mode).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import write_atomic

__all__ = ["write_atomic", "write_json", "to_jsonable", "save_figure", "escape_markup"]


def escape_markup(text: str, quote: bool = True) -> str:
    """``html.escape(text, quote)``: its replacements in its order (``&`` first), without
    importing :mod:`html` (its HTML5 entity table, html.entities: 1-2 ms of ``thermaltrack
    track``'s start, docs/flights.md "Speed")."""
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    if quote:
        text = text.replace('"', "&quot;").replace("'", "&#x27;")
    return text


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
