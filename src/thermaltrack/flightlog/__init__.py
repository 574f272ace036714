"""Flight logs in, telemetry out: IGC (aerofiles), ArduPilot DataFlash .bin and MAVLink
.tlog (pymavlink), and the thesis's 16-column superlog (Appendix A.1).

The readers need the ``logs`` extra (``pip install thermaltrack[logs]``); they are
imported lazily so the superlog writer works without it. See ``docs/flights.md``.
"""
from .superlog import (  # noqa: F401
    SUPERLOG_COLUMNS,
    Superlog,
    SuperlogRow,
    SuperlogWriter,
    read_superlog,
    write_superlog,
)

__all__ = ["SUPERLOG_COLUMNS", "Superlog", "SuperlogRow", "SuperlogWriter", "read_superlog", "write_superlog"]
