"""Argument checks shared by every subcommand: argparse ``type=`` functions.

Each one turns the text of one argument into its value or raises
``argparse.ArgumentTypeError`` with the reason, so argparse prints one line
(``thermaltrack X: error: argument --seed: must be an integer >= 0, got -1``) and exits
with code 2 before any work starts: no NaN or infinity where a finite number is meant,
ranges, ports 1..65535, MAVLink system ids 1..255, durations > 0, seeds >= 0, a sane dpi,
batch sizes with a stated limit, and output folders that can be written (checked, not
created: the command creates them when it writes).
"""
from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from ..constants import MAX_DURATION_S, MAX_SEEDS  # re-exported: the longest --duration, the largest --seeds

__all__ = [
    "number", "finite", "positive", "non_negative", "duration_s", "seed", "count", "dpi", "system_id",
    "component_id", "port", "latitude", "longitude", "out_dir", "out_file", "mavlink_address",
    "MAX_SEEDS", "MAX_DURATION_S",
]


def number(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False,
           integer: bool = False, allow_inf: bool = False, why: str = "") -> Callable[[str], float | int]:
    """A type function: a finite number (an integer with ``integer``) in the given range."""

    def describe() -> str:
        kind = "an integer" if integer else "a number"
        parts = []
        def fmt(x: float) -> str:
            return str(int(x)) if integer else f"{x:g}"

        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {fmt(lo)}")
        if hi is not None:
            parts.append(f"{'<' if hi_open else '<='} {fmt(hi)}")
        return f"{kind} {' and '.join(parts)}".strip() + (f" ({why})" if why else "")

    def parse(text: str) -> float | int:
        try:
            v: float | int = int(text, 10) if integer else float(text)
        except ValueError:
            if integer:
                try:
                    f = float(text)
                except ValueError:
                    f = math.nan
                if math.isfinite(f) and f == int(f):
                    v = int(f)
                else:
                    raise argparse.ArgumentTypeError(f"must be {describe()}, got {text!r}") from None
            else:
                raise argparse.ArgumentTypeError(f"must be {describe()}, got {text!r}") from None
        if isinstance(v, float) and not math.isfinite(v) and not (allow_inf and math.isinf(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be {describe()}, got {text!r}")
        bad = ((lo is not None and (v <= lo if lo_open else v < lo))
               or (hi is not None and (v >= hi if hi_open else v > hi)))
        if bad:
            raise argparse.ArgumentTypeError(f"must be {describe()}, got {text!r}")
        return v

    parse.__name__ = "integer" if integer else "number"  # argparse names the type in some messages
    return parse


finite = number()
positive = number(0.0, lo_open=True)
non_negative = number(0.0)
duration_s = number(0.0, MAX_DURATION_S, lo_open=True)
seed = number(0, 2**32 - 1, integer=True)
dpi = number(20, 1200, integer=True, why="figure resolution")
system_id = number(1, 255, integer=True, why="a MAVLink system id")
component_id = number(1, 255, integer=True, why="a MAVLink component id")
port = number(1, 65535, integer=True, why="a UDP/TCP port")
latitude = number(-90.0, 90.0)
longitude = number(-180.0, 180.0)


def count(hi: int = MAX_SEEDS, why: str = "seeds run as one batch in memory; run more as several --seed ranges"):
    """A count 1..``hi`` (Monte-Carlo seeds), with the reason for the limit."""
    return number(1, hi, integer=True, why=why)


def _nearest_existing(p: Path) -> Path:
    q = p
    while not q.exists():
        if q.parent == q:
            break
        q = q.parent
    return q


def _check_writable_folder(folder: Path, text: str) -> None:
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: {str(folder)!r} is a file, not a folder")
    try:
        # an unnamed file in the folder (Linux's O_TMPFILE, what tempfile.TemporaryFile tries
        # first), without tempfile's import (shutil, random, bz2, lzma: 2-4 ms of `track`'s start)
        fd = os.open(folder, os.O_TMPFILE | os.O_WRONLY, 0o600) if hasattr(os, "O_TMPFILE") else None
    except OSError:  # any refusal (a filesystem without O_TMPFILE too, EOPNOTSUPP): as tempfile
        fd = None    # does, the named file below decides, and names the error
    if fd is not None:
        os.close(fd)
        return
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: cannot write in {str(folder)!r} ({exc.strerror})") from None


def out_dir(text: str) -> str:
    """An output folder: an existing writable folder, or one that can be created (its nearest
    existing ancestor is a writable folder). Not created here."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the output folder is empty")
    p = Path(text).expanduser()
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    _check_writable_folder(_nearest_existing(p), text)
    return text


def out_file(text: str) -> str:
    """An output file: not a folder, in a folder that exists or can be created and is writable."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the output file name is empty")
    p = Path(text).expanduser()
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    _check_writable_folder(_nearest_existing(p.parent if str(p.parent) else Path(".")), text)
    if p.exists() and not os.access(p, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text!r} exists and cannot be written")
    return text


_NET = ("udpin", "udpout", "udp", "udpbcast", "tcpin", "tcp", "mcast")


def mavlink_address(text: str) -> str:
    """A pymavlink connection string: ``udpin:HOST:PORT`` and the like (port 1..65535), a
    bare ``HOST:PORT``, or a serial device path."""
    t = text.strip()
    if not t:
        raise argparse.ArgumentTypeError("the connection string is empty")
    head, _, rest = t.partition(":")
    if head in _NET or (rest and head not in ("", "/dev") and not t.startswith("/") and ":" in t):
        hostport = rest if head in _NET else t
        host, sep, p = hostport.rpartition(":")
        if not sep or not host:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {head if head in _NET else 'udpin'}:HOST:PORT")
        try:
            port(p)
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{text!r}: the port {exc}") from None
    return t
