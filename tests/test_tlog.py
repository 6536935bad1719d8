"""Tests for tlog export and import (real MCAP and tlog files, real pymavlink frames, mavlogdump in a subprocess)."""

from __future__ import annotations

import json
import random
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import LogFileError
from rover_planner.telemetry.log_reader import LogReader, from_vehicle, is_raw, raw_frame, to_vehicle
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.tlog import export_tlog, import_tlog

T0_NS = 1_700_000_000_123_456_789  # not a whole microsecond: export truncates it
STEP_NS = 20_000_321
MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"


def vehicle_messages() -> list[mavlink.MAVLink_message]:
    return [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                          0, 10, mavlink.MAV_STATE_ACTIVE, 3),
        mavlink.MAVLink_global_position_int_message(1000, 521234567, 47654321, 3500, 0, 10, -20, 0, 9000),
        mavlink.MAVLink_attitude_message(1020, 0.01, -0.02, 1.5, 0.0, 0.0, 0.1),
        mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"Mission: 1 WP", 0, 0),
        mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_MISSION_START, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190),
    ]


def gcs_messages() -> list[mavlink.MAVLink_message]:
    return [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_mission_count_message(1, 1, 3, 0),
    ]


def frames(n: int) -> list[tuple[str, bytes]]:
    """n frames of a session: the vehicle's (sysid 1, 'in') and the ground station's (sysid 255, 'out').

    Includes a MAVLink 1 frame and a signed MAVLink 2 frame, which must cross unchanged too."""
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    signer = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 123456
    out: list[tuple[str, bytes]] = []
    for i in range(n):
        if i % 4 == 3:
            msg = gcs_messages()[(i // 4) % 3]
            out.append(("out", bytes(msg.pack(gcs))))
        elif i == 5:
            out.append(("in", bytes(vehicle_messages()[2].pack(vehicle, force_mavlink1=True))))
        elif i == 6:
            out.append(("in", bytes(vehicle_messages()[1].pack(signer))))
        else:
            out.append(("in", bytes(vehicle_messages()[i % 5].pack(vehicle))))
    return out


def record(path: Path, session: list[tuple[str, bytes]]) -> Path:
    """An MCAP log as `run` records it: the vehicle link, plus a GCS link and a planner event not to be exported."""
    rec = Recorder(path)
    rec.add_link("vehicle", "udpout:127.0.0.1:14550", local="planner", remote="vehicle")
    rec.add_link("gcs0", "udpout:127.0.0.1:14551", local="planner", remote="gcs")
    gcs0 = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for i, (direction, data) in enumerate(session):
        rec.frame("vehicle", direction, data, t_ns=T0_NS + i * STEP_NS)
        if i % 5 == 0:
            rec.frame("gcs0", "in", bytes(gcs_messages()[0].pack(gcs0)), t_ns=T0_NS + i * STEP_NS + 1)
            rec.publish("/planner/events", {"kind": "plan"}, t_ns=T0_NS + i * STEP_NS + 2)
    rec.close()
    assert not rec.failed
    return path


def tlog_bytes(session: list[tuple[str, bytes]]) -> bytes:
    return b"".join(struct.pack(">Q", (T0_NS + i * STEP_NS) // 1000) + data for i, (_d, data) in enumerate(session))


def raw_frames(path: Path) -> list[tuple[str, str, int, bytes]]:
    """(link, direction, log_time, bytes) of every raw frame in an MCAP log, in file order."""
    return [(ch.metadata["link"], ch.metadata["direction"], m.log_time, raw_frame(path, m))
            for ch, m in LogReader(path).messages() if is_raw(ch)]


def test_mcap_export_import_export_gives_the_same_bytes(tmp_path):
    session = frames(40)
    assert session[5][1][0] == mavlink.PROTOCOL_MARKER_V1 and session[6][1][2] & mavlink.MAVLINK_IFLAG_SIGNED
    log = record(tmp_path / "run.mcap", session)
    assert export_tlog(log, tmp_path / "a.tlog") == 40
    # The vehicle link only, both directions, in log order, microsecond stamps.
    assert (tmp_path / "a.tlog").read_bytes() == tlog_bytes(session)
    assert import_tlog(tmp_path / "a.tlog", tmp_path / "b.mcap") == 40
    assert export_tlog(tmp_path / "b.mcap", tmp_path / "b.tlog") == 40
    assert (tmp_path / "b.tlog").read_bytes() == (tmp_path / "a.tlog").read_bytes()
    # The import told the ground station's frames from the vehicle's.
    got = raw_frames(tmp_path / "b.mcap")
    assert got == [("tlog", d, (T0_NS + i * STEP_NS) // 1000 * 1000, data) for i, (d, data) in enumerate(session)]
    reader = LogReader(tmp_path / "b.mcap")
    channels = {ch.id: ch for ch, _m in reader.messages() if is_raw(ch)}
    assert reader.complete
    assert {ch.metadata["direction"]: (from_vehicle(ch), to_vehicle(ch)) for ch in channels.values()} == {
        "in": (True, False), "out": (False, True)}
    assert next(iter(channels.values())).metadata | {"direction": ""} == {
        "link": "tlog", "url": str(tmp_path / "a.tlog"), "local": "gcs", "remote": "vehicle", "direction": ""}
    assert reader.metadata["tlog"] == {"source": str(tmp_path / "a.tlog"), "frames": "40", "skipped_frames": "0",
                                       "lost_bytes": "0", "truncated_bytes": "0"}


def _beat(sysid: int, compid: int, mav_type: int) -> bytes:
    msg = mavlink.MAVLink_heartbeat_message(mav_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    return bytes(msg.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)))


def _text(sysid: int, compid: int) -> bytes:
    msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"hello", 0, 0)
    return bytes(msg.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)))


def test_tlog_import_export_gives_the_same_bytes_and_tells_who_sent_what(tmp_path):
    # Who sent it -> the direction the import must give it.
    sent = [
        (_beat(1, 1, mavlink.MAV_TYPE_GROUND_ROVER), "in"),
        (_beat(254, 190, mavlink.MAV_TYPE_GCS), "out"),  # a second ground station, not on sysid 255
        (_text(254, 190), "out"),
        (_text(255, 0), "out"),  # sysid 255 and never a heartbeat: MAVProxy's own commands
        (_beat(255, 191, mavlink.MAV_TYPE_ONBOARD_CONTROLLER), "in"),  # sysid 255 but says it is not a GCS
        (_text(255, 191), "in"),
        (_text(1, 1), "in"),
        (_text(1, 5), "in"),
    ] * 3
    stamps = [1_690_000_000_000_000 + 250_000 * i + i % 4 for i in range(len(sent))]
    original = b"".join(struct.pack(">Q", t) + f for t, (f, _d) in zip(stamps, sent, strict=True))
    (tmp_path / "x.tlog").write_bytes(original)
    assert import_tlog(tmp_path / "x.tlog", tmp_path / "x.mcap") == len(sent)
    assert export_tlog(tmp_path / "x.mcap", tmp_path / "y.tlog") == len(sent)
    assert (tmp_path / "y.tlog").read_bytes() == original
    assert raw_frames(tmp_path / "x.mcap") == [("tlog", d, t * 1000, f)
                                               for t, (f, d) in zip(stamps, sent, strict=True)]


def test_mavlogdump_reads_the_export(tmp_path):
    session = frames(24)
    export_tlog(record(tmp_path / "run.mcap", session), tmp_path / "run.tlog")
    done = subprocess.run([sys.executable, str(MAVLOGDUMP), "--format", "json", "--show-source",
                           str(tmp_path / "run.tlog")],
                          capture_output=True, text=True, timeout=60, check=True)
    dumped = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    parser = mavlink.MAVLink(None)
    want = [parser.decode(bytearray(data)) for _d, data in session]
    assert [d["meta"]["type"] for d in dumped] == [m.get_type() for m in want]
    assert [d["meta"]["timestamp"] for d in dumped] == pytest.approx(
        [(T0_NS + i * STEP_NS) // 1000 / 1e6 for i in range(len(session))], abs=1e-6)
    assert [(d["meta"]["srcSystem"], d["meta"]["srcComponent"]) for d in dumped] == [
        (m.get_srcSystem(), m.get_srcComponent()) for m in want]
    assert dumped[1]["data"]["lat"] == 521234567
    assert dumped[3]["data"]["type"] == mavlink.MAV_TYPE_GCS


def test_a_tlog_cut_in_its_last_record_imports_the_whole_frames(tmp_path):
    session = frames(10)
    whole = tlog_bytes(session)
    last = 8 + len(session[-1][1])
    for cut in (1, 3, last - 9, last - 8, last - 1):  # in the CRC, the payload, the header, just after the stamp
        (tmp_path / "cut.tlog").write_bytes(whole[:-cut])
        assert import_tlog(tmp_path / "cut.tlog", tmp_path / "cut.mcap") == 9, cut
        reader = LogReader(tmp_path / "cut.mcap")
        list(reader.messages())
        assert reader.metadata["tlog"]["truncated_bytes"] == str(last - cut)
        assert export_tlog(tmp_path / "cut.mcap", tmp_path / "again.tlog") == 9
        assert (tmp_path / "again.tlog").read_bytes() == whole[:-last]


def test_frames_pymavlink_cannot_read_are_skipped_and_counted(tmp_path):
    session = frames(12)
    records = [struct.pack(">Q", (T0_NS + i * STEP_NS) // 1000) + data for i, (_d, data) in enumerate(session)]
    bad_crc = bytearray(records[2])
    bad_crc[-1] ^= 0xFF
    bad_length = bytearray(records[7])
    bad_length[9] += 3  # the frame now claims 3 more bytes: the records after it lose their framing
    broken = [records[0], records[1], bytes(bad_crc), *records[3:7], bytes(bad_length), *records[8:]]
    (tmp_path / "bad.tlog").write_bytes(b"".join(broken))
    kept = 12 - 2 - 1  # the bad CRC, the bad length, and the record whose start the bad length swallowed
    assert import_tlog(tmp_path / "bad.tlog", tmp_path / "bad.mcap") == kept
    reader = LogReader(tmp_path / "bad.mcap")
    list(reader.messages())
    meta = reader.metadata["tlog"]
    assert (meta["frames"], meta["skipped_frames"]) == (str(kept), "2")
    assert int(meta["lost_bytes"]) == len(records[8]) - 3
    export_tlog(tmp_path / "bad.mcap", tmp_path / "good.tlog")
    assert (tmp_path / "good.tlog").read_bytes() == b"".join([*records[:2], *records[3:7], *records[9:]])


@pytest.mark.parametrize("content", [
    random.Random(7).randbytes(5000),
    b"QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t52.1\t4.7\t3.5\t1\n",
    b"\x00" * 8 + b"\xfd" + random.Random(8).randbytes(300),  # a first record that looks right, then garbage
], ids=["random", "text", "no-frame"])
def test_a_file_that_is_not_a_tlog_is_a_one_line_error(tmp_path, content):
    (tmp_path / "x.tlog").write_bytes(content)
    with pytest.raises(LogFileError) as e:
        import_tlog(tmp_path / "x.tlog", tmp_path / "x.mcap")
    reason = "no MAVLink frame pymavlink can read" if content[8] == 0xFD else "no MAVLink frame after the first"
    assert str(e.value).startswith(f"{tmp_path / 'x.tlog'}: not a tlog ({reason}")
    assert "\n" not in str(e.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.tlog"]  # no MCAP, whole or half


def test_an_mcap_given_as_the_tlog_or_a_tlog_as_the_log_is_refused(tmp_path):
    log = record(tmp_path / "run.mcap", frames(8))
    with pytest.raises(LogFileError, match="not a tlog"):
        import_tlog(log, tmp_path / "x.mcap")
    export_tlog(log, tmp_path / "run.tlog")
    with pytest.raises(LogFileError, match="not an MCAP file"):
        export_tlog(tmp_path / "run.tlog", tmp_path / "x.tlog")
    with pytest.raises(LogFileError, match="is the MCAP log being exported"):
        export_tlog(log, log)
    with pytest.raises(LogFileError, match="No such file"):
        import_tlog(tmp_path / "missing.tlog", tmp_path / "x.mcap")


def test_an_empty_tlog_imports_nothing(tmp_path):
    (tmp_path / "empty.tlog").write_bytes(b"")
    assert import_tlog(tmp_path / "empty.tlog", tmp_path / "empty.mcap") == 0
    assert export_tlog(tmp_path / "empty.mcap", tmp_path / "again.tlog") == 0
    assert (tmp_path / "again.tlog").read_bytes() == b""


def test_an_unwritable_tlog_path_is_a_one_line_error_and_leaves_nothing(tmp_path):
    log = record(tmp_path / "run.mcap", frames(8))
    (tmp_path / "a-directory").mkdir()
    for target in (tmp_path / "no-such-dir" / "x.tlog", tmp_path / "a-directory"):
        before = sorted(tmp_path.rglob("*"))
        with pytest.raises(LogFileError) as e:
            export_tlog(log, target)
        assert str(e.value).startswith(f"{target}: ")
        assert "\n" not in str(e.value)
        assert sorted(tmp_path.rglob("*")) == before
    (tmp_path / "x.tlog").write_bytes(tlog_bytes(frames(4)))
    for target in (tmp_path / "no-such-dir" / "x.mcap", tmp_path / "a-directory"):
        with pytest.raises(LogFileError) as e:
            import_tlog(tmp_path / "x.tlog", target)
        assert str(e.value).startswith(f"{target}: ")
    assert not (tmp_path / "no-such-dir").exists()
    assert not list((tmp_path / "a-directory").iterdir())
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]
