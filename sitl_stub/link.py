"""The stub's MAVLink 2 link over UDP, with seeded impairments for robustness tests.

`udpin:HOST:PORT` binds and answers every peer that writes to it (a ground station
and the planner at once); `udpout:HOST:PORT` sends to one address, as ArduPilot's
SITL does to 14550 by default, and answers whoever replies. Datagrams are parsed
per peer with pymavlink in robust mode, so garbage, bad CRCs and unknown ids are
counted and dropped, never raised. Loss, duplication, reordering and latency apply
to both directions from one seeded RNG. Each peer may send PEER_RATE frames a second
(rate_limit.py); a flood beyond that is dropped unparsed, and one poll reads for at most
READ_BUDGET_S, so the simulation's clock keeps its pace whatever arrives.

Example:
    >>> parse_url("udpin:127.0.0.1:14550")
    ('udpin', '127.0.0.1', 14550)
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.mavlink.lockstep import GRANT
from rover_planner.mavlink.rate_limit import RateLimit
from rover_planner.mavlink.signing import allow_unsigned, signing_timestamp
from rover_planner.telemetry.recorder import Recorder

Peer = tuple[str, int]
REORDER_HOLD_S = 0.05
READ_BUDGET_S = 0.01  # per poll: the kernel drops what a flood leaves in the socket buffer
_COMMAND_LONG = mavlink.MAVLINK_MSG_ID_COMMAND_LONG


def parse_url(url: str) -> tuple[str, str, int]:
    """('udpin' | 'udpout', host, port) from a pymavlink-style connection string."""
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    # udpin may ask for port 0: the system picks a free one (see Link.address).
    lowest = 0 if kind == "udpin" else 1
    if kind not in ("udpin", "udpout") or not host or not port.isdigit() or not lowest <= int(port) < 65536:
        raise ValueError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, not {url!r}")
    return kind, host, int(port)


@dataclass(frozen=True)
class Impairment:
    """Probabilities per packet, and a fixed latency, applied to both directions."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    latency_ms: float = 0.0


@dataclass
class LinkStats:
    sent: int = 0
    received: int = 0
    dropped: int = 0
    bad: int = 0
    flooded: int = 0  # datagrams over a peer's rate limit, dropped unread


@dataclass(order=True)
class _Delayed:
    due: float
    order: int
    data: bytes = field(compare=False)
    peer: Peer = field(compare=False)
    msg: Any = field(compare=False, default=None)


class Link:
    """MAVLink over UDP as the vehicle (sysid/compid); `poll()` returns (message, peer) pairs."""

    def __init__(self, url: str, sysid: int = 1, compid: int = 1, impairment: Impairment = Impairment(),
                 seed: int = 0, recorder: Recorder | None = None, signing_key: bytes | None = None,
                 name: str = "udp") -> None:
        kind, host, port = parse_url(url)
        self.url = url
        self.name = name  # the link's name in a recording (a fleet records one per vehicle)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peers: dict[Peer, float] = {}  # peer -> wall time last heard
        if kind == "udpin":
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind((host, port))
            self.fixed: Peer | None = None
        else:
            self.fixed = (host, port)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        # One signing state for sending and for every peer's parser: a frame replayed from another
        # address is as old as it was from the first (pymavlink keeps the newest timestamp per stream).
        self.signed = signing_key is not None
        if signing_key is not None:
            sig = self.mav.signing
            sig.secret_key, sig.sign_outgoing, sig.allow_unsigned_callback = signing_key, True, allow_unsigned
            sig.timestamp = signing_timestamp()
        self.parsers: dict[Peer, Any] = {}
        self.refused: dict[Peer, int] = {}  # peer -> frames refused for a missing or bad signature
        self.new_offenders: list[Peer] = []
        self.limit = RateLimit()
        self.impair = impairment
        # One RNG per direction: what telemetry the vehicle sends does not shift the dice for what it hears.
        self.rng = {"out": random.Random(seed), "in": random.Random(seed + 1)}
        self.outbox: list[_Delayed] = []
        self.inbox: list[_Delayed] = []
        self.held: dict[str, _Delayed | None] = {"out": None, "in": None}
        self.order = 0
        self.stats = LinkStats()
        # Latency and reordering count in this clock: wall time, or the simulation's when lock-stepped.
        self.clock: Callable[[], float] = time.monotonic
        self.await_grant = False  # lock-stepped and not granted yet: nothing is heard (lock_step())
        # What crosses the socket is recorded: after loss, with duplicates, at the moment it is sent or parsed.
        self.recorder = recorder
        if recorder is not None:
            recorder.add_link(name, url, local="vehicle", remote="gcs")

    def lock_step(self, clock: Callable[[], float]) -> None:
        """Count latency and reordering in the simulation's `clock`, and hear nothing before the first grant
        (the clock has not started). What comes before it is dropped ahead of the impairments: whether a frame
        beat the grant is wall-clock luck, and a loss draw for it would shift every later draw."""
        self.clock, self.await_grant = clock, True

    def targets(self) -> list[Peer]:
        """Where telemetry goes: every peer heard from (and the udpout address)."""
        out = list(self.peers)
        if self.fixed is not None and self.fixed not in self.peers:
            out.append(self.fixed)
        return out

    def send(self, msg: Any, peer: Peer | None = None) -> None:
        """Send to one peer, or to all when `peer` is None."""
        data = self._pack(msg)
        for p in [peer] if peer is not None else self.targets():
            self._impaired("out", data, p, self.outbox, msg)
        self.flush()

    def _impaired(self, way: str, data: bytes, peer: Peer, queue: list[_Delayed], msg: Any = None) -> None:
        imp = self.impair
        rng = self.rng[way]
        if imp.loss and rng.random() < imp.loss:
            self.stats.dropped += 1
            return
        copies = 2 if imp.duplicate and rng.random() < imp.duplicate else 1
        for _ in range(copies):
            self.order += 1
            item = _Delayed(self.clock() + imp.latency_ms / 1000.0, self.order, data, peer, msg)
            if imp.reorder and self.held[way] is None and rng.random() < imp.reorder:
                self.held[way] = item  # released after the next packet: the two swap places
                continue
            heapq.heappush(queue, item)
            held = self.held[way]
            if held is not None:
                self.held[way] = None
                held.due = item.due
                held.order = self.order = self.order + 1
                heapq.heappush(queue, held)

    def _release_held(self) -> None:
        """A packet held back for reordering goes after 50 ms even if none follows it."""
        now = self.clock()
        for way, queue in (("out", self.outbox), ("in", self.inbox)):
            held = self.held[way]
            if held is not None and now - held.due > REORDER_HOLD_S:
                self.held[way] = None
                heapq.heappush(queue, held)

    def flush(self) -> None:
        """Send what is due in the outgoing delay queue."""
        self._release_held()
        now = self.clock()
        while self.outbox and self.outbox[0].due <= now:
            self._send(heapq.heappop(self.outbox))

    def send_control(self, msg: Any, peer: Peer) -> None:
        """Send a lock-step answer: the simulation's clock, not the radio, so no impairment applies."""
        self.order += 1
        self._send(_Delayed(0.0, self.order, self._pack(msg), peer, msg))

    def _pack(self, msg: Any) -> bytes:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def _send(self, item: _Delayed) -> None:
        try:
            self.sock.sendto(item.data, item.peer)
            self.stats.sent += 1
            if self.recorder is not None:
                self.recorder.frame(self.name, "out", item.data, item.msg)
        except OSError:  # nobody listening (ICMP refused) or a full buffer: UDP drops it
            self.stats.dropped += 1

    def poll(self, timeout: float = 0.0) -> list[tuple[Any, Peer]]:
        """Read every waiting datagram (waiting up to `timeout` s for the first); parsed messages due now."""
        self.flush()
        if timeout > 0:
            select.select([self.sock], [], [], timeout)
        self.read()
        return self.due()

    def read(self) -> None:
        """Take the waiting datagrams off the socket (for at most READ_BUDGET_S) into the inbox, impaired;
        a lock-step grant passes unimpaired, in its place."""
        stop = time.monotonic() + READ_BUDGET_S
        while True:
            try:
                data, peer = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ECONNREFUSED from an earlier udpout send
                continue
            now = time.monotonic()
            if _is_grant_frame(data):
                self.await_grant = False
                self.order += 1
                heapq.heappush(self.inbox, _Delayed(self.clock(), self.order, data, peer))
            elif self.await_grant:
                pass  # unheard, and no dice drawn
            elif self.limit.allow(peer, now):
                self._impaired("in", data, peer, self.inbox)
            else:
                self.stats.flooded += 1
            if now > stop:
                break

    def due(self) -> list[tuple[Any, Peer]]:
        """The messages of the inbox whose delay is over, parsed, in order."""
        now = self.clock()
        out: list[tuple[Any, Peer]] = []
        while self.inbox and self.inbox[0].due <= now:
            item = heapq.heappop(self.inbox)
            out += [(m, item.peer) for m in self._parse(item.data, item.peer)]
        return out

    def _parse(self, data: bytes, peer: Peer) -> list[Any]:
        parser = self.parsers.get(peer)
        if parser is None:
            parser = self.parsers[peer] = mavlink.MAVLink(None)
            parser.robust_parsing = True
            parser.signing = self.mav.signing
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # whatever a hostile datagram provokes, the vehicle goes on
            self.stats.bad += 1
            return []
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if self.signed:  # pymavlink hands out ids it does not know before checking any signature
            good = [m for m in good if not isinstance(m, mavlink.MAVLink_unknown)]
        self.stats.bad += len(msgs) - len(good)
        if self.signed and len(good) < len(msgs):
            refused = sum(getattr(m, "reason", "") == "Invalid signature" for m in msgs)
            if refused:
                if peer not in self.refused:
                    self.new_offenders.append(peer)
                self.refused[peer] = self.refused.get(peer, 0) + refused
        if good:
            self.peers[peer] = time.monotonic()
            self.stats.received += len(good)
            if self.recorder is not None:
                for m in good:
                    self.recorder.frame(self.name, "in", m.get_msgbuf(), m)
        return good

    def close(self) -> None:
        self.sock.close()


def _is_grant_frame(data: bytes) -> bool:
    """Whether a datagram is one MAVLink 2 COMMAND_LONG carrying a lock-step grant (read off the bytes:
    it must pass before the impairments, which parse nothing). The command is at payload offset 28."""
    return (len(data) >= 12 + 30 and data[0] == 0xFD and int.from_bytes(data[7:10], "little") == _COMMAND_LONG
            and data[1] >= 30 and int.from_bytes(data[38:40], "little") == GRANT)
