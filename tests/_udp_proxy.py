"""A faulty UDP link for the live tests: a proxy between the companion and the vehicle.

The companion talks to the proxy (``udpout:127.0.0.1:<proxy.port>``), the proxy to the
vehicle (``udpin`` on its own port). Faults are seeded and keyed to the *vehicle's* clock
(the ``time_boot_ms`` of the packets passing through) and to packet counts, never to wall
time, so a loaded machine shifts nothing but the speed:

- loss (both directions), duplication, reordering (a packet held back behind the next),
  corruption (one byte flipped: the CRC fails) of the vehicle's packets;
- a blackout (both directions) over a window of vehicle time;
- the first ``drop_first[type]`` messages of a type dropped (HOME_POSITION, COMMAND_ACK);
- a spoofer, another system id claiming to be an ArduPilot plane: three HEARTBEATs sent to
  the companion before any packet of the vehicle, then a HEARTBEAT and a position fix
  5 km away every vehicle second. It never answers a request.

The vehicle's packets draw their faults from a generator seeded by (seed, message type,
index of the message among those of its type): the k-th HEARTBEAT meets the same fate in
every run, however many acks or extra messages the run's timing made the vehicle send
before it (one generator for all would shift every later draw by one per extra packet, and
a run of five lost heartbeats, 1 in 10^5 a beat, would come and go between runs). The
companion's packets draw from their own seeded generator. With ``lockstep``
(the vehicle's lockstep file, :mod:`thermaltrack.link.lockstep`) the proxy takes part in
the lockstep as a relay: after each pass that emptied both sockets it acknowledges the
vehicle time read at the start of the pass, and the companion acknowledges no more than
that, so the vehicle cannot run ahead of packets still inside the proxy.
"""
from __future__ import annotations

import random
import selectors
import socket
import threading
from collections import Counter
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

LOOPBACK = "127.0.0.1"


def vehicle_draws(seed: int, message_type: str, k: int) -> random.Random:
    """The generator of the faults of the vehicle's ``k``-th (from 1) message of a type
    (a str seed is hashed with SHA-512: the same in every run and Python version)."""
    return random.Random(f"{seed}:{message_type}:{k}")


def longest_loss_run(faults: "Faults", message_type: str, n: int) -> int:
    """The most messages of a type lost (or corrupted) in a row among the first ``n``."""
    best = run = 0
    for k in range(1, n + 1):
        r = vehicle_draws(faults.seed, message_type, k)
        lost = r.random() < faults.loss or r.random() < faults.corrupt
        run = run + 1 if lost else 0
        best = max(best, run)
    return best


@dataclass(frozen=True)
class Faults:
    """The proxy's faults (module docstring); probabilities are per packet of the vehicle."""

    loss: float = 0.10               #: probability a packet is lost (both directions)
    duplicate: float = 0.05          #: probability it is sent twice
    reorder: float = 0.05            #: probability it is held back behind the next
    corrupt: float = 0.02            #: probability one byte is flipped (the CRC fails)
    blackout_s: tuple[float, float] | None = None  #: (start, end) of vehicle time [s] with nothing passed
    drop_first: dict[str, int] = field(default_factory=dict)  #: message type -> how many of its first are dropped
    spoof_system: int | None = 42    #: the spoofer's system id (None: no spoofer)
    seed: int = 12                   #: of the per-message draws (module docstring)


class FaultyProxy(threading.Thread):
    def __init__(self, vehicle_port: int, faults: Faults, lockstep=None) -> None:
        super().__init__(daemon=True)
        self.faults = faults
        self.relay = None
        if lockstep is not None:
            from thermaltrack.link.lockstep import LockstepRelay

            self.relay = LockstepRelay(lockstep)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind((LOOPBACK, 0))
        self.port = int(self.front.getsockname()[1])
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect((LOOPBACK, vehicle_port))
        self.client: tuple[str, int] | None = None
        self._n_of_type: Counter[str] = Counter()          # the vehicle's packets, per message type
        self.rng_up = random.Random(faults.seed + 1)        # the companion's packets
        self._dec = mavlink.MAVLink(None)
        self._dec.robust_parsing = True
        self._spoof = mavlink.MAVLink(None, srcSystem=faults.spoof_system or 42, srcComponent=1)
        self._held: bytes | None = None
        self._next_spoof_s = 0.0
        self.vehicle_s = 0.0
        self.counts: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()
        self._halt = threading.Event()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=5.0)
        if self.relay is not None:
            self.relay.close()
        self.front.close()
        self.back.close()

    # -- faults --------------------------------------------------------------------------
    def _blackout(self) -> bool:
        b = self.faults.blackout_s
        return b is not None and b[0] <= self.vehicle_s < b[1]

    def _types(self, data: bytes) -> list[str]:
        try:
            msgs = self._dec.parse_buffer(data) or []
        except mavlink.MAVError:
            return []
        out = []
        for m in msgs:
            out.append(m.get_type())
            t = getattr(m, "time_boot_ms", None)
            if isinstance(t, int) and m.get_srcSystem() != self.faults.spoof_system:
                self.vehicle_s = max(self.vehicle_s, t * 1e-3)
        return out

    def _to_client(self, data: bytes) -> None:
        if self.client is not None:
            try:
                self.front.sendto(data, self.client)
            except OSError:
                pass

    def _spoof_now(self, n: int = 1, with_fix: bool = True) -> None:
        mav = self._spoof
        for _ in range(n):
            hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                   mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10,
                                                   mavlink.MAV_STATE_ACTIVE, 3)
            self._to_client(hb.pack(mav))
            self.counts["spoofed"] += 1
        if with_fix:
            fix = mavlink.MAVLink_global_position_int_message(int(self.vehicle_s * 1000), int(35.77 * 1e7),
                                                              int(-78.65 * 1e7), 900000, 780000, 0, 0, 0, 0)
            self._to_client(fix.pack(mav))

    def _from_vehicle(self, data: bytes) -> None:
        f = self.faults
        types = self._types(data)
        self.counts["from vehicle"] += 1
        if self._blackout():
            self.dropped["blackout"] += 1
            return
        for t in types:
            if self.dropped[f"first {t}"] < f.drop_first.get(t, 0):
                self.dropped[f"first {t}"] += 1
                return
        if f.spoof_system is not None and self.vehicle_s >= self._next_spoof_s:
            self._next_spoof_s = self.vehicle_s + 1.0
            self._spoof_now()
        key = types[0] if types else "undecoded"
        self._n_of_type[key] += 1
        r = vehicle_draws(f.seed, key, self._n_of_type[key])
        if r.random() < f.loss:
            self.dropped["loss"] += 1
            return
        if r.random() < f.corrupt and len(data) > 12:
            b = bytearray(data)
            k = r.randrange(6, len(b))
            b[k] ^= 1 << r.randrange(8)
            data = bytes(b)
            self.counts["corrupted"] += 1
        copies = 2 if r.random() < f.duplicate else 1
        self.counts["duplicated"] += copies - 1
        if self._held is None and r.random() < f.reorder:
            self._held = data  # goes out behind the next packet
            self.counts["reordered"] += 1
            return
        for _ in range(copies):
            self._to_client(data)
        if self._held is not None:
            held, self._held = self._held, None
            self._to_client(held)

    def _from_client(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.client is None:
            self.client = addr
            if self.faults.spoof_system is not None:
                self._spoof_now(3, with_fix=False)  # before any packet of the vehicle
        self.counts["from companion"] += 1
        if self._blackout():
            self.dropped["blackout"] += 1
            return
        if self.rng_up.random() < self.faults.loss:
            self.dropped["loss to vehicle"] += 1
            return
        try:
            self.back.send(data)
        except OSError:
            pass  # the vehicle is not listening yet

    def _drain(self) -> None:
        """Forward everything queued on both sockets."""
        busy = True
        while busy:
            busy = False
            try:
                data, addr = self.front.recvfrom(65536)
                self._from_client(data, addr)
                busy = True
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                pass
            try:
                data = self.back.recv(65536)
                self._from_vehicle(data)
                busy = True
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                pass

    def run(self) -> None:
        self.front.setblocking(False)
        self.back.setblocking(False)
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ, "front")
        sel.register(self.back, selectors.EVENT_READ, "back")
        while not self._halt.is_set():
            t = self.relay.vehicle_time_s() if self.relay is not None else 0.0
            sel.select(timeout=0.002 if self.relay is not None else 0.05)
            self._drain()
            if self.relay is not None:
                self.relay.forwarded(t)  # everything the vehicle sent before t has passed
        sel.close()
