"""What the paired A/B benchmarks (``ab_kernels.py``, ``ab_stream_entry.py``) share: the
machine's state around the run, and the atomic write of the JSON summary."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path


def machine_record(load_at_start: tuple[float, ...]) -> dict:
    """Cores, the load average at the start and now, and the date: the context a timing needs."""
    return {"cpu_count": os.cpu_count(), "load_average_at_start": list(load_at_start),
            "load_average_at_end": list(os.getloadavg()), "date": time.strftime("%Y-%m-%d %H:%M")}


def save_json(path: str | os.PathLike, doc: dict) -> None:
    """``doc`` to ``path`` as indented JSON, atomically (a temporary file renamed over it)."""
    out = Path(path)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, out)
