"""Log analysis on logs written by the recorder from known frames: each metric against what was put in."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.telemetry.log_analysis import analyse, clearances
from rover_planner.telemetry.log_reader import LogReader
from rover_planner.telemetry.recorder import Recorder

ORIGIN = (-35.363262, 149.165237)


@given(st.integers(2, 24), st.integers(2, 24), st.floats(0.0, 0.4), st.sampled_from([0.25, 0.5, 1.0]),
       st.integers(0, 2**31), st.integers(1, 30))
def test_clearances_equal_brute_force(h, w, density, res, seed, n):
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    points = rng.random((n, 2)) * [w * res, h * res]
    got = clearances(blocked, res, points)
    ys, xs = np.nonzero(blocked)
    if len(ys) == 0:
        assert np.isinf(got).all() and len(got) == n
        return
    for (e, north), d in zip(points, got, strict=True):
        dx = np.maximum(np.maximum(xs * res - e, e - (xs + 1) * res), 0.0)
        dy = np.maximum(np.maximum(ys * res - north, north - (ys + 1) * res), 0.0)
        assert abs(d - float(np.sqrt(dx * dx + dy * dy).min())) < 1e-9


class _Vehicle:
    """Frames of a vehicle (sysid 1) and a ground station (255), recorded as the planner sees them."""

    def __init__(self, path, origin_meta: bool = True) -> None:
        self.rec = Recorder(path)
        self.rec.add_link("vehicle", "udpout:127.0.0.1:1", local="planner", remote="vehicle")
        if origin_meta:
            self.rec.metadata("rover-planner", {"origin": f"{ORIGIN[0]},{ORIGIN[1]},0.0", "mission": "m.yaml"})
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.t = 1_700_000_000_000_000_000

    def send(self, msg, skip: bool = False) -> None:
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.t += 10_000_000
        if not skip:  # a lost frame: the sequence number moves on, nothing is recorded
            self.rec.frame("vehicle", "in", frame, t_ns=self.t)
        if self.mav.seq % 64 == 0:
            self.rec.flush()  # several chunks, each with its message indexes

    def command(self, msg) -> None:
        frame = msg.pack(self.gcs)
        self.gcs.seq = (self.gcs.seq + 1) % 256
        self.t += 10_000_000
        self.rec.frame("vehicle", "out", frame, t_ns=self.t)


def _drive(v: _Vehicle, lost_every: int = 0) -> None:
    """20 s: 10 s north at 1 m/s, a pivot of 90 deg in 3 s, 2 s still, 5 s east at 1 m/s; 10 Hz."""
    north = east = 0.0
    yaw = 0.0
    n = 0
    for i in range(200):
        t_ms = i * 100
        if t_ms < 10_000:
            vx, vy, rate = 1.0, 0.0, 0.0
        elif t_ms < 13_000:
            vx, vy, rate = 0.0, 0.0, math.radians(30.0)
        elif t_ms < 15_000:
            vx, vy, rate = 0.0, 0.0, 0.0
        else:
            vx, vy, rate = 0.0, 1.0, 0.0
        lat = ORIGIN[0] + north / 111_320.0
        lon = ORIGIN[1] + east / (111_320.0 * math.cos(math.radians(ORIGIN[0])))
        for msg in (mavlink.MAVLink_global_position_int_message(t_ms, round(lat * 1e7), round(lon * 1e7), 0, 0,
                                                                round(vx * 100), round(vy * 100), 0, 0),
                    mavlink.MAVLink_attitude_message(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, rate)):
            n += 1
            v.send(msg, skip=bool(lost_every) and n % lost_every == 0)
        north += vx * 0.1
        east += vy * 0.1
        yaw += rate * 0.1


def _at(v: _Vehicle, t_ms: int, east: float, north: float, vn: float = 0.0, ve: float = 0.0) -> None:
    """A GLOBAL_POSITION_INT at `east`, `north` metres from ORIGIN (lat = lon = 0 exactly for None)."""
    lat = ORIGIN[0] + north / 111_320.0
    lon = ORIGIN[1] + east / (111_320.0 * math.cos(math.radians(ORIGIN[0])))
    v.send(mavlink.MAVLink_global_position_int_message(t_ms, round(lat * 1e7), round(lon * 1e7), 0, 0,
                                                       round(vn * 100), round(ve * 100), 0, 0))


def _booting(v: _Vehicle, t_ms: int) -> None:
    """What ArduPilot sends before its GPS has a fix: a position at lat = lon = 0."""
    v.send(mavlink.MAVLink_global_position_int_message(t_ms, 0, 0, 0, 0, 0, 0, 0, 0))


def _gps(v: _Vehicle, fix_type: int) -> None:
    v.send(mavlink.MAVLink_gps_raw_int_message(0, fix_type, 0, 0, 0, 100, 100, 0, 0, 12))


def test_positions_before_the_first_fix_are_left_out(tmp_path):
    from rover_planner.telemetry.log_report import summary_json, summary_text

    v = _Vehicle(tmp_path / "boot.mcap")
    _gps(v, 0)
    for i in range(3):
        _booting(v, i * 100)
    _gps(v, 2)  # a 2D fix: a position, but not yet one to trust
    _at(v, 300, 5.0, 5.0)
    _at(v, 400, 5.0, 5.0)
    _gps(v, 3)
    for i in range(10):  # 0.9 m north at 1 m/s
        _at(v, 500 + i * 100, 0.0, i * 0.1, vn=1.0)
    _booting(v, 1500)  # a dropout after the fix is no jump to the equator either
    v.rec.close()
    a = analyse(tmp_path / "boot.mcap")
    assert a.samples_without_fix == 6 and a.track is not None and len(a.track.t) == 10
    assert a.track.t[0] == 0.5 and abs(a.distance_m - 0.9) < 0.01 and abs(a.sim_s - 0.9) < 1e-9
    assert np.abs(a.track.east).max() < 1e-2 and np.abs(a.track.north).max() < 0.91  # the --png's track
    assert summary_json(a)["track_samples"] == 10 and summary_json(a)["samples_without_fix"] == 6
    (row,) = [line for line in summary_text(a).splitlines() if line.startswith("track ")]
    assert row.split(None, 1)[1] == "10 samples (6 without a valid fix ignored)"


def test_without_gps_raw_int_only_lat_lon_zero_is_left_out(tmp_path):
    v = _Vehicle(tmp_path / "tlog.mcap", origin_meta=False)  # an imported tlog: metres from the first fix
    for i in range(3):
        _booting(v, i * 100)
    for i in range(5):
        _at(v, 300 + i * 100, 2.0 + i * 0.1, 0.0, ve=1.0)
    v.rec.close()
    a = analyse(tmp_path / "tlog.mcap")
    assert a.samples_without_fix == 3 and a.track is not None and len(a.track.t) == 5
    assert abs(a.track.east[0]) < 1e-9 and abs(a.track.east[-1] - 0.4) < 0.01


def test_a_log_that_never_had_a_fix_has_no_track(tmp_path):
    v = _Vehicle(tmp_path / "nofix.mcap")
    _gps(v, 1)
    _at(v, 0, 1.0, 1.0)
    v.rec.close()
    a = analyse(tmp_path / "nofix.mcap")
    assert a.track is None and a.samples_without_fix == 1 and a.distance_m == 0.0


# 10 x 5 m at 0.5 m per cell; one 1 m square block, east 5-6 m, north 2-3 m; a rover of radius 0.4 m.
_MISSION = f"""name: block
origin: {{lat: {ORIGIN[0]}, lon: {ORIGIN[1]}, alt: 0.0}}
map: {{size: [20, 10], resolution: 0.5, obstacles: [{{rect: [[10, 4], [11, 5]]}}]}}
start: [0, 0]
goal: [19, 0]
vehicle: {{radius_m: 0.4}}
"""


def _pass_the_block(v: _Vehicle) -> None:
    """3 samples while booting, then east through the block at north 2.5 (0.4 m to either side of it is
    too close: 18 samples, 10 of them inside), south, and back west 0.25 m south of it (12 samples within
    0.4 m, none inside); 1 m/s, 10 Hz, off the 0.1 m grid so no sample sits on a boundary."""
    for i in range(3):
        _booting(v, i * 100)
    t = 300
    legs = [[(0.55 + 0.1 * i, 2.5) for i in range(90)], [(9.55, 2.45 - 0.1 * i) for i in range(7)],
            [(9.55 - 0.1 * i, 1.75) for i in range(90)]]  # never within 0.4 m of the map's edge
    for e, n in (q for leg in legs for q in leg):
        _at(v, t, e, n, ve=1.0)
        t += 100


def test_clearance_spells_with_the_missions_radius(tmp_path):
    from rover_planner.mission.schema import load_mission
    from rover_planner.telemetry.log_report import comparison_table, summary_json, summary_text
    from rover_planner.telemetry.run_log import RunLog

    (tmp_path / "block.yaml").write_text(_MISSION)
    mission = load_mission(tmp_path / "block.yaml")
    v = _Vehicle(tmp_path / "block.mcap", origin_meta=False)
    log = RunLog(v.rec, mission)
    log.session("run", ["rover-planner", "run", str(tmp_path / "block.yaml")])  # metadata and the YAML attached
    log.grid(mission.grid.blocked, now=True)
    _pass_the_block(v)
    log.event("clearance", "warning", "0.20 m from a blocked cell", clearance_m=0.2, inside=False)
    v.rec.close()
    a = analyse(tmp_path / "block.mcap")
    assert a.samples_without_fix == 3 and a.track is not None and len(a.track.t) == 187
    assert (a.min_clearance_m, a.clearance_radius_m, a.clearance_violations, a.collision_spells) == (0.0, 0.4, 2, 1)
    assert a.clearance_events == 1
    j = summary_json(a)
    assert (j["clearance_radius_m"], j["clearance_violations"], j["collision_spells"], j["clearance_events"]) == (
        0.4, 2, 1, 1)
    rows = dict(line.split("  ", 1) for line in summary_text(a).splitlines() if line.startswith("clearance "))
    assert {k.strip(): v.strip() for k, v in rows.items()} == {
        "clearance spells": "2 within 0.4 m (vehicle.radius_m), 1 with the centre inside a blocked cell",
        "clearance events (live)": "1"}
    header, row = comparison_table([a]).splitlines()
    cols = dict(zip([h.strip() for h in header.split("  ") if h.strip()], row.split(), strict=True))
    assert (cols["viol"], cols["in cell"], cols["clear m"]) == ("2", "1", "0.00")


def test_without_the_radius_only_collision_spells_are_counted(tmp_path):
    from rover_planner.telemetry.foxglove_messages import occupancy_grid
    from rover_planner.telemetry.log_report import summary_json

    v = _Vehicle(tmp_path / "noradius.mcap")  # a mission named in the metadata, its file not attached
    blocked = np.zeros((10, 20), bool)
    blocked[4:6, 10:12] = True
    v.rec.publish("/map", occupancy_grid(0, blocked, 0.5))
    _pass_the_block(v)
    v.rec.close()
    j = summary_json(analyse(tmp_path / "noradius.mcap"))
    assert (j["min_clearance_m"], j["clearance_radius_m"], j["clearance_violations"], j["collision_spells"]) == (
        0.0, None, None, 1)
    assert j["samples_without_fix"] == 3 and j["clearance_events"] == 0


def test_the_maps_edge_is_as_near_as_a_blocked_cell(tmp_path):
    # Planning keeps the rover off the map's edge (beyond it is unknown; the simulator counts leaving the map a
    # collision): a track along it, 0.2 m in, is a clearance violation like one beside a wall.
    from rover_planner.mission.schema import load_mission
    from rover_planner.telemetry.run_log import RunLog

    (tmp_path / "block.yaml").write_text(_MISSION)
    mission = load_mission(tmp_path / "block.yaml")
    v = _Vehicle(tmp_path / "edge.mcap", origin_meta=False)
    log = RunLog(v.rec, mission)
    log.session("run", ["rover-planner", "run", str(tmp_path / "block.yaml")])
    log.grid(mission.grid.blocked, now=True)
    for i in range(3):
        _booting(v, i * 100)
    for i in range(30):  # north along the west edge, 0.2 m in, far from the block
        _at(v, 300 + 100 * i, 0.2, 0.55 + 0.1 * i, vn=1.0)
    v.rec.close()
    a = analyse(tmp_path / "edge.mcap")
    assert abs(a.min_clearance_m - 0.2) < 0.01  # (the track's lat/lon are written by a flat-Earth rule)
    assert (a.clearance_violations, a.collision_spells) == (1, 0)


def test_motion_turns_and_distance(tmp_path):
    v = _Vehicle(tmp_path / "drive.mcap")
    _drive(v)
    v.rec.close()
    a = analyse(tmp_path / "drive.mcap")
    assert a.complete and a.sim_s == 19.9
    assert a.distance_m == np.float64(a.distance_m) and abs(a.distance_m - 14.9) < 0.05
    assert abs(a.moving_s - 14.9) < 0.15 and abs(a.pivoting_s - 3.0) < 0.15 and abs(a.stopped_s - 2.0) < 0.15
    assert a.turns == 1
    assert a.messages["GLOBAL_POSITION_INT"]["from vehicle"] == 200
    assert a.links[0].received == 400 and a.links[0].lost == 0


def test_packet_loss_from_sequence_gaps(tmp_path):
    v = _Vehicle(tmp_path / "lossy.mcap")
    _drive(v, lost_every=7)
    v.rec.close()
    a = analyse(tmp_path / "lossy.mcap")
    (q,) = a.links
    assert q.received + q.lost == 400 and q.lost == 400 // 7
    assert abs(q.loss - (400 // 7) / 400) < 1e-12


def test_uploads_with_retries_collisions_and_waypoints(tmp_path):
    v = _Vehicle(tmp_path / "mission.mcap")
    ok, nak = mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_NO_SPACE
    # First upload: MISSION_COUNT sent twice (its request was lost), item 1 sent twice.
    v.command(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    v.command(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    for seq in (0, 1, 1, 2):
        v.send(mavlink.MAVLink_mission_request_int_message(255, 190, seq, 0))
        v.command(mavlink.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0))
    v.send(mavlink.MAVLink_mission_ack_message(255, 190, ok, 0))
    v.send(mavlink.MAVLink_mission_ack_message(255, 190, ok, 0))  # a re-sent final ACK: not an upload
    # Second upload refused.
    v.command(mavlink.MAVLink_mission_count_message(1, 1, 5000, 0))
    v.send(mavlink.MAVLink_mission_ack_message(255, 190, nak, 0))
    # A download (verify) is not an upload.
    v.command(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    v.send(mavlink.MAVLink_mission_count_message(255, 190, 3, 0))
    for seq in (1, 1, 2):  # the same item reached twice in a row counts once
        v.send(mavlink.MAVLink_mission_item_reached_message(seq))
    v.send(mavlink.MAVLink_statustext_message(4, b"collision at 3.2, 4.1", 0, 0))
    v.send(mavlink.MAVLink_statustext_message(6, b"Reached waypoint #2", 0, 0))
    v.command(mavlink.MAVLink_mission_count_message(1, 1, 7, 0))  # never answered before the log ends
    v.rec.close()
    a = analyse(tmp_path / "mission.mcap")
    assert [(u.items, u.resent, u.accepted, u.answered) for u in a.uploads] == [
        (3, 2, True, True), (5000, 0, False, True), (7, 0, False, False)]
    assert a.waypoints_reached == 2 and a.collisions == 1
    assert a.messages["MISSION_COUNT"] == {"to vehicle": 4, "from vehicle": 1}


def test_planner_events_and_map(tmp_path):
    rec = Recorder(tmp_path / "events.mcap")
    for kind, ms in (("plan", 12.5), ("replan", 2.5), ("upload", None), ("replan", 4.0)):
        rec.publish("/planner/events", {"kind": kind, **({"planning_ms": ms} if ms else {})})
    from rover_planner.telemetry.foxglove_messages import occupancy_grid

    blocked = np.zeros((4, 6), bool)
    blocked[2, 5] = True
    rec.publish("/map", occupancy_grid(0, np.zeros((4, 6), bool), 0.5))
    rec.publish("/map", occupancy_grid(1, blocked, 0.5))
    rec.close()
    a = analyse(tmp_path / "events.mcap")
    assert (a.plans, a.replans, a.planning_ms) == (1, 2, [12.5, 2.5, 4.0])
    assert a.grid is not None and a.grid[1] == 0.5 and (a.grid[0] == blocked).all()


def test_reader_equals_mcaps_own_reader_whole_and_cut(tmp_path):
    # Our fast chunk reading (by message index, or by scanning when they are missing) returns what
    # mcap's reader does, in the same order.
    v = _Vehicle(tmp_path / "ref.mcap")
    _drive(v)
    v.rec.close()
    data = (tmp_path / "ref.mcap").read_bytes()
    with open(tmp_path / "ref.mcap", "rb") as f:
        ref = [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in make_reader(f).iter_messages(
            log_time_order=False)]
    got = [(c.topic, r.log_time, r.sequence, r.data) for c, r in LogReader(tmp_path / "ref.mcap").messages()]
    assert got == ref and len(ref) == 800  # 400 frames, raw and decoded
    with open(tmp_path / "ref.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 5
    # Inside the footer; in the middle of a chunk; just after a chunk, among its message indexes.
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    cuts = [len(data) - 12, len(data) // 2, ends[2] + 5, ends[-1] + 5, 200]
    lengths = []
    for cut in cuts:
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        log = LogReader(tmp_path / "cut.mcap")
        part = [(c.topic, r.log_time, r.sequence, r.data) for c, r in log.messages()]
        assert not log.complete and log.error and part == ref[:len(part)]
        lengths.append(len(part))
    assert lengths[0] == lengths[3] == len(ref) and 0 < lengths[2] < lengths[1] < len(ref) and lengths[4] == 0


def test_reader_equals_mcap_on_files_other_writers_make(tmp_path):
    # Small chunks, channels first registered in a chunk without their messages, and no chunks at all.
    from mcap.writer import Writer

    for trial in range(12):
        rng = np.random.default_rng(trial)
        path = tmp_path / f"w{trial}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=int(rng.choice([200, 1000, 5000])), use_chunking=trial % 4 != 3)
            w.start()
            sid = w.register_schema("s", "jsonschema", b"{}")
            channels = [w.register_channel("/a", "json", sid)]
            for i in range(400):
                if rng.random() < 0.03:
                    channels.append(w.register_channel(f"/c{len(channels)}", "json", sid))
                w.add_message(int(rng.choice(channels)), i, b'{"i":%d}' % i, i, i % 256)
            w.finish()
        with open(path, "rb") as f:
            ref = [(c.id, m.log_time, m.sequence, m.data) for _, c, m in make_reader(f).iter_messages(
                log_time_order=False)]
        log = LogReader(path)
        assert [(c.id, r.log_time, r.sequence, r.data) for c, r in log.messages()] == ref and log.complete


def test_a_damaged_chunk_ends_the_reading_with_an_error_not_a_crash(tmp_path):
    v = _Vehicle(tmp_path / "ok.mcap")
    _drive(v)
    v.rec.close()
    data = bytearray((tmp_path / "ok.mcap").read_bytes())
    with open(tmp_path / "ok.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    data[chunks[3].chunk_start_offset + 80] ^= 0xFF  # inside the 4th chunk's compressed data
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    a = analyse(tmp_path / "bad.mcap")
    assert not a.complete and a.problem.startswith("the log ends early")
    assert 0 < a.messages["GLOBAL_POSITION_INT"]["from vehicle"] < 200


def test_reordered_and_duplicated_frames_are_not_loss():
    from rover_planner.telemetry.log_analysis import _Sequence

    q = _Sequence()
    q.add([1, 3, 2, 4, 4, 5, 7, 8] + [x % 256 for x in range(9, 600)])
    assert (q.received, q.lost, q.duplicates) == (598, 1, 1)  # 6 never came; 2 came late; 4 twice


def test_unknown_messages_and_nan_get_valid_json(tmp_path):
    import json
    import struct

    rec = Recorder(tmp_path / "odd.mcap")
    rec.add_link("vehicle", "udpout:127.0.0.1:1", local="planner", remote="vehicle")
    payload = b"\x01\x02\x03"
    frame = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 5, 1, 1, 60000 & 0xFFFF, 60000 >> 16) + payload
    rec.frame("vehicle", "in", frame + b"\x00\x00")
    rec.publish("/planner/events", {"kind": "plan", "planning_ms": float("nan")})
    rec.close()
    got = {ch.topic: json.loads(r.data) for ch, r in LogReader(tmp_path / "odd.mcap").messages()}
    assert got["/mavlink/UNKNOWN_60000"]["msgid"] == 60000
    assert got["/planner/events"] == {"kind": "plan", "planning_ms": None}
