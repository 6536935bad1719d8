"""MAVLink 2 signing and the ground-station allow-list: the stub obeys only who it should, the planner signs."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest
from conftest import MISSIONS
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import WALL_MISSION, simulator_thread

from rover_planner.mavlink.signing import ENV_KEY, passphrase_key, sign_connection
from rover_planner.mavlink.vehicle_commands import ROVER_MODES, use_mavlink2
from rover_planner.mission.schema import parse_mission
from rover_planner.telemetry.log_reader import LogReader

KEY = passphrase_key("rover-planner test key")
OTHER = passphrase_key("a stranger's key")


def _gcs(port: int, key: bytes | None, sysid: int = 255):
    use_mavlink2()
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190,
                                     dialect="ardupilotmega")
    if key is not None:
        sign_connection(gcs, key)
    deadline = time.monotonic() + 10
    while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2) is None:  # unsigned HEARTBEAT passes
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert time.monotonic() < deadline, "no HEARTBEAT from the stub"
    return gcs


def _set_mode(gcs, mode: str) -> None:
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              ROVER_MODES[mode], 0, 0, 0, 0, 0)


def _answers(gcs, timeout: float = 2.5) -> tuple[bool, list[str]]:
    """Whether a COMMAND_ACK came within `timeout`, and the STATUSTEXTs meanwhile."""
    acked, texts = False, []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.1)
        if m is not None and m.get_type() == "COMMAND_ACK":
            acked = True
        elif m is not None:
            texts.append(m.text)
    return acked, texts


def _acked(gcs) -> bool:
    return _answers(gcs)[0]


@pytest.fixture
def signed_stub():
    with simulator_thread(parse_mission(WALL_MISSION, "wall.yaml"), speedup=5.0, signing_key=KEY) as sim:
        yield sim


@pytest.mark.parametrize("key", [None, OTHER], ids=["unsigned", "wrong key"])
def test_commands_without_the_key_are_refused_once_reported(signed_stub, key):
    sim = signed_stub
    gcs = _gcs(sim.link.address[1], key)
    try:
        _set_mode(gcs, "GUIDED")
        acked, texts = _answers(gcs)
        assert not acked and sim.mode != ROVER_MODES["GUIDED"]
        # A forged mission upload changes nothing either.
        gcs.mav.mission_count_send(1, 1, 3, 0)
        texts += _answers(gcs, 1.0)[1]
        assert sim.missions.count == 1  # home only
        assert list(sim.link.refused.values()) == [2]  # both frames, from the one peer
        if key is None:  # (with a wrong key the vehicle's signed notice is refused by this GCS in turn)
            assert len([t for t in texts if t.startswith("unsigned frames from")]) == 1
    finally:
        gcs.close()


def test_signed_commands_work_and_replayed_frames_do_not(signed_stub):
    sim = signed_stub
    gcs = _gcs(sim.link.address[1], KEY)
    sent: list[bytes] = []
    write = gcs.write
    gcs.write = lambda data: (sent.append(bytes(data)), write(data))[1]
    try:
        _set_mode(gcs, "GUIDED")
        assert _acked(gcs) and sim.mode == ROVER_MODES["GUIDED"]
        frame = sent[-1]
        assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED
        _set_mode(gcs, "HOLD")
        assert _acked(gcs) and sim.mode == ROVER_MODES["HOLD"]
        # The GUIDED frame again, bit for bit, from another address: its timestamp is old now.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
            attacker.sendto(frame, sim.link.address)
            time.sleep(0.5)
        assert sim.mode == ROVER_MODES["HOLD"] and sum(sim.link.refused.values()) >= 1
    finally:
        gcs.close()


def test_allow_list_ignores_other_ground_stations():
    with simulator_thread(parse_mission(WALL_MISSION, "wall.yaml"), speedup=5.0,
                          gcs_sysids=frozenset({245})) as sim:
        stranger = _gcs(sim.link.address[1], None, 255)
        friend = None
        try:
            _set_mode(stranger, "GUIDED")
            acked, texts = _answers(stranger)
            assert not acked and sim.mode != ROVER_MODES["GUIDED"]
            assert texts.count("sysid 255 not allowed to command") == 1
            # (Connected only now: an idle socket's buffer fills with telemetry and drops the ACK.)
            friend = _gcs(sim.link.address[1], None, 245)
            _set_mode(friend, "GUIDED")
            assert _acked(friend) and sim.mode == ROVER_MODES["GUIDED"]
            assert sim.ignored[255] >= 1
        finally:
            stranger.close()
            if friend is not None:
                friend.close()


def test_signed_run_end_to_end_and_the_key_is_not_recorded(tmp_path):
    log = tmp_path / "signed.mcap"
    r = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "paper_setup1.yaml"),
                        "--signing-key", KEY.hex(), "--log", str(log)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "goal reached" in r.stdout
    reader = LogReader(log)
    frames = [json.loads(m.data) for ch, m in reader.messages() if ch.topic == "/mavlink/raw"]
    assert frames and "--signing-key <hidden>" in reader.metadata["rover-planner"]["argv"]
    assert KEY.hex() not in log.read_bytes().hex() and KEY.hex().encode() not in log.read_bytes()


def test_key_file_must_be_private_and_keys_well_formed(tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text(KEY.hex() + "\n")
    os.chmod(key_file, 0o644)
    run = [sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "paper_setup1.yaml"), "--no-log"]
    r = subprocess.run([*run, "--signing-key-file", str(key_file)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "chmod 600" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([*run, "--signing-key", "abc"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "64 hex digits" in r.stderr and "abc" not in r.stderr
    r = subprocess.run(run, capture_output=True, text=True, timeout=60, env={**os.environ, ENV_KEY: "zz"})
    assert r.returncode == 2 and ENV_KEY in r.stderr


def _serve(stub_port: int, gcs_port: int, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "rover_planner", "serve", "--mission",
                             str(MISSIONS / "paper_setup1.yaml"), "--vehicle", f"udpout:127.0.0.1:{stub_port}",
                             "--gcs", f"udpin:127.0.0.1:{gcs_port}", "--no-log", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sysid, allowed", [(255, True), (200, False)])
def test_serve_signs_what_it_forwards_and_keeps_to_its_allow_list(sysid, allowed):
    from rover_planner.operations.sitl_process import free_udp_port

    with simulator_thread(parse_mission(WALL_MISSION, "wall.yaml"), speedup=5.0, signing_key=KEY) as sim:
        gcs_port = free_udp_port()
        service = _serve(sim.link.address[1], gcs_port, "--signing-key", KEY.hex(), "--allow-gcs", "255,254")
        gcs = None
        try:
            gcs = _gcs(gcs_port, None, sysid)  # an unsigned GCS: the service signs for it
            gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            acked, texts = _answers(gcs, 4.0)
            assert acked == allowed and sim.armed == allowed
            if not allowed:
                assert "sysid 200 not allowed to command" in texts
            assert sum(sim.link.refused.values()) == 0  # nothing the service forwarded was refused
        finally:
            service.terminate()
            service.communicate(timeout=20)
            if gcs is not None:
                gcs.close()
