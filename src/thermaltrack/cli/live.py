"""``thermaltrack live``: the MAVLink companion loop beside an ArduPilot vehicle.

Connects (any pymavlink connection string: ``udpin:0.0.0.0:14550``, ``udpout:HOST:PORT``,
``tcp:HOST:PORT``, ``/dev/ttyAMA0`` with ``--baud``), waits for the vehicle's heartbeat,
asks for the telemetry streams and runs the tracker; a status line shows w_hat, the
estimate, the distance to its centre and the soaring state. With ``--engage cli`` type
``engage`` / ``disengage`` (or ``e`` / ``d``) and Enter; ``quit`` or Ctrl-C stops, giving
the vehicle back in the mode it had before engagement. See docs/live.md.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import queue
import signal
import sys
import threading
from typing import Any

from . import _validate as V
from ._options import add_options, from_args
from ._link_common import DEFAULT_CONNECT, home_point, open_connection, signing_key, standalone_main, use_mavlink2

__all__ = ["register", "run", "main", "build_config"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options; those of LiveConfig, SafetyLimits, CommanderConfig and AutoSoaringParams come from
    their fields' metadata (defaults, units, ranges: docs/parameters.md), the others are the link's."""
    from ..control.soaring import AutoSoaringParams
    from ..link.commander import CommanderConfig, SafetyLimits
    from ..link.mavlink_companion import LiveConfig

    p.add_argument("--connect", type=V.mavlink_address, default=DEFAULT_CONNECT, metavar="ADDRESS",
                   help="pymavlink connection string, e.g. udpin:127.0.0.1:14551, tcp:127.0.0.1:5760, /dev/ttyAMA0 "
                        f"(default {DEFAULT_CONNECT}: where MAVProxy listens without --master and where SITL "
                        "and mavproxy.py --out send)")
    p.add_argument("--baud", type=V.number(50, 20_000_000, integer=True), default=57600, help="serial baud rate (serial ports only)")
    add_options(p, LiveConfig, only=("engage", "rc_channel", "rc_on_pwm", "rc_off_pwm"))
    add_options(p, AutoSoaringParams, dest_prefix="auto.", help_prefix="automatic rule: ")
    add_options(p, LiveConfig, only=("wind_source",))
    p.add_argument("--polar", default="sbxc",
                   help="the aircraft's sink polar for the energy rate (a name of thermaltrack track --polar list; "
                        "minisgs for sim-vehicle --aircraft minisgs)")
    add_options(p, LiveConfig, only=("preset", "model", "stream_rate_hz"))
    add_options(p, SafetyLimits, dest_prefix="limits.")
    add_options(p, LiveConfig, only=("orbit_alt_m",))
    add_options(p, CommanderConfig, dest_prefix="commander.")
    add_options(p, LiveConfig, only=("heartbeat_timeout_s", "stale_telemetry_s", "gap_reset_s", "connect_timeout_s"))
    p.add_argument("--home", type=home_point, default=None, metavar="LAT,LON,ALT",
                   help="home (ENU origin, fence centre); default: the vehicle's HOME_POSITION")
    p.add_argument("--source-system", type=V.system_id, default=1, help="our MAVLink system id (the vehicle's, by convention)")
    p.add_argument("--source-component", type=V.component_id, default=191, help="our component id (191: onboard computer)")
    add_options(p, LiveConfig, only=("target_system",))
    p.add_argument("--signing-key", type=signing_key, default=None, metavar="KEY|@FILE",
                   help="MAVLink 2 signing: 64 hex digits or a passphrase (SHA-256, as MAVProxy), or @FILE; "
                        "outgoing packets signed, unsigned incoming rejected (docs/live.md: what it protects)")
    add_options(p, LiveConfig, only=("engage_holdoff_s",))
    p.add_argument("--superlog", type=V.out_file, default=None, metavar="PATH",
                   help="write the superlog here (CSV: the thesis's 16 columns, then the wind)")
    p.add_argument("--duration", type=V.duration_s, default=None,
                   help="stop after this many seconds of wall-clock time, this computer's clock (the status line's "
                        "t= is the vehicle's time, which a simulator may run faster); with --lockstep, seconds of the "
                        "simulated vehicle's time (default: run until Ctrl-C)")
    p.add_argument("--lockstep", type=V.out_file, default=None, metavar="FILE",
                   help="with sim-vehicle --lockstep FILE (the same file): run on the simulator's clock, every timeout "
                        "in vehicle seconds, the simulator waiting for this companion (docs/live.md, Lockstep) "
                        "(default: this computer's clock)")
    p.add_argument("--mission", default=None, metavar="FILE",
                   help='fly a mission with the thermal memory and the mission layer (docs/mission.md): a JSON file '
                        '{"waypoints": [[lat, lon], ...], "maccready_mps": 0.5, ...}; without waypoints, endurance; '
                        'needs --engage auto')
    p.add_argument("--quiet", action="store_true", help="no status line")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("live", help="MAVLink companion: track thermals live and command the orbit",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=run)


def build_config(args: argparse.Namespace) -> Any:
    """The :class:`LiveConfig` the arguments describe."""
    from ..control.mission import load_mission_file
    from ..control.soaring import AutoSoaringParams
    from ..geo import HomePoint
    from ..link.commander import CommanderConfig, SafetyLimits
    from ..link.mavlink_companion import LiveConfig
    from ..sensing.energy_rate import ENERGY_RATE_DEFAULT
    from ..sensing.polar_presets import get_polar

    return from_args(
        LiveConfig, args,
        auto=from_args(AutoSoaringParams, args, dest_prefix="auto."),
        limits=from_args(SafetyLimits, args, dest_prefix="limits."),
        commander=from_args(CommanderConfig, args, dest_prefix="commander."),
        home=None if args.home is None else HomePoint(*args.home), signing_key=args.signing_key,
        energy_rate=replace(ENERGY_RATE_DEFAULT, polar=get_polar(getattr(args, "polar", "sbxc"))),
        mission=None if getattr(args, "mission", None) is None else load_mission_file(args.mission),
    )


def _stdin_reader(commands: "queue.Queue[str]") -> None:
    for line in sys.stdin:
        commands.put(line.strip().lower())
    commands.put("eof")


def _printers(args: argparse.Namespace) -> tuple[Any, Any]:
    """The companion's ``log`` (events, above the status line) and ``status`` (the status line:
    redrawn in place on a terminal, one line each on a pipe) callbacks."""
    tty = sys.stdout.isatty()

    def log(text: str) -> None:
        if tty and not args.quiet:
            sys.stdout.write("\r\033[K")
        print(text, file=sys.stderr if not tty else sys.stdout, flush=True)

    def status(st: Any) -> None:
        if args.quiet:
            return
        if tty:
            sys.stdout.write("\r\033[K" + st.line())
            sys.stdout.flush()
        else:
            print(st.line(), flush=True)

    return log, status


def _command_handler(companion: Any, commands: "queue.Queue[str]", stop: threading.Event, log: Any):
    """``should_stop`` for the companion's loop: applies the typed commands, then says whether to stop."""

    def should_stop() -> bool:
        while not commands.empty():
            c = commands.get_nowait()
            if c in ("engage", "e", "on"):
                companion.request_engage(True)
            elif c in ("disengage", "d", "off"):
                companion.request_engage(False)
            elif c in ("quit", "q", "exit"):
                stop.set()
            elif c and c != "eof":
                log(f"unknown command {c!r}: engage, disengage or quit")
        return stop.is_set()

    return should_stop


def _print_summary(companion: Any, interrupted: bool, wall_s: float) -> None:
    """The closing lines on standard error: fixes, commands, the vehicle's mode, the mission's counts."""
    from ..link.mavlink_companion import mode_name

    cmd = companion.commander
    mode = mode_name(companion.mode)
    pending = companion.restore_pending
    if pending is not None:  # the last heartbeat still showed the old mode
        mode += f" (restore to {pending} sent, not yet shown by a heartbeat)"
    vehicle_s = companion.status().vehicle_time_s
    vt = f"vehicle time t={vehicle_s:.1f} s" if vehicle_s == vehicle_s else "no vehicle time received"
    print(f"live: {'interrupted' if interrupted else 'stopped'} after {wall_s:.1f} s wall clock ({vt}); "
          f"{companion.n_fixes} fixes, "
          f"{0 if cmd is None else cmd.n_sent} orbit commands sent, {0 if cmd is None else cmd.n_refused} refused, "
          f"{sum(companion.ignored.values())} packets ignored; {companion.n_drift_exits} drift exits; "
          f"vehicle mode {mode}", file=sys.stderr)
    mem = companion.tracker.memory
    if companion.mission_ctl is not None and mem is not None:
        counts = ", ".join(f"{k} {n}" for k, n in companion.mission_ctl.summary(0).items()) or "none"
        print(f"mission: remembered {int(mem.n_created[0])} thermal(s), {int(mem.n_returns[0])} return(s), "
              f"{int(mem.count()[0])} in memory at the end; decisions: {counts}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    import time

    from ..flightlog.superlog import SuperlogWriter
    from ..link.mavlink_companion import LiveCompanion

    config = build_config(args)
    if args.signing_key is not None:
        use_mavlink2()
    conn = open_connection(args.connect, baud=args.baud, source_system=args.source_system,
                           source_component=args.source_component, autoreconnect=True)
    started_wall_s = time.monotonic()
    log, status = _printers(args)
    superlog = SuperlogWriter(args.superlog) if args.superlog else None
    clock: Any = time.monotonic
    if args.lockstep:
        from ..link.lockstep import LockstepClock

        clock = LockstepClock(args.lockstep)
    companion = LiveCompanion(conn, config, superlog=superlog, log=log, status=status, clock=clock)
    commands: queue.Queue[str] = queue.Queue()
    if args.engage == "cli":
        threading.Thread(target=_stdin_reader, args=(commands,), daemon=True).start()
        log("type 'engage' or 'disengage' (Enter), 'quit' to stop")
    stop = threading.Event()
    old_term = signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    interrupted = False
    try:
        companion.connect()
        companion.run(duration_s=args.duration, should_stop=_command_handler(companion, commands, stop, log))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        try:
            companion.shutdown()
        except KeyboardInterrupt:
            pass
        signal.signal(signal.SIGTERM, old_term)
        conn.close()
    if sys.stdout.isatty() and not args.quiet:
        sys.stdout.write("\n")
    _print_summary(companion, interrupted, time.monotonic() - started_wall_s)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point (``python -m thermaltrack.cli.live``)."""
    return standalone_main("thermaltrack live", __doc__, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
