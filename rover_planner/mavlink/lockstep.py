"""Lock-step simulated time between a ground station and a simulated vehicle (docs/sitl.md).

A simulator started with `--lockstep` advances only as far as its controlling ground station
grants. The grant is a COMMAND_LONG `MAV_CMD_USER_1` whose param1 is the absolute loop tick
(50 Hz, as ArduPilot Rover's main loop) the vehicle may run to. At the first tick it runs, the
vehicle handles every frame that reached it before the grant (frames after it wait for the next
window). It runs to the granted tick, or stops after that first tick if it handled any frame then
(each request and answer of a transfer costs one loop, as on the real vehicle), and answers with
COMMAND_ACK (`MAV_CMD_USER_1`, ACCEPTED, `result_param2` = the tick it stands at). Grant and answer
are the simulation's clock, not the radio: no loss or delay applies to them.

The ground station grants the next window only when it waits for the vehicle (pymavlink's idle
hooks: nothing left to read) and has read the answer to the last grant, so it has handled every
frame of that window and sent what it decided. A drive is thus the same on any machine under any
load, and as fast as the two processes can go; while the planner computes, the vehicle waits.

Example:
    >>> is_grant(mavlink.MAVLink_command_long_message(1, 0, GRANT, 0, 250.0, 0, 0, 0, 0, 0, 0))
    True
    >>> tick_s(250)
    5.0
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GRANT = mavlink.MAV_CMD_USER_1
LOOP_HZ = 50  # ticks a simulated second
WINDOW_TICKS = 5  # a window while nothing is asked of the vehicle: 0.1 s, one period of the lidar
# Until the vehicle first answers, a grant is sent again every RESEND_S wall seconds: the first may reach
# a simulator that is still starting. Grants name an absolute tick; the vehicle ignores a second copy.
RESEND_S = 0.5


def tick_s(tick: int) -> float:
    """The simulated time of `tick`, in seconds."""
    return tick / LOOP_HZ


def is_grant(msg: Any) -> bool:
    """Whether `msg` grants simulated time."""
    return msg.get_type() == "COMMAND_LONG" and msg.command == GRANT


def grant_ack(tick: int, target_system: int, target_component: int) -> Any:
    """The vehicle's answer to a grant: it stands at `tick`, and everything it sent before is out."""
    return mavlink.MAVLink_command_ack_message(GRANT, mavlink.MAV_RESULT_ACCEPTED, 0, tick, target_system,
                                              target_component)


class LockStep:
    """The ground station's side: grants `conn`'s vehicle simulated time whenever we wait for it.

    `now()` is the vehicle's simulated time (seconds) as of the last answer, or the wall clock once the
    vehicle has refused a grant; `link_clock(conn)` gives it to every wait on `conn`, so that timeouts and
    retries count simulated seconds.
    """

    def __init__(self, conn: Any, window_ticks: int = WINDOW_TICKS) -> None:
        self.conn = conn
        self.window = window_ticks
        self.granted = 0  # the last tick granted
        self.reached = 0  # the tick the vehicle said it stands at
        self.answered = True  # the last grant was answered (nothing granted yet counts as answered)
        self.target = 0  # the vehicle's sysid once heard (0: whoever listens)
        self.sent_at = 0.0  # wall time the last grant went out
        self.refused = False  # the vehicle answered a grant with a refusal: it runs free, in wall time
        conn.message_hooks.append(self._on_message)
        conn.idle_hooks.append(self._on_idle)
        conn.lockstep = self

    @property
    def stepped(self) -> bool:
        """Whether the vehicle lock-steps (it has not refused a grant)."""
        return not self.refused

    def now(self) -> float:
        # Read at every call, so a clock taken before a refusal (a MissionClient's) turns to wall time with it.
        return time.monotonic() if self.refused else tick_s(self.reached)

    def _on_message(self, _conn: Any, msg: Any) -> None:
        if self.refused:
            return
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and msg.command == GRANT and msg.result != mavlink.MAV_RESULT_ACCEPTED:
            self.refused = True  # not a lock-stepping vehicle: every wait counts wall time again
        elif kind == "COMMAND_ACK" and msg.command == GRANT:
            tick = int(getattr(msg, "result_param2", 0))
            if tick < self.reached:  # the vehicle restarted: its ticks count from 0 again
                self.granted = tick
            self.reached = tick
            self.answered = True
        elif kind == "HEARTBEAT" and not self.target and msg.type != mavlink.MAV_TYPE_GCS:
            self.target = msg.get_srcSystem()

    def _on_idle(self, conn: Any) -> None:
        if self.refused:
            return
        if self.answered:
            self.granted = self.reached + self.window
            self.answered = False
        elif self.reached or time.monotonic() - self.sent_at < RESEND_S:
            return
        self.sent_at = time.monotonic()
        conn.mav.command_long_send(self.target, 0, GRANT, 0, float(self.granted), 0, 0, 0, 0, 0, 0)


STALL_S = 10.0  # wall seconds a lock-stepped vehicle may leave a grant unanswered before a wait gives up


def link_clock(conn: Any) -> Callable[[], float]:
    """The clock every wait on `conn` counts in: the vehicle's simulated time when lock-stepped,
    else the wall clock."""
    lock = getattr(conn, "lockstep", None)
    return lock.now if lock is not None else time.monotonic


def recv(conn: Any, kinds: list[str], timeout_s: float, accept: Callable[[Any], bool] = lambda msg: True) -> Any:
    """The next message of `kinds` that `accept` takes, on `conn` within `timeout_s` seconds of its clock,
    or None.

    Lock-stepped, the deadline is checked after every window (the grant's answer ends the wait for
    it), so a timeout expires at the same simulated instant on any machine; a vehicle that stops
    answering grants for STALL_S wall seconds times the wait out too.
    """
    lock = getattr(conn, "lockstep", None)
    clock = link_clock(conn)
    deadline = clock() + timeout_s
    stall = time.monotonic() + STALL_S
    while True:
        stepped = lock is not None and lock.stepped
        left = deadline - clock()
        if left <= 0 or (stepped and time.monotonic() > stall):
            return None
        msg = conn.recv_match(type=[*kinds, "COMMAND_ACK"] if stepped else kinds, blocking=True,
                              timeout=0.5 if stepped else min(left, 0.5))
        if msg is None:
            continue
        if msg.get_type() == "COMMAND_ACK" and msg.command == GRANT:
            stall = time.monotonic() + STALL_S
        elif msg.get_type() in kinds and accept(msg):
            return msg


def pause(conn: Any, seconds: float) -> None:
    """Let `seconds` of the link's clock pass (the vehicle's time when lock-stepped), every message that
    arrives meanwhile observed by the connection's hooks."""
    recv(conn, [], seconds)
