"""MCAP logs of real runs, checked with the mcap reader: well-formed, complete, equal on both sides of the link."""

from __future__ import annotations

import base64
import contextlib
import hashlib
import itertools
import json
import re
import resource
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from conftest import MISSIONS
from mcap.reader import make_reader
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import event_kinds

from rover_planner.mavlink.mavlink_json import message_json
from rover_planner.mavlink.vehicle_commands import connect
from rover_planner.mission.schema import load_mission
from rover_planner.operations.sitl_process import SitlProcess
from rover_planner.telemetry.foxglove_messages import FOXGLOVE_SCHEMAS
from rover_planner.telemetry.log_reader import LogReader, from_vehicle, is_raw
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog

MISSION = MISSIONS / "paper_setup2.yaml"  # every route of an empty map crosses a wall: a replan is sure
SCHEMA_DIR = Path(__file__).resolve().parents[1] / "rover_planner" / "telemetry" / "foxglove_schemas"


def _planner(*args: str, timeout: float = 180, **kw) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_planner", *args], capture_output=True, text=True,
                          timeout=timeout, **kw)


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    """A `run` of paper setup 2 in the unknown environment, logged by the planner and by the stub."""
    d = tmp_path_factory.mktemp("logs")
    planner_log, stub_log = d / "planner.mcap", d / "stub.mcap"
    sitl = SitlProcess(MISSION, 10.0, extra=["--log", str(stub_log)])
    try:
        r = _planner("run", str(MISSION), "--connect", sitl.url, "--known", "none", "--log", str(planner_log))
    finally:
        sitl.stop()
    assert r.returncode == 0, r.stderr
    return planner_log, stub_log, r


def _records(path: Path) -> list[tuple[object, object]]:
    log = LogReader(path)
    out = list(log.messages())
    assert log.complete, log.error
    return out


def test_schemas_channels_and_messages_are_well_formed(recorded_run):
    planner_log, _, _ = recorded_run
    with open(planner_log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        validators = {}
        for sid, schema in summary.schemas.items():
            assert schema.encoding == "jsonschema"
            doc = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(doc)
            validators[sid] = jsonschema.Draft202012Validator(doc)
        checked = Counter()
        total = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            total += 1
            assert channel.message_encoding == "json" and schema is not None
            if checked[channel.id] < 25:  # every channel, a sample of its messages
                errors = list(validators[schema.id].iter_errors(json.loads(message.data)))
                assert not errors, f"{channel.topic}: {errors[0].message}"
                checked[channel.id] += 1
        assert total == summary.statistics.message_count
        topics = {ch.topic for ch in summary.channels.values()}
    # Foxglove's own schemas, under the names Foxglove expects, on every topic the issue names.
    assert set(FOXGLOVE_SCHEMAS) <= topics
    for ch in summary.channels.values():
        if ch.topic in FOXGLOVE_SCHEMAS:
            schema = summary.schemas[ch.schema_id]
            assert schema.name == FOXGLOVE_SCHEMAS[ch.topic]
            assert schema.data == (SCHEMA_DIR / f"{schema.name.split('.')[1]}.json").read_bytes()
        elif ch.topic.startswith("/mavlink/"):
            assert {"link", "direction"} <= set(ch.metadata)
            if not is_raw(ch):
                assert {"sysid", "compid"} <= set(ch.metadata)
                assert summary.schemas[ch.schema_id].name == "mavlink." + ch.topic.split("/")[-1]


def test_raw_frames_reparse_to_their_decoded_copies(recorded_run):
    planner_log, _, _ = recorded_run
    parser = mavlink.MAVLink(None)
    records = _records(planner_log)
    pairs = 0
    for (ch, m), (ch2, m2) in itertools.pairwise(records):
        if not is_raw(ch):
            continue
        frame = base64.b64decode(json.loads(m.data)["data"])
        msg = parser.parse_buffer(frame)[0]
        assert ch2.topic == f"/mavlink/{msg.get_type()}" and m2.log_time == m.log_time
        assert ch2.metadata["direction"] == ch.metadata["direction"] and m2.sequence == m.sequence == msg.get_seq()
        assert m2.data == message_json(msg)
        pairs += 1
    assert pairs > 500


def _frames(path: Path, direction: str) -> list[tuple[int, bytes]]:
    return [(m.log_time, base64.b64decode(json.loads(m.data)["data"])) for ch, m in _records(path)
            if is_raw(ch) and ch.metadata["direction"] == direction]


def test_both_sides_recorded_the_same_frames(recorded_run):
    planner_log, stub_log, _ = recorded_run
    p_in, p_out = _frames(planner_log, "in"), _frames(planner_log, "out")
    s_in, s_out = _frames(stub_log, "in"), _frames(stub_log, "out")
    assert len(p_in) > 500 and len(p_out) >= 8
    # Everything one side received, the other sent; everything sent before the receiver stopped
    # (less half a second in flight), the receiver recorded. Counted as multisets of frame bytes.
    for received, sent in ((p_in, s_out), (s_in, p_out)):
        got = Counter(f for _, f in received)
        assert not got - Counter(f for _, f in sent)
        end = max(t for t, _ in received)
        early = Counter(f for t, f in sent if t < end - 500_000_000)
        assert not early - got
        assert sum(early.values()) > 0.5 * sum(got.values())


def test_metadata_and_attachments(recorded_run):
    planner_log, stub_log, _ = recorded_run
    log = LogReader(planner_log)
    events = [json.loads(m.data)["kind"] for ch, m in log.messages() if ch.topic == "/planner/events"]
    assert events[:2] == ["vehicle_params", "plan"] and "replan" in events and "upload" in events
    assert events[-2:] == ["goal", "done"]
    meta = log.metadata["rover-planner"]
    assert meta["command"] == "run" and meta["mission_sha256"] == hashlib.sha256(MISSION.read_bytes()).hexdigest()
    assert {"version.rover-planner", "version.pymavlink", "version.mcap"} <= set(meta)
    assert "--known none" in meta["argv"]
    assert log.metadata["autopilot_version"]["sysid"] == "1"
    assert log.attachments[str(MISSION.resolve())] == MISSION.read_bytes()
    stub = LogReader(stub_log)
    list(stub.messages())
    assert stub.metadata["rover-planner"]["command"] == "rover-sitl"


def test_replay_summary_matches_the_run(recorded_run):
    planner_log, _, run = recorded_run
    r = _planner("replay", str(planner_log), "--json")
    assert r.returncode == 0, r.stderr
    a = json.loads(r.stdout)
    m = re.search(r"goal reached: ([\d.]+) s travel .*?, ([\d.]+) m, \d+ turns, (\d+) replans, (\d+) collisions",
                  run.stdout)
    assert m is not None, run.stdout
    assert a["complete"] and a["replans"] == int(m.group(3)) and a["collisions"] == int(m.group(4)) == 0
    assert a["distance_m"] == pytest.approx(float(m.group(2)), rel=0.05)
    assert len(a["uploads"]) == a["plans"] + a["replans"] and all(u["accepted"] for u in a["uploads"])
    assert a["waypoints_reached"] >= 1 and a["turns"] >= 1 and a["obstacle_reports"] > 0
    assert a["min_clearance_m"] is not None and a["min_clearance_m"] > 0
    assert a["links"][0]["lost"] == 0 and a["messages"]["GLOBAL_POSITION_INT"]["from vehicle"] > 100
    # The stub's own log tells the same drive.
    s = json.loads(_planner("replay", str(recorded_run[1]), "--json").stdout)
    assert s["distance_m"] == pytest.approx(a["distance_m"], rel=0.05) and s["collisions"] == 0


def test_replay_png_and_comparison(recorded_run, tmp_path):
    planner_log, stub_log, _ = recorded_run
    png = tmp_path / "run.png"
    r = _planner("replay", str(planner_log), "--png", str(png))
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = _planner("replay", str(planner_log), str(stub_log))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].split()[0] == "log" and lines[1].startswith(str(planner_log)) and lines[2].startswith(str(stub_log))


def test_udp_replay_sends_the_vehicle_frames_bit_for_bit(recorded_run):
    planner_log, _, _ = recorded_run
    expected = [base64.b64decode(json.loads(m.data)["data"]) for ch, m in _records(planner_log)
                if is_raw(ch) and from_vehicle(ch)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 * 2**20)
        sock.settimeout(0.5)
        port = sock.getsockname()[1]
        proc = subprocess.Popen([sys.executable, "-m", "rover_planner", "replay", str(planner_log), "--udp",
                                 f"udpout:127.0.0.1:{port}", "--rate", "max"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        got: list[bytes] = []
        deadline = time.monotonic() + 60
        try:
            while len(got) < len(expected) and time.monotonic() < deadline:
                try:
                    got.append(sock.recv(65535))
                except TimeoutError:
                    if proc.poll() is not None:
                        break
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, proc.stderr.read() if proc.stderr else ""
    assert got == expected


@contextlib.contextmanager
def _run_recording(log: Path):
    """`run` against a slow simulator we started, handed over once its log holds some driving."""
    sitl = SitlProcess(MISSION, 2.0)
    proc = subprocess.Popen([sys.executable, "-m", "rover_planner", "run", str(MISSION), "--connect", sitl.url,
                             "--log", str(log)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # Driving: the log (flushed every second) holds the upload, then grows by a few seconds of it.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "upload" not in event_kinds(log):
            time.sleep(0.2)
        uploaded = log.stat().st_size if log.exists() else 0
        while time.monotonic() < deadline and log.stat().st_size < uploaded + 40_000:
            time.sleep(0.2)
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)
        sitl.stop()


def test_log_cut_by_sigkill_is_still_analysed(tmp_path):
    log = tmp_path / "killed.mcap"
    with _run_recording(log) as proc:
        time.sleep(1.5)
        killed_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    r = _planner("replay", str(log), "--json")
    assert r.returncode == 0, r.stderr
    assert "the log ends early" in r.stderr and "Traceback" not in r.stderr
    a = json.loads(r.stdout)
    assert not a["complete"] and a["distance_m"] > 0 and a["messages"]["GLOBAL_POSITION_INT"]["from vehicle"] > 10
    # Flushed at least every second: what came in up to ~a second before the kill is on disk.
    last = max(m.log_time for _, m in LogReader(log).messages())
    assert last > killed_ns - 2_500_000_000


def _limit_file_size() -> None:
    # A "disk" that fills up after 150 kB: writes past it fail with EFBIG instead of killing us.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))


def test_disk_full_mid_run_warns_and_the_mission_goes_on(tmp_path):
    log = tmp_path / "full.mcap"
    r = _planner("run", str(MISSION), "--known", "none", "--log", str(log),
                 preexec_fn=_limit_file_size)
    assert r.returncode == 0, r.stderr
    assert "goal reached" in r.stdout
    assert "recording stopped" in r.stderr and "Traceback" not in r.stderr
    a = _planner("replay", str(log), "--json")
    assert a.returncode == 0 and json.loads(a.stdout)["messages"]["HEARTBEAT"]["from vehicle"] > 0


@pytest.mark.parametrize("name, reason", [("plain.txt/x.mcap", "plain.txt is not a folder"),
                                          ("x.txt", "must name a .mcap file")])
def test_unusable_log_path_is_refused_before_anything_starts(tmp_path, name, reason):
    (tmp_path / "plain.txt").write_text("")
    t0 = time.monotonic()
    r = _planner("run", str(MISSION), "--log", str(tmp_path / name), timeout=60)
    assert r.returncode == 2 and reason in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert time.monotonic() - t0 < 30


def test_recorder_reaches_the_disk_within_a_second(tmp_path):
    path = tmp_path / "live.mcap"
    rec = Recorder(path)
    try:
        rec.publish("/planner/events", {"kind": "plan"})
        time.sleep(1.6)
        live = LogReader(path)  # the writer is still open: no summary yet
        assert [m.data for _, m in live.messages()] == [b'{"kind":"plan"}'] and not live.complete
    finally:
        rec.close()
    done = LogReader(path)
    assert len(list(done.messages())) == 1 and done.complete



def test_an_attached_link_is_written_when_idle_in_order_with_its_times(tmp_path):
    # Behind a lock-stepped vehicle the recording waits for the link to be idle (the vehicle computing its
    # next window): held meanwhile, then written as it came, at the times it came.
    path = tmp_path / "held.mcap"
    rec = Recorder(path)
    conn = connect("udpin:127.0.0.1:0")
    port = conn.port.getsockname()[1]
    vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, dialect="ardupilotmega")
    try:
        rec.attach(conn, "vehicle", "udpin:127.0.0.1:0")
        for seq in range(3):
            vehicle.mav.mission_item_reached_send(seq)
        got = [conn.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=5) for _ in range(3)]
        assert [m.seq for m in got] == [0, 1, 2] and rec.messages == 0  # nothing idle yet: all held
        before = time.time_ns()
        assert conn.recv_match(blocking=True, timeout=0.2) is None  # idle: written
        assert rec.messages == 6
        rec.publish("/planner/events", {"kind": "plan"})  # held, then written by close
    finally:
        rec.close()
        conn.close()
        vehicle.close()
    records = _records(path)
    decoded = [(c.topic, m) for c, m in records if c.topic != "/mavlink/raw"]
    assert [t for t, _ in decoded] == ["/mavlink/MISSION_ITEM_REACHED"] * 3 + ["/planner/events"]
    assert [json.loads(m.data)["seq"] for _, m in decoded[:3]] == [0, 1, 2]
    assert all(m.log_time < before for _, m in decoded[:3]) and decoded[3][1].log_time >= before


def test_tlog_export_and_import_from_the_command_line(recorded_run, tmp_path):
    planner_log, _, _ = recorded_run
    first, back, again = tmp_path / "run.tlog", tmp_path / "back.mcap", tmp_path / "again.tlog"
    assert _planner("replay", str(planner_log), "--tlog", str(first)).returncode == 0
    r = _planner("import-tlog", str(first), str(back))
    assert r.returncode == 0 and r.stdout.startswith("imported "), r.stderr
    assert _planner("replay", str(back), "--tlog", str(again)).returncode == 0
    assert again.read_bytes() == first.read_bytes()
    # MAVProxy's own tool reads our export, message for message.
    dump = subprocess.run([str(Path(sys.executable).parent / "mavlogdump.py"), "--format", "json", str(first)],
                          capture_output=True, text=True, timeout=120)
    assert dump.returncode == 0, dump.stderr
    types = Counter(json.loads(line)["meta"]["type"] for line in dump.stdout.splitlines() if line.startswith("{"))
    recorded = Counter(ch.topic.split("/")[-1] for ch, _ in _records(planner_log)
                       if ch.topic.startswith("/mavlink/") and not is_raw(ch) and ch.metadata["link"] == "vehicle")
    assert types == recorded
    # The imported log analyses like the original (no mission origin: distances from the first fix).
    a = json.loads(_planner("replay", str(planner_log), "--json").stdout)
    b = json.loads(_planner("replay", str(back), "--json").stdout)
    assert b["distance_m"] == pytest.approx(a["distance_m"], rel=1e-3)
    assert b["messages"] == a["messages"] and len(b["uploads"]) == len(a["uploads"])


def test_sigterm_stops_run_like_ctrl_c_with_a_complete_log(tmp_path):
    log = tmp_path / "terminated.mcap"
    with _run_recording(log) as proc:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    reader = LogReader(log)
    events = [json.loads(m.data)["kind"] for ch, m in reader.messages() if ch.topic == "/planner/events"]
    assert reader.complete and events[-1] == "interrupted"


def test_a_log_cut_by_size_is_parts_each_complete(tmp_path):
    # 64 KiB parts: every part opens on its own (schemas, channels, the metadata so far), and together
    # they hold every frame once, in order.
    rec = Recorder(tmp_path / "big.mcap", max_bytes=64 * 1024)
    rec.metadata("session", {"command": "test"})
    mav = mavlink.MAVLink(None, 1, 1)
    sent = 0
    for burst in range(30):
        for _ in range(300):
            rec.frame("vehicle", "in", mavlink.MAVLink_system_time_message(burst, sent).pack(mav))
            mav.seq = (mav.seq + 1) % 256
            sent += 1
        rec.flush()
    rec.close()
    assert len(rec.parts) >= 3 and rec.parts[1] == tmp_path / "big.2.mcap"
    assert sorted(tmp_path.iterdir()) == sorted(rec.parts)
    boots = []
    for part in rec.parts:
        assert part.stat().st_size < 64 * 1024 + 2**20  # one flush's worth past the limit at most
        with open(part, "rb") as f:
            reader = make_reader(f)
            assert [m.name for m in reader.iter_metadata()] == ["session"]
            boots += [json.loads(m.data)["time_boot_ms"] for _, ch, m in reader.iter_messages()
                      if ch.topic == "/mavlink/SYSTEM_TIME"]
    assert boots == list(range(sent))


def test_log_part_size_must_be_sensible(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "paper_setup1.yaml"),
                        "--log-max-mb", "0.5"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 2 and "--log-max-mb: expected a size in MB of at least 1, not '0.5'" in r.stderr



def test_the_grid_is_logged_at_most_once_a_second_of_the_runs_clock(tmp_path):
    # Lock-stepped, the run's clock is the vehicle's: how slowly the machine went must not change what is logged.
    mission = load_mission(MISSIONS / "paper_setup1.yaml")
    simulated = [0.0]
    rec = Recorder(tmp_path / "grid.mcap")
    log = RunLog(rec, mission)
    log.use_clock(lambda: simulated[0])
    known = mission.grid.blocked.copy()
    log.grid(known)  # the first: written
    time.sleep(1.1)  # a slow machine: a wall second passes, no simulated one
    known[0, 0] = True
    log.grid(known)  # due within a simulated second
    log.position(0.0, 0.0, 0.0, 0.5, 0.5, 0.0)
    simulated[0] = 1.0
    log.position(0.0, 0.0, 0.0, 0.5, 0.5, 0.0)  # a simulated second on: the changed grid goes out
    rec.close()
    topics = [ch.topic for ch, _ in LogReader(tmp_path / "grid.mcap").messages() if ch.topic.startswith("/")]
    assert topics == ["/map", "/vehicle/fix", "/vehicle/pose", "/vehicle/fix", "/vehicle/pose", "/map"]


def test_logs_index_names_the_parts_of_a_log_cut_by_size(tmp_path):
    from rover_planner.operations.log_index import index_logs

    logs = tmp_path / "logs"
    logs.mkdir()
    rec = Recorder(logs / "big.mcap", max_bytes=64 * 1024)
    rec.metadata("rover-planner", {"command": "run", "mission_name": "m"})
    mav = mavlink.MAVLink(None, 1, 1)
    for burst in range(20):
        for i in range(300):
            rec.frame("vehicle", "in", mavlink.MAVLink_system_time_message(burst, i).pack(mav))
        rec.flush()
    rec.close()
    (logs / "other.7.mcap").write_bytes((logs / "big.mcap").read_bytes())  # named like a part, but of no log
    rows = {Path(r["path"]).name: r for r in index_logs(logs, tmp_path / "logs.parquet", workers=1)}
    assert len(rec.parts) >= 3 and len(rows) == len(rec.parts) + 1
    for n, part in enumerate(rec.parts, 1):
        row = rows[part.name]
        assert (row["first_part"], row["part"], row["error"], row["command"]) == (str(logs / "big.mcap"), n, "", "run")
    assert (rows["other.7.mcap"]["first_part"], rows["other.7.mcap"]["part"]) == (str(logs / "other.7.mcap"), 1)
