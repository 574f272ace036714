"""Where the real flights live (../shared/flightdata beside the checkout, or $THERMALTRACK_FLIGHTDATA)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

FLIGHTDATA = Path(os.environ.get("THERMALTRACK_FLIGHTDATA", Path(__file__).resolve().parents[2] / "shared" / "flightdata"))

IGC_FLIGHTS = {
    # name: (fixes, fix interval s, duration h, UTC date) from the folder's README
    "xcsoar_0asljd01.igc": (4020, 4, 4.4, "2010-10-28"),
    "igc_lib_olsztyn.igc": (2469, 8, 4.9, "2011-09-02"),
    "igc_lib_napret.igc": (5380, 1, 1.5, "2016-04-03"),
    "aerofiles_skytraxx21-2023-04-15.igc": (2008, 1, 34 / 60, "2023-04-15"),
}
TLOG = "uavlogviewer_vtol.tlog"
BIN = "pymavlink_test_arduplane.BIN"


def flight_file(name: str) -> Path:
    p = FLIGHTDATA / name
    if not p.exists():
        pytest.skip(f"real flight {name} not available: {FLIGHTDATA} is absent "
                    "(set THERMALTRACK_FLIGHTDATA to a folder holding the shared flight data)")
    return p
