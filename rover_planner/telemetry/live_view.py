"""The run's topics streamed live over the Foxglove WebSocket protocol (`foxglove-sdk`), beside the MCAP log.

A second sink of what the recorder writes: the recorder declares each topic it opens and
hands over the very JSON bytes it writes (its `publish` topics and the decoded
`/mavlink/<MSG>` frames; raw frames stay in the log only), so what the live view shows the
log holds. Messages on one topic from several links or directions share one live channel,
as Foxglove merges them when it opens the log.

The run never waits for a viewer: `publish` appends the message to a bounded queue (a deque,
a fraction of a microsecond; queue.Queue's locks cost the recorder more than the rest of
the live view), and when the queue is full the message is dropped for the live view only
and counted (`dropped`); a thread of its own hands what is queued to the SDK every
SEND_EVERY_S, and the SDK keeps at most `message_backlog_size` messages per client and drops
the oldest for a client that reads too slowly.

Streams are thinned to what a viewer can draw: a telemetry topic's message replaces the one
before it from the same source (a MAVLink system and component) that is not sent yet (`thinned`
counts those never sent), so a stream reaches a viewer at most 1 / SEND_EVERY_S times a second
per source however fast the run goes (a lock-stepped run is 20-200x real time; a real vehicle's
streams up to about 25 Hz are not thinned, at 50 Hz the odd one is), and it takes no room in the
queue. A replay that waits for the queue (`wait`) is not thinned.
Topics where each message is an event (EVENT_TOPICS, EVENT_MESSAGES: plans, routes, the map,
status texts, commands, the mission and parameter protocols) always go whole. On two cores that
is what keeps a viewer from slowing the run: every message handed to the SDK costs the run's
process microseconds, and the viewer's own process the CPU the run and the simulator share.

Latching, as foxglove_bridge does for transient-local topics: every topic's last message (a
stream's per source: each vehicle's), and every route (`/route`, `/route/geojson`, up to
ROUTES_KEPT), is kept and sent again when a
client subscribes (and once more RESEND_AGAIN_S later), so a viewer that connects late sees
the map, the routes and the vehicle's state at once (and a MAVLink topic's first message,
sent as it is advertised, before anyone could subscribe, still reaches the viewer). The SDK
sends to a server's clients, not to one of them, so clients already subscribed get those
messages again.

Example (needs the `live` extra; port 0 picks a free one):
    >>> view = LiveView("127.0.0.1", 0)
    >>> view.declare("/planner/events", "rover_planner.PlannerEvent", b"{}")
    >>> view.publish("/planner/events", b'{"kind": "plan"}', 1_700_000_000_000_000_000)
    >>> view.close(); view.forwarded, view.dropped
    (1, 0)
    >>> is_event("/mavlink/STATUSTEXT"), is_event("/mavlink/ATTITUDE"), is_event("/vehicle/pose")
    (True, False, False)
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import deque
from typing import Any

from rover_planner.common.errors import InputError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765  # Foxglove's default for a WebSocket connection
QUEUE_SIZE = 4096  # messages between the run and the SDK: ~2 s of a busy run's telemetry
SEND_EVERY_S = 0.02  # how often the queue goes to the SDK: 50 Hz, faster than a viewer redraws
# The SDK calls on_subscribe before the subscription is in place, and how long it takes to be depends on the
# load: a topic's kept messages go at the next send, and once more this much later (a duplicate at worst).
RESEND_AGAIN_S = 0.5
ROUTES_KEPT = 64  # routes sent again to a late subscriber (the initial plan and the latest replans)
KEPT = {"/route": ROUTES_KEPT, "/route/geojson": ROUTES_KEPT}  # messages kept per topic: 1 unless named here
# Where every message matters (the rest are streams, thinned to the latest of each send).
EVENT_TOPICS = frozenset({"/map", "/route", "/route/geojson", "/planner/log", "/planner/events"})
EVENT_MESSAGES = ("STATUSTEXT", "COMMAND_", "MISSION_", "PARAM_", "HOME_POSITION", "AUTOPILOT_VERSION")
STREAMED_MISSION = "MISSION_CURRENT"  # the one mission message ArduPilot streams (its EXTENDED_STATUS group)
INSTALL_HINT = "needs the Foxglove SDK: pip install -e '.[live]'"


def live_address(text: str) -> tuple[str, int]:
    """`--live [HOST:]PORT` as (host, port); an argparse type (one-line error on bad input).

    >>> live_address("9000"), live_address("0.0.0.0:8765")
    (('127.0.0.1', 9000), ('0.0.0.0', 8765))
    """
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected [HOST:]PORT with a port from 0 to 65535, not {text!r}")
    return host or DEFAULT_HOST, int(port)


def is_event(topic: str) -> bool:
    """Whether every message of `topic` goes to a viewer (False: a stream, thinned to the latest of each send)."""
    name = topic.removeprefix("/mavlink/")
    if name == topic:
        return topic in EVENT_TOPICS
    return name.startswith(EVENT_MESSAGES) and name != STREAMED_MISSION


class LiveView:
    """A Foxglove WebSocket server on `host`:`port` (0: any free port; `port` tells which) streaming what it
    is handed.

    Parameters:
        host (str, default "127.0.0.1"): the address to listen on; "0.0.0.0" for other machines.
        port (int, default 8765): the TCP port; 0 picks a free one.
        queue_size (int, default QUEUE_SIZE): messages waiting for the SDK before new ones are dropped.
        name (str, default "rover-planner"): the server's name, shown by Foxglove.

    InputError (exit 2) if the SDK is not installed or the address cannot be listened on.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, queue_size: int = QUEUE_SIZE,
                 name: str = "rover-planner") -> None:
        try:
            import foxglove
        except ImportError:
            raise InputError("--live", None, "", INSTALL_HINT) from None
        from foxglove.websocket import ServerListener

        class Listener(ServerListener):  # the protocol's other callbacks: its defaults, which do nothing
            def on_subscribe(listener, client: Any, channel: Any) -> None:
                self._viewers.add(client.id)
                self._subscribed_to(channel.id)

        self._fox = foxglove
        self._context = foxglove.Context()  # our channels go to this server only, never the SDK's global sinks
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._context,
                                                 server_listener=Listener())
        except RuntimeError as e:
            raise InputError("--live", None, f"{host}:{port}", str(e).removeprefix("FoxgloveError: ")) from None
        self.host, self.port = host, self._server.port
        self.forwarded = 0  # messages sent to whoever subscribed to them (latched ones sent again not counted)
        self.dropped = 0  # messages the queue had no room for: lost to the live view, never to the log
        self._viewers: set[int] = set()  # the clients that subscribed to anything, ever
        self._channels: dict[str, Any] = {}
        self._topics: dict[int, str] = {}  # SDK channel id -> topic, for subscriptions
        self._streams: set[str] = set()
        self._latest: dict[tuple[str, Any], tuple[bytes, int]] = {}  # per stream and source: not sent yet
        self._stream_messages = 0  # published on streams; those not forwarded were thinned
        self._streams_forwarded = 0
        # Per topic, per source (a stream's: each vehicle's last), the messages kept for a late subscriber.
        self._latched: dict[str, dict[Any, deque[tuple[bytes, int]]]] = {}
        self._size = queue_size
        self._queue: deque[tuple[str, bytes, int]] = deque()
        self._resend: deque[tuple[float, str]] = deque()  # (when, topic): kept messages due again
        self._stopping = threading.Event()
        self._subscribed = threading.Event()
        self._worker = threading.Thread(target=self._send_loop, name="live-view", daemon=True)
        self._worker.start()

    @property
    def url(self) -> str:
        """What to give Foxglove's "Open connection" (Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def declare(self, topic: str, schema_name: str, schema: bytes) -> None:
        """Advertise `topic` (JSON messages, `schema` a JSON Schema named `schema_name`); again: nothing."""
        if topic in self._channels:
            return
        schema_record = self._fox.Schema(name=schema_name, encoding="jsonschema", data=schema)
        channel = self._fox.Channel(topic, schema=schema_record, message_encoding="json", context=self._context)
        self._topics[channel.id()] = topic
        if not is_event(topic):
            self._streams.add(topic)
        # Its BaseChannel: log() without the wrapper's type dispatch, a quarter of the cost (our data is bytes).
        self._channels[topic] = channel.base

    def publish(self, topic: str, data: bytes, t_ns: int, *, source: Any = None, wait: bool = False) -> None:
        """Queue one JSON message on a declared topic, stamped `t_ns` (ns since the epoch), from `source` (what
        a stream is thinned per: a MAVLink message's (system, component)). Never blocks unless `wait` (for a
        replay, which has no run to hold up; nothing is thinned then): a full queue drops it and counts it."""
        if topic in self._streams and not wait:
            self._stream_messages += 1
            self._latest[(topic, source)] = (data, t_ns)
            return
        while wait and len(self._queue) >= self._size and self._worker.is_alive():
            time.sleep(SEND_EVERY_S)
        if len(self._queue) >= self._size:
            self.dropped += 1
        else:
            self._queue.append((topic, data, t_ns))

    def _send_loop(self) -> None:
        while not self._stopping.wait(SEND_EVERY_S):
            self._send_queued()
        self._send_queued()
        # Closing: a viewer that subscribed a moment ago still gets the kept messages due to it, now and once
        # more a send later, rather than the run waiting up to RESEND_AGAIN_S for the copy due then.
        due = set(topic for _, topic in self._resend)
        if due:
            for topic in due:
                self._send_kept(topic)
            time.sleep(SEND_EVERY_S)
            for topic in due:
                self._send_kept(topic)

    def _send_queued(self) -> None:
        now = time.monotonic()
        while self._resend and self._resend[0][0] <= now:  # subscriptions: the topic's kept messages again
            self._send_kept(self._resend.popleft()[1])
        while self._queue:
            self._send(*self._queue.popleft())
        # A new dict for publish, this one for us: a message published into it after this (publish had fetched
        # it before) is not sent, only counted thinned, and its stream's next message replaces it.
        latest, self._latest = self._latest, {}
        for (topic, source), (data, t_ns) in list(latest.items()):
            self._send(topic, data, t_ns, source)
            self._streams_forwarded += 1

    def _send_kept(self, topic: str) -> None:
        """The messages kept for a late subscriber of `topic`, sent again (not counted)."""
        for kept in self._latched.get(topic, {}).values():
            for data, t in kept:
                self._channels[topic].log(data, t)

    def _send(self, topic: str, data: bytes, t_ns: int, source: Any = None) -> None:
        channel = self._channels[topic]
        if channel.has_sinks():  # log() lets go of the GIL and so costs the run a thread switch: not for nobody
            channel.log(data, t_ns)
        self.forwarded += 1
        kept = self._latched.setdefault(topic, {})
        if source not in kept:
            kept[source] = deque(maxlen=KEPT.get(topic, 1))
        kept[source].append((data, t_ns))

    @property
    def thinned(self) -> int:
        """Stream messages never sent, a later one on the same topic having replaced them."""
        return self._stream_messages - self._streams_forwarded

    def _subscribed_to(self, channel_id: int) -> None:
        """A client subscribed (the SDK's thread): the topic's kept messages go again with the next send, after
        the SDK has finished the subscription."""
        self._subscribed.set()
        topic = self._topics.get(channel_id)
        if topic is not None:
            now = time.monotonic()
            self._resend.extend(((now, topic), (now + RESEND_AGAIN_S, topic)))

    def wait_for_subscriber(self, timeout_s: float | None = None) -> bool:
        """Wait until a client has subscribed to a topic (at most `timeout_s`; None: until then); whether one has.
        For a replay, which would otherwise stream to nobody."""
        return self._subscribed.wait(timeout_s)

    def close(self) -> None:
        """Send what is queued (waiting at most a few seconds), then stop the server (idempotent)."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        self._worker.join(timeout=5.0)  # a sender stuck longer: the daemon thread ends with the process
        self._server.stop()

    def summary(self) -> str:
        """One line for the command's end: where it was served, what it streamed and dropped."""
        viewers = len(self._viewers)
        return (f"live view {self.url}: {viewers} viewer{'' if viewers == 1 else 's'}, {self.forwarded} messages "
                f"streamed, {self.thinned} thinned, {self.dropped} dropped")
