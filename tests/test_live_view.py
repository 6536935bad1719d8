"""`--live`: the run's topics over the Foxglove WebSocket protocol, checked by a client we did not write.

The client is @foxglove/ws-protocol's FoxgloveClient under node (tests/live_client.js), installed
from npm into a cache folder outside the repository the first time; without node, npm or the
registry these tests are skipped, saying why. Runs are real: `rover-planner run` starts the
bundled simulator, the MCAP log is read back with our reader.
"""

from __future__ import annotations

import collections
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from rover_planner.cli.main import main
from rover_planner.telemetry.foxglove_messages import FOXGLOVE_SCHEMAS, foxglove_schema
from rover_planner.telemetry.log_reader import LogReader, is_raw
from rover_planner.telemetry.log_topics import EVENTS_TOPIC

REPO = Path(__file__).resolve().parent.parent
CLIENT_JS = Path(__file__).resolve().parent / "live_client.js"
NPM_CACHE = Path(os.environ.get("ROVER_PLANNER_NPM_CACHE", Path.home() / ".cache" / "rover-planner-npm"))
NPM_PACKAGES = ["@foxglove/ws-protocol@0.8", "ws@8"]
MISSION = "missions/paper_setup1.yaml"
FIXED_TOPICS = [*FOXGLOVE_SCHEMAS, EVENTS_TOPIC]  # the list, beside the /mavlink/<MSG> topics
WAIT_S = 180.0  # for a run to get somewhere (the first run of a session compiles the search core)


@pytest.fixture(scope="module")
def node_env() -> dict[str, str]:
    """The environment in which node finds the client's packages (installed here the first time)."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node and npm are needed for the Foxglove client (@foxglove/ws-protocol)")
    modules = NPM_CACHE / "node_modules"
    if not (modules / "@foxglove" / "ws-protocol").is_dir() or not (modules / "ws").is_dir():
        try:
            done = subprocess.run([npm, "install", "--prefix", str(NPM_CACHE), "--no-audit", "--no-fund",
                                   *NPM_PACKAGES], capture_output=True, text=True, timeout=300)
        except subprocess.TimeoutExpired:
            pytest.skip("npm install of @foxglove/ws-protocol took over 5 minutes (no registry?)")
        if done.returncode != 0:
            pytest.skip(f"npm install of @foxglove/ws-protocol failed: {done.stderr.strip().splitlines()[-1:]}")
    return {**os.environ, "NODE_PATH": str(modules)}


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Lines:
    """A child process's stdout read line by line on a thread, so it never blocks on a full pipe; `until`
    waits (bounded) for what has been read to satisfy a condition."""

    def __init__(self, proc: subprocess.Popen[str], parse: Callable[[str], Any]) -> None:
        self.proc = proc
        self.items: list[Any] = []
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(parse,), daemon=True)
        self._thread.start()

    def _read(self, parse: Callable[[str], Any]) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._changed:
                self.items.append(parse(line))
                self._changed.notify_all()
        with self._changed:
            self.items.append(None)  # end of output
            self._changed.notify_all()

    def until(self, condition: Callable[[list[Any]], bool], timeout_s: float, what: str) -> None:
        with self._changed:
            if not self._changed.wait_for(lambda: condition(self.items) or None in self.items, timeout_s) or (
                    not condition(self.items)):
                raise AssertionError(f"{what}: not seen within {timeout_s} s (output ended: {None in self.items})")

    def finish(self, timeout_s: float) -> None:
        self._thread.join(timeout_s)


class Client(Lines):
    """tests/live_client.js on `url`, subscribed to `topics` (None: every topic)."""

    def __init__(self, env: dict[str, str], url: str, topics: list[str] | None = None) -> None:
        proc = subprocess.Popen(["node", str(CLIENT_JS), url, *(topics or [])], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)
        super().__init__(proc, json.loads)

    def events(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.items if e is not None and e["event"] == kind]

    def messages(self, topic: str) -> list[dict[str, Any]]:
        return [e for e in self.events("message") if e["topic"] == topic]

    def has(self, topic: str) -> Callable[[list[Any]], bool]:
        return lambda items: any(e is not None and e["event"] == "message" and e["topic"] == topic for e in items)

    def stop(self) -> None:
        """SIGKILL (the client vanishing); only the process this test started."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        self.finish(10)


def rover_planner(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "rover_planner", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def watched_to_the_end(proc: subprocess.Popen[str], client: Client, timeout_s: float) -> tuple[str, str]:
    """`proc`'s output once it has ended (within `timeout_s`) and `client` has seen its server close; the client
    stopped, and `proc` killed if it is still running, whatever happens."""
    try:
        out, err = proc.communicate(timeout=timeout_s)
        client.until(lambda items: bool(client.events("close")), 30.0, "the server closing")
        return out, err
    finally:
        client.stop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)


def topic_counts(path: Path) -> collections.Counter[str]:
    return collections.Counter(ch.topic for ch, _ in LogReader(path).messages() if not is_raw(ch))


def check_schemas(client: Client) -> None:
    """Foxglove's topics are advertised with Foxglove's published schemas, and every message received
    validates against the schema its topic was advertised with."""
    advertised = {e["topic"]: e for e in client.events("advertise")}
    for topic, name in FOXGLOVE_SCHEMAS.items():
        assert advertised[topic]["schemaName"] == name
        assert json.loads(advertised[topic]["schema"]) == json.loads(foxglove_schema(name))
    validators = {}
    for topic, ad in advertised.items():
        assert (ad["encoding"], ad["schemaEncoding"]) == ("json", "jsonschema"), topic
        schema = json.loads(ad["schema"])
        validators[topic] = jsonschema.validators.validator_for(schema)(schema)
    for e in client.events("message"):
        validators[e["topic"]].validate(json.loads(e["data"]))


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    """A lock-stepped run without --live: its exit code and log."""
    log = tmp_path_factory.mktemp("baseline") / "run.mcap"
    run = rover_planner("run", MISSION, "--log", str(log))
    run.communicate(timeout=WAIT_S)
    return run.returncode, log


def test_a_live_run_is_seen_by_a_foxglove_client_and_a_late_one_gets_map_and_route_at_once(
        node_env: dict[str, str], tmp_path: Path) -> None:
    port = free_tcp_port()
    url = f"ws://127.0.0.1:{port}"
    log = tmp_path / "live.mcap"
    # Free-running at 2x real time (`run --speedup`): the drive lasts long enough for a client to join midway.
    run = rover_planner("run", MISSION, "--speedup", "2", "--log", str(log), "--live", f"127.0.0.1:{port}")
    watcher = Client(node_env, url)
    late = None
    try:
        watcher.until(watcher.has("/route"), WAIT_S, "the first route")
        late = Client(node_env, url, ["/map", "/route", "/route/geojson"])
        late.until(lambda items: late.has("/map")(items) and late.has("/route")(items), 60.0,
                   "/map and /route for the late client")
        assert run.poll() is None, "the run ended before the late client joined: nothing shows it came late"
        subscribed = {e["topic"]: e["timeMs"] * 1_000_000 for e in late.events("subscribe")}
        for topic in ("/map", "/route"):
            first = late.messages(topic)[0]
            # Stamped before the client asked for it: sent to it on subscribing, not newly published.
            assert int(first["logTimeNs"]) < subscribed[topic], topic
        late.stop()  # a viewer vanishing mid-run
        _, err = run.communicate(timeout=WAIT_S)
        assert run.returncode == 0, err
        watcher.until(lambda items: bool(watcher.events("close")), 30.0, "the server closing")
    finally:
        for c in (watcher, late):
            if c is not None:
                c.stop()
        if run.poll() is None:
            run.kill()
            run.communicate(timeout=30)
    advertised = {e["topic"] for e in watcher.events("advertise")}
    assert set(FIXED_TOPICS) <= advertised
    assert {"/mavlink/HEARTBEAT", "/mavlink/GLOBAL_POSITION_INT", "/mavlink/OBSTACLE_DISTANCE"} <= advertised
    assert "/mavlink/raw" not in advertised
    for topic in FIXED_TOPICS:
        assert watcher.messages(topic), f"no message on {topic}"
    check_schemas(watcher)
    # What the viewer was shown, the log holds (latched messages sent again included).
    recorded = {(ch.topic, m.data.decode()) for ch, m in LogReader(log).messages()}
    assert {(e["topic"], e["data"]) for e in watcher.events("message")} <= recorded
    assert "messages streamed" in err


def test_a_stalled_then_killed_client_changes_neither_the_run_nor_its_log(
        node_env: dict[str, str], tmp_path: Path, baseline: tuple[int, Path]) -> None:
    port = free_tcp_port()
    log = tmp_path / "live.mcap"
    run = rover_planner("run", MISSION, "--log", str(log), "--live", f"127.0.0.1:{port}")
    progress = Lines(run, str)
    client = Client(node_env, f"ws://127.0.0.1:{port}")
    try:
        client.until(lambda items: bool(client.events("message")), WAIT_S, "a first message")
        client.proc.send_signal(signal.SIGSTOP)  # a viewer that stops reading
        progress.until(lambda lines: any(line and line.startswith("waypoint") for line in lines), WAIT_S,
                       "the drive under way")
        client.stop()  # ... and then vanishes, the drive still going
        run.wait(timeout=WAIT_S)
    finally:
        client.stop()
        if run.poll() is None:
            run.kill()
            run.wait(timeout=30)
    progress.finish(10)
    code, base_log = baseline
    assert run.returncode == code == 0
    assert topic_counts(log) == topic_counts(base_log)  # lock-step: the same drive, message for message


def test_compare_streams_every_drive_to_one_viewer(node_env: dict[str, str], tmp_path: Path) -> None:
    """`compare --live`: one server for the whole comparison, each drive streamed to it in turn; what the
    viewer was shown, the drives' logs hold."""
    port = free_tcp_port()
    # Free-running at 2x real time: the first drive lasts long enough for the client to be subscribed.
    cmp = rover_planner("compare", MISSION, "--algorithms", "astar,amended", "--speedup", "2", "--json",
                        "--logs", str(tmp_path), "--live", f"127.0.0.1:{port}")
    watcher = Client(node_env, f"ws://127.0.0.1:{port}", [EVENTS_TOPIC, "/route", "/vehicle/fix"])
    out, err = watched_to_the_end(cmp, watcher, 2 * WAIT_S)
    assert cmp.returncode == 0, err
    rows = json.loads(out)["rows"]
    assert [(r["algorithm"], r["goal"]) for r in rows] == [("astar", True), ("amended", True)]
    done = [json.loads(e["data"]) for e in watcher.messages(EVENTS_TOPIC)]
    assert [e["kind"] for e in done if e["kind"] == "done"] == ["done", "done"]  # both drives, to the end
    check_schemas(watcher)
    recorded = {(ch.topic, m.data.decode()) for log in tmp_path.glob("*.mcap") for ch, m in LogReader(log).messages()}
    assert len(list(tmp_path.glob("*.mcap"))) == 2
    assert {(e["topic"], e["data"]) for e in watcher.events("message")} <= recorded


def test_serve_streams_a_go_tos_route_to_a_foxglove_client(node_env: dict[str, str], tmp_path: Path) -> None:
    """`serve --live`: a ground station's go-to is planned and uploaded, and the viewer sees the
    route it was given and the rover driving it; what it was shown, serve's log holds."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    from sitl_harness import WALL_MISSION, command, send_goto, serving, simulator_thread, wait_for, wall_mission

    mission_file = tmp_path / "wall.yaml"
    mission_file.write_text(WALL_MISSION)
    mission = wall_mission()
    port, log = free_tcp_port(), tmp_path / "serve.mcap"
    watcher = None
    try:
        with simulator_thread(mission, speedup=10.0) as sim, serving(
                mission_file, sim.link.address[1], "--log", str(log), "--live", f"127.0.0.1:{port}") as (_, gcs):
            watcher = Client(node_env, f"ws://127.0.0.1:{port}", [EVENTS_TOPIC, "/route", "/vehicle/fix"])
            watcher.until(lambda items: len(watcher.events("subscribe")) == 3, 60.0, "the three subscriptions")
            assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            send_goto(gcs, mission, 10.25, 8.25)
            wait_for(gcs, "COMMAND_ACK", timeout=30, condition=lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION)
            watcher.until(watcher.has("/route"), 60.0, "the go-to's route")
            watcher.until(watcher.has("/vehicle/fix"), 60.0, "the rover's position")
        watcher.until(lambda items: bool(watcher.events("close")), 30.0, "the server closing")
    finally:
        if watcher is not None:
            watcher.stop()
    check_schemas(watcher)
    recorded = {(ch.topic, m.data.decode()) for ch, m in LogReader(log).messages()}
    assert {(e["topic"], e["data"]) for e in watcher.events("message")} <= recorded


def test_replay_streams_a_log_to_a_foxglove_client(node_env: dict[str, str], baseline: tuple[int, Path]) -> None:
    port = free_tcp_port()
    replay = rover_planner("replay", str(baseline[1]), "--live", f"127.0.0.1:{port}", "--rate", "max")
    client = Client(node_env, f"ws://127.0.0.1:{port}")
    _, err = watched_to_the_end(replay, client, WAIT_S)
    assert replay.returncode == 0, err
    assert set(FIXED_TOPICS) <= {e["topic"] for e in client.events("advertise")}
    for topic in ("/vehicle/pose", "/map", "/route"):
        assert client.messages(topic), f"no message on {topic}"
    check_schemas(client)


def test_the_live_view_drops_for_itself_when_its_queue_is_full() -> None:
    from rover_planner.telemetry.live_view import LiveView

    view = LiveView("127.0.0.1", 0, queue_size=1)
    view.declare(EVENTS_TOPIC, "rover_planner.PlannerEvent", b"{}")
    for _ in range(20_000):
        view.publish(EVENTS_TOPIC, b'{"kind": "plan"}', 1)
    view.close()
    assert view.forwarded + view.dropped == 20_000
    assert view.dropped > 0


def test_live_without_the_sdk_says_how_to_install_it(tmp_path: Path) -> None:
    blocked = ("import sys; sys.modules['foxglove'] = None\n"  # as if foxglove-sdk were not installed
               "from rover_planner.cli.main import main\n"
               f"raise SystemExit(main(['run', {MISSION!r}, '--live', '0', '--log', {str(tmp_path / 'x.mcap')!r}]))")
    done = subprocess.run([sys.executable, "-c", blocked], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["rover-planner: error: --live: needs the Foxglove SDK: "
                                                "pip install -e '.[live]'"]
    assert not (tmp_path / "x.mcap").exists()


def test_layout_names_only_topics_a_run_publishes(tmp_path: Path) -> None:
    out = tmp_path / "layout.json"
    assert main(["layout", "--out", str(out)]) == 0
    layout = json.loads(out.read_text())
    kinds = collections.Counter(panel_id.split("!")[0] for panel_id in layout["configById"])
    assert kinds == {"3D": 1, "map": 1, "Plot": 2, "RosOut": 1, "Table": 1}
    text = json.dumps(layout["configById"])
    named = {t for t in FIXED_TOPICS if f'"{t}' in text}
    assert {"/map", "/route", "/obstacles", "/vehicle/pose", "/vehicle/fix", "/planner/log"} <= named
    mavlink = {part.split('"')[0].split(".")[0] for part in text.split('"/mavlink/')[1:]}
    from pymavlink.dialects.v20 import ardupilotmega as mavlink_dialect

    assert all(hasattr(mavlink_dialect, f"MAVLink_{name.lower()}_message") for name in mavlink), mavlink


def test_the_live_view_thins_streams_to_each_sources_latest_but_sends_every_event() -> None:
    from rover_planner.telemetry.live_view import LiveView

    view = LiveView("127.0.0.1", 0)
    view.declare("/mavlink/ATTITUDE", "ardupilotmega.ATTITUDE", b"{}")
    view.declare(EVENTS_TOPIC, "rover_planner.PlannerEvent", b"{}")
    view._stopping.set()  # the sending thread ends: what is published below goes in the sends made here
    view._worker.join(timeout=10)
    for i in range(500):
        view.publish("/mavlink/ATTITUDE", b'{"time_boot_ms": %d}' % i, i, source=(1, 1))
        view.publish("/mavlink/ATTITUDE", b'{"time_boot_ms": %d}' % i, i, source=(2, 1))  # another vehicle's
        view.publish(EVENTS_TOPIC, b'{"kind": "plan"}', i)
    view._send_queued()
    assert (view.forwarded, view.thinned, view.dropped) == (502, 998, 0)  # each vehicle's latest, every event
    assert {source: list(kept) for source, kept in view._latched["/mavlink/ATTITUDE"].items()} == {
        (1, 1): [(b'{"time_boot_ms": 499}', 499)], (2, 1): [(b'{"time_boot_ms": 499}', 499)]}  # for late viewers
    for i in range(10):  # a replay waiting for the queue: nothing thinned
        view.publish("/mavlink/ATTITUDE", b'{"time_boot_ms": %d}' % i, i, source=(1, 1), wait=True)
    view._send_queued()
    view._server.stop()
    assert (view.forwarded, view.thinned) == (512, 998)
