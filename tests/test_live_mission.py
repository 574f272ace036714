"""``thermaltrack live --mission FILE`` end to end over UDP on loopback (the simulated vehicle,
time accelerated and in lockstep, as tests/test_live_e2e.py, so durations and timeouts are
vehicle seconds and a loaded machine slows the run without changing it): the companion flies
with the thermal memory and the mission layer above the automatic rule, through the same
commander and safety.

Physics as tests/test_live_e2e.py's module docstring: the project's default Allen thermal
gives 2.0-2.5 m/s at the 50-60 m orbit, the SBXC sinks 0.49 m/s there, so the expected climb
at the orbit is well above a MacCready setting of 0.5 m/s: the thermal is taken.
"""
from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("pymavlink")

from _live_helpers import LOOPBACK, THERMAL_M, WALL_BOUND_S, analyse, free_udp_port, live_argv, orbit_commands, vehicle_argv  # noqa: E402

from thermaltrack.cli.live import build_config  # noqa: E402
from thermaltrack.cli import build_parser  # noqa: E402
from thermaltrack.errors import ConfigurationError  # noqa: E402


def test_live_mission_takes_the_thermal_remembers_it_and_restores(procs, tmp_path):
    mission = tmp_path / "mission.json"
    mission.write_text(json.dumps({"maccready_mps": 0.5, "low_height_m": 100.0}))  # no waypoints: endurance
    port = free_udp_port()
    summary, superlog, lock = tmp_path / "vehicle.json", tmp_path / "superlog.csv", tmp_path / "clock"
    # the companion stops after 240 vehicle seconds (12 wall seconds at 20x before the lockstep:
    # a loaded machine could cut that flight short); the vehicle flies 300, so the restore at
    # the companion's stop reaches a vehicle still flying
    procs.start("vehicle", vehicle_argv(f"udpin:{LOOPBACK}:{port}", summary, 300.0, lockstep=lock))
    procs.start("live", live_argv(f"udpout:{LOOPBACK}:{port}", superlog, 240.0, "--mission", str(mission),
                                  lockstep=lock))
    assert procs.wait("live", WALL_BOUND_S) == 0, procs.text("live")
    assert procs.wait("vehicle", WALL_BOUND_S) == 0, procs.text("vehicle")
    log = procs.text("live")
    a = analyse(summary, superlog)
    s = a["summary"]
    assert s["lockstep"] is not None and s["lockstep"]["stalls"] == 0, s["lockstep"]
    assert "mission: endurance, MacCready 0.5 m/s" in log, log[-2000:]
    # the rule found the thermal, the mission layer judged it worth the setting and took it
    assert "mission: TAKE_THERMAL (expected climb +" in log, log[-2000:]
    took = float(log.split("mission: TAKE_THERMAL (expected climb ")[1].split(" m/s")[0])
    assert took >= 0.5
    assert "soaring engaged" in log
    orbits = orbit_commands(s)
    # the same commander: accepted orbits at the rule's radius, near the true centre at the end
    assert orbits and all(c["result"] == "ACCEPTED" and 50.0 - 1e-3 <= c["radius_m"] <= 60.0 + 1e-3 for c in orbits)
    assert math.hypot(orbits[-1]["east_m"] - THERMAL_M[0], orbits[-1]["north_m"] - THERMAL_M[1]) < 20.0
    assert a["guided_s"] > 60.0 and a["height_gain_m"] > 0.0
    # the memory remembered it; the stop restores the mode as without a mission
    line = [ln for ln in log.splitlines() if ln.startswith("mission: remembered")]
    assert line and int(line[-1].split("remembered ")[1].split(" ")[0]) >= 1, log[-800:]
    assert s["modes"][-1][1] == "AUTO"


def test_live_mission_files_are_checked(tmp_path):
    p = build_parser()
    bad = tmp_path / "m.json"
    for text, match in (("{", "cannot read"), (json.dumps({"maccready": 1}), "unknown mission field"),
                        (json.dumps({"waypoints": [[95.0, 0.0], [0.0, 0.0]]}), "lat, lon"),
                        (json.dumps({"maccready_mps": -1}), "MacCready|maccready")):
        bad.write_text(text)
        args = p.parse_args(["live", "--mission", str(bad)])
        with pytest.raises(ConfigurationError, match=match):
            build_config(args)
    bad.write_text(json.dumps({"maccready_mps": 1.0}))
    with pytest.raises(ConfigurationError, match="engage auto"):
        build_config(p.parse_args(["live", "--mission", str(bad), "--engage", "rc"]))
