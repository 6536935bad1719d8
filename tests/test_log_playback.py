"""Tests for log playback: a recorded log re-sent over real UDP and TCP sockets on 127.0.0.1 to real listeners."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import InputError, LogFileError, VehicleError
from rover_planner.telemetry.log_playback import play
from rover_planner.telemetry.recorder import Recorder

T0_NS = 1_700_000_000_000_000_000
SPAN_S = 1.0
RECV_TIMEOUT_S = 5.0


def session(n: int = 50) -> tuple[list[tuple[int, str, bytes]], list[bytes]]:
    """(t_ns, direction, frame) over SPAN_S seconds, the ground station's 'out', and the vehicle's frames."""
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    out: list[tuple[int, str, bytes]] = []
    for i in range(n):
        t = T0_NS + int(i * SPAN_S * 1e9 / (n - 1))
        if i % 5 == 2:
            msg = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
            out.append((t, "out", bytes(msg.pack(gcs))))
        elif i % 5 == 0:
            msg = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GROUND_ROVER,
                                                    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 10, 4, 3)
            out.append((t, "in", bytes(msg.pack(vehicle))))
        else:
            msg = mavlink.MAVLink_global_position_int_message(i, 521234567 + i, 47654321, 3500, 0, i, -i, 0, 9000)
            out.append((t, "in", bytes(msg.pack(vehicle, force_mavlink1=i == 7))))
    return out, [f for _t, d, f in out if d == "in"]


def record(path: Path, frames: list[tuple[int, str, bytes]]) -> Path:
    """A log as `run` records it, plus a GCS link whose frames ('in', from the GCS) are not the vehicle's."""
    rec = Recorder(path)
    rec.add_link("vehicle", "udpout:127.0.0.1:14550", local="planner", remote="vehicle")
    rec.add_link("gcs0", "udpout:127.0.0.1:14551", local="planner", remote="gcs")
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for t, direction, frame in frames:
        rec.frame("vehicle", direction, frame, t_ns=t)
        rec.frame("gcs0", "in", bytes(mavlink.MAVLink_statustext_message(6, b"gcs", 0, 0).pack(gcs)), t_ns=t + 1)
    rec.close()
    return path


def listener() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # every datagram waits here until play returns
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(RECV_TIMEOUT_S)
    return sock


def received(sock: socket.socket, count: int) -> list[bytes]:
    """Up to `count` datagrams, and any extra ones that arrive within a moment after them."""
    got = [sock.recv(2048) for _ in range(count)]
    sock.settimeout(0.2)
    try:
        while True:
            got.append(sock.recv(2048))
    except TimeoutError:
        return got


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_playback_sends_the_vehicle_frames_bit_for_bit_at_the_recorded_pace(tmp_path):
    frames, vehicle = session()
    log = record(tmp_path / "run.mcap", frames)
    progress: list[tuple[int, float]] = []
    with listener() as sock:
        start = time.monotonic()
        sent = play(log, f"udpout:127.0.0.1:{sock.getsockname()[1]}", rate=1.0,
                    on_progress=lambda n, s: progress.append((n, s)))
        took = time.monotonic() - start
        got = received(sock, len(vehicle))
    assert sent == len(vehicle)
    assert got == vehicle  # one datagram per frame, in order, and none of the GCS's frames
    assert not {f for _t, d, f in frames if d == "out"} & set(got)
    assert SPAN_S * 0.8 <= took < SPAN_S + 3
    assert progress[-1] == (len(vehicle), pytest.approx(SPAN_S, abs=1e-6))
    assert [n for n, _s in progress] == list(range(1, len(vehicle) + 1))


def test_rate_none_is_as_fast_as_possible_and_a_pymavlink_listener_decodes_it(tmp_path):
    frames, vehicle = session()
    log = record(tmp_path / "run.mcap", frames)
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="ardupilotmega")
    try:
        start = time.monotonic()
        assert play(log, f"udpout:127.0.0.1:{port}", rate=None) == len(vehicle)
        took = time.monotonic() - start
        msgs = []
        deadline = time.monotonic() + RECV_TIMEOUT_S
        while len(msgs) < len(vehicle) and time.monotonic() < deadline:
            msg = gcs.recv_match(blocking=True, timeout=deadline - time.monotonic())
            if msg is not None:
                msgs.append(msg)
    finally:
        gcs.close()
    assert took < SPAN_S * 0.5
    assert [bytes(m.get_msgbuf()) for m in msgs] == vehicle
    assert {m.get_type() for m in msgs} == {"HEARTBEAT", "GLOBAL_POSITION_INT"}
    assert {m.get_srcSystem() for m in msgs} == {1}


def test_a_faster_rate_takes_proportionally_less(tmp_path):
    frames, vehicle = session()
    log = record(tmp_path / "run.mcap", frames)
    with listener() as sock:
        start = time.monotonic()
        play(log, f"udpout:127.0.0.1:{sock.getsockname()[1]}", rate=4.0)
        took = time.monotonic() - start
        assert received(sock, len(vehicle)) == vehicle
    assert SPAN_S / 4 * 0.8 <= took < SPAN_S * 0.75


def test_playback_over_tcp_is_the_same_byte_stream(tmp_path):
    frames, vehicle = session()
    log = record(tmp_path / "run.mcap", frames)
    with socket.create_server(("127.0.0.1", 0)) as server:
        server.settimeout(RECV_TIMEOUT_S)
        assert play(log, f"tcp:127.0.0.1:{server.getsockname()[1]}", rate=None) == len(vehicle)
        conn, _addr = server.accept()  # pymavlink connected before sending; the kernel kept the bytes
        with conn:
            conn.settimeout(RECV_TIMEOUT_S)
            stream = b""
            while chunk := conn.recv(65536):
                stream += chunk
    assert stream == b"".join(vehicle)


def test_a_log_without_vehicle_frames_sends_nothing(tmp_path):
    rec = Recorder(tmp_path / "gcs-only.mcap")
    rec.add_link("gcs0", "udpout:127.0.0.1:14551", local="planner", remote="gcs")
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rec.frame("gcs0", "in", bytes(mavlink.MAVLink_statustext_message(6, b"gcs", 0, 0).pack(gcs)))
    rec.close()
    with listener() as sock:
        assert play(tmp_path / "gcs-only.mcap", f"udpout:127.0.0.1:{sock.getsockname()[1]}") == 0
        sock.settimeout(0.2)
        with pytest.raises(TimeoutError):
            sock.recv(2048)


@pytest.mark.parametrize("url", ["udpout:127.0.0.1", "udpout:127.0.0.1:port", "tcp:127.0.0.1:{closed}",
                                 "{log}", "/no/such/serial/port"])
def test_a_bad_url_is_a_one_line_link_error(tmp_path, url):
    log = record(tmp_path / "run.mcap", session(10)[0])
    with socket.create_server(("127.0.0.1", 0)) as s:
        closed = s.getsockname()[1]
    url = url.format(closed=closed, log=log)
    start = time.monotonic()
    with pytest.raises(VehicleError) as e:
        play(log, url, rate=None)
    assert str(e.value).startswith(f"{url}: ")
    assert "\n" not in str(e.value)
    assert time.monotonic() - start < 3


def test_a_bad_log_or_rate_is_a_one_line_error(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(LogFileError, match="not an MCAP file"):
        play(tmp_path / "x.mcap", "udpout:127.0.0.1:9", rate=None)
    with pytest.raises(LogFileError, match="No such file"):
        play(tmp_path / "missing.mcap", "udpout:127.0.0.1:9")
    for rate in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="rate"):
            play(tmp_path / "x.mcap", "udpout:127.0.0.1:9", rate=rate)
