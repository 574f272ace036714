"""Flight logs in, telemetry out: IGC (aerofiles), ArduPilot DataFlash .bin and MAVLink
.tlog (pymavlink), and the thesis's 16-column superlog (Appendix A.1).

The readers need the ``logs`` extra (from a clone: ``pip install -e ".[logs]"``); aerofiles and
pymavlink are imported only when a file is read, so the superlog writer works without
them. Wind, the no-airspeed energy path and tracking live in ``wind``, ``igc_energy``,
``tracking`` and ``pipeline``. See ``docs/flights.md``.
"""
from .._lazy import defer_package_init, lazy_exports

# the IGC readers import aerofiles.igc and the CUP export aerofiles.seeyou, not the other
# formats aerofiles' __init__ imports (../_lazy.py)
defer_package_init("aerofiles")

#: public name -> its module (imported on first use: ../_lazy.py)
_LAZY: dict[str, str] = {
    "CirclingSegment": ".circling", "detect_circling": ".circling", "Flight": ".flight", "LoggedWind": ".flight",
    "read_igc": ".igc", "load_flight": ".load", "sniff_kind": ".load", "read_mavlink": ".mavlink",
    "SUPERLOG_ALL_COLUMNS": ".superlog", "SUPERLOG_COLUMNS": ".superlog", "SUPERLOG_WIND_COLUMNS": ".superlog",
    "Superlog": ".superlog", "SuperlogRow": ".superlog", "SuperlogWriter": ".superlog",
    "read_superlog": ".superlog", "write_superlog": ".superlog",
}

__all__ = ["Flight", "LoggedWind", "load_flight", "sniff_kind", "read_igc", "read_mavlink", "detect_circling",
           "CirclingSegment", "SUPERLOG_COLUMNS", "SUPERLOG_ALL_COLUMNS", "SUPERLOG_WIND_COLUMNS", "Superlog",
           "SuperlogRow", "SuperlogWriter", "read_superlog", "write_superlog"]

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
