"""What the paired A/B benchmarks (``ab_kernels.py``, ``ab_front.py``, ``ab_stream_entry.py``)
share: the two source trees' options, the interleaved rounds and their paired summary, the
machine's state around the run, and the atomic write of the JSON summary."""
from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path


def tree_arguments(description: str, default_b: str, default_out: str) -> argparse.ArgumentParser:
    """``--a`` (the tree before), ``--b`` (after), ``--rounds`` and ``--out``: each script adds its own."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--a", required=True, help="the source tree before (its src/ folder)")
    ap.add_argument("--b", default=default_b, help="the source tree after (default: this one)")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--out", default=default_out)
    return ap


def interleaved(rounds: int, run: Callable[[str], dict]) -> list[dict]:
    """``rounds`` pairs ``{"a": run("a"), "b": run("b")}``, the order swapped every round
    (a drift in the machine's state falls on both arms alike)."""
    out = []
    for r in range(rounds):
        res = {}
        for arm in (("a", "b") if r % 2 == 0 else ("b", "a")):
            res[arm] = run(arm)
            print(r, arm, json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in res[arm].items()}),
                  flush=True)
        out.append(res)
    return out


def paired_summary(rounds: list[dict], keys, suffix: str = "") -> dict:
    """Per key: the least of each arm (``a_min<suffix>``, ``b_min<suffix>``) and the median
    of the paired ratios b/a with the sorted ratios."""
    summary = {}
    for k in keys:
        a = [x["a"][k] for x in rounds]
        b = [x["b"][k] for x in rounds]
        ratios = sorted(y / x for x, y in zip(a, b))
        mid = len(ratios) // 2
        med = ratios[mid] if len(ratios) % 2 else 0.5 * (ratios[mid - 1] + ratios[mid])
        summary[k] = {f"a_min{suffix}": min(a), f"b_min{suffix}": min(b), "ratio_b_over_a_median": med,
                      "ratios": ratios}
    return summary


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
