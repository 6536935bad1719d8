"""Fuzzing the loaders and readers: random YAML, images, Moving AI headers, logs, tlogs and signed-link bytes.

Whatever the bytes, each either loads or raises its one-line InputError (never another
exception, never a hang). Bounded for CI by the hypothesis profile in conftest.py;
`HYPOTHESIS_PROFILE=thorough pytest tests/test_fuzz_inputs.py` runs 20x longer.
"""

from __future__ import annotations

import struct
import tempfile
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import InputError
from rover_planner.mission.map_files import load_movingai, load_ros_map
from rover_planner.mission.schema import parse_mission
from rover_planner.telemetry.log_analysis import analyse
from rover_planner.telemetry.tlog import import_tlog
from sitl_stub.link import Link

FEW = settings(max_examples=max(25, settings.default.max_examples // 6),
               suppress_health_check=[HealthCheck.too_slow])
MISSION_KEYS = ["name", "origin", "map", "world", "start", "start_heading", "goal", "goals", "planner", "vehicle",
                "size", "resolution", "obstacles", "ascii", "lat", "lon", "alt", "algorithm", "radius_m"]
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=12))
yaml_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
    st.sampled_from(MISSION_KEYS) | st.text(max_size=6), inner, max_size=5), max_leaves=20)


def _one_line(e: InputError) -> None:
    assert "\n" not in str(e) and str(e)


@FEW
@given(st.dictionaries(st.sampled_from(MISSION_KEYS), yaml_values, max_size=8))
def test_random_mission_yaml_loads_or_says_why(doc):
    try:
        parse_mission(yaml.safe_dump(doc), "fuzz.yaml")
    except InputError as e:
        _one_line(e)


@FEW
@given(st.text(max_size=300))
def test_random_text_as_a_mission(text):
    try:
        parse_mission(text, "fuzz.yaml")
    except InputError as e:
        _one_line(e)


@FEW
@given(st.integers(-3, 40), st.integers(-3, 40), st.text(alphabet=".@TW\n ", max_size=200))
def test_movingai_headers_with_wrong_sizes(height, width, body):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "m.map"
        path.write_text(f"type octile\nheight {height}\nwidth {width}\nmap\n{body}")
        try:
            grid = load_movingai(path)
            assert grid.shape == (height, width)
        except InputError as e:
            _one_line(e)


@FEW
@given(st.binary(max_size=400), st.sampled_from(["P5", "P2", "P6", ""]))
def test_random_images_behind_a_ros_map_yaml(data, magic):
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "m.pgm").write_bytes((magic + "\n").encode() + data if magic else data)
        (Path(d) / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 0\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
        try:
            load_ros_map(Path(d) / "m.yaml")
        except InputError as e:
            _one_line(e)


@FEW
@given(st.binary(max_size=2000))
def test_random_bytes_as_a_log_or_a_tlog(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.mcap"
        magic = data[:1] == b"\x00"  # half the time past the magic bytes, into the records
        path.write_bytes(b"\x89MCAP0\r\n" + data if magic else data)
        try:
            a = analyse(path)
            assert magic and not a.complete and a.problem  # random records never make a whole log
        except InputError as e:
            _one_line(e)
        tlog = Path(d) / "x.tlog"
        tlog.write_bytes(data)
        try:
            import_tlog(tlog, Path(d) / "y.mcap")
        except InputError as e:
            _one_line(e)


GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


@FEW
@given(st.lists(st.binary(max_size=300) | st.integers(0, 2**32 - 1).map(
    lambda t: bytes(GCS.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(GCS))[:10 + t % 40]),
    max_size=30))
def test_random_and_truncated_frames_at_a_signed_stub(frames):
    link = Link("udpin:127.0.0.1:0", signing_key=b"k" * 32)
    try:
        for data in frames:
            assert link._parse(data, ("127.0.0.1", 9)) == []  # nothing unsigned but HEARTBEAT gets through
    finally:
        link.close()


def test_a_signed_heartbeat_header_fuzz_is_still_counted():
    # A HEARTBEAT passes unsigned; a frame with the signed flag but garbage signature does not.
    link = Link("udpin:127.0.0.1:0", signing_key=b"k" * 32)
    try:
        beat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(GCS)
        assert [m.get_type() for m in link._parse(beat, ("127.0.0.1", 9))] == ["HEARTBEAT"]
        cmd = bytearray(GCS.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(GCS))
        cmd[2] |= mavlink.MAVLINK_IFLAG_SIGNED
        forged = bytes(cmd) + struct.pack("<BQ", 0, 10**12)[:7] + b"\x00" * 6
        assert link._parse(forged, ("127.0.0.1", 9)) == [] and link.stats.bad >= 1
    finally:
        link.close()
