"""Tests for QGC WPL 110 / QGroundControl .plan reading and writing (real files, real pymavlink)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil, mavwp

from rover_planner.common.errors import InputError, WaypointFileError
from rover_planner.mavlink.mission_protocol import mission_items
from rover_planner.mission.geo import GeoPoint
from rover_planner.mission.waypoint_files import (
    WaypointMission,
    read_plan,
    read_waypoint_file,
    read_wpl,
    write_plan,
    write_waypoint_file,
    write_wpl,
)
from rover_planner.planning.travel_time import CUSP_HOLD_S

MISSION = WaypointMission(
    home=GeoPoint(52.1234567, 4.7654321, 3.5),
    waypoints=[
        GeoPoint(52.1235567, 4.7655321, 0.0),
        GeoPoint(52.1236567, 4.7654321, 0.0),
        GeoPoint(-33.8688197, 151.2092955, 1.25),
    ],
)

# Laid out exactly as pymavlink's MAVWPLoader.save (MAVProxy `wp save`) writes: "%u" / "%f" columns,
# TABs, home row with current 0 as downloaded from ArduPilot (cf. ardupilot Tools/autotest/Generic_Missions).
MAVPROXY_SAMPLE = (
    "QGC WPL 110\n"
    "0\t0\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.363262\t149.165237\t584.090027\t1\n"
    "1\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.362938\t149.165085\t0.000000\t1\n"
    "2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.362881\t149.165222\t0.000000\t1\n"
)
MAVPROXY_SAMPLE_MISSION = WaypointMission(
    home=GeoPoint(-35.363262, 149.165237, 584.090027),
    waypoints=[GeoPoint(-35.362938, 149.165085, 0.0), GeoPoint(-35.362881, 149.165222, 0.0)],
)

lats = st.floats(min_value=-90.0, max_value=90.0, allow_nan=False)
lons = st.floats(min_value=-180.0, max_value=180.0, allow_nan=False)
alts = st.floats(min_value=-500.0, max_value=9000.0, allow_nan=False)
points = st.builds(GeoPoint, lats, lons, alts)
missions = st.builds(WaypointMission, points, st.lists(points, max_size=12))


def assert_close(
    got: WaypointMission, want: WaypointMission, deg: float = 1e-7, metres: float = 1e-6
) -> None:
    assert len(got.waypoints) == len(want.waypoints)
    for g, w in zip([got.home, *got.waypoints], [want.home, *want.waypoints], strict=True):
        assert abs(g.lat - w.lat) <= deg
        assert abs(g.lon - w.lon) <= deg
        assert abs(g.alt - w.alt) <= metres


# --------------------------------------------------------------------------- round trips


def test_wpl_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "route.waypoints"
    write_wpl(path, MISSION)
    assert read_wpl(path) == MISSION  # 7-decimal inputs survive the 8-decimal text exactly


def test_plan_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "route.plan"
    write_plan(path, MISSION, cruise_speed_m_s=1.5)
    assert read_plan(path) == MISSION
    assert json.loads(path.read_text())["mission"]["cruiseSpeed"] == 1.5


@settings(max_examples=150, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mission=missions)
def test_wpl_round_trip_random(tmp_path: Path, mission: WaypointMission) -> None:
    path = tmp_path / "random.waypoints"
    write_wpl(path, mission)
    assert_close(read_wpl(path), mission)


@settings(max_examples=150, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mission=missions)
def test_plan_round_trip_random(tmp_path: Path, mission: WaypointMission) -> None:
    path = tmp_path / "random.plan"
    write_plan(path, mission)
    assert_close(read_plan(path), mission, deg=0.0, metres=0.0)  # JSON keeps every double bit


BACKING = WaypointMission(MISSION.home, MISSION.waypoints, backing=[True, False, True])


@pytest.mark.parametrize("name", ["car.waypoints", "car.plan"])
def test_a_route_that_backs_up_round_trips_as_the_items_uploaded(tmp_path: Path, name: str) -> None:
    # A car backing out, driving on, backing into the last: DO_SET_REVERSE before each stretch in one gear,
    # the waypoints where the gear changes held (mission/reversing.py), the same items `upload` sends.
    path = tmp_path / name
    write_waypoint_file(path, BACKING)
    assert read_waypoint_file(path) == BACKING
    sent = mission_items(BACKING.home, BACKING.waypoints, True, BACKING.backing, CUSP_HOLD_S)
    if name.endswith(".waypoints"):
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) == len(sent)  # pymavlink (MAVProxy's `wp load`) reads them all
        written = [(w.command, w.frame, w.param1) for w in (loader.wp(i) for i in range(len(sent)))]
    else:
        items = json.loads(path.read_text())["mission"]["items"]
        written = [(mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0.0)] + [(i["command"], i["frame"], i["params"][0])
                                                                      for i in items]
        assert [i["doJumpId"] for i in items] == list(range(1, len(sent)))
    frames = {mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: 3}  # the files' frame 3 is that frame's wire twin
    assert written == [(i.command, frames.get(i.frame, i.frame), i.param1) for i in sent]
    assert [(i.command, i.param1) for i in sent[1:]] == [(194, 1.0), (16, 1.0), (194, 0.0), (16, 1.0), (194, 1.0),
                                                        (16, 0.0)]


def test_a_do_set_reverse_row_must_say_0_or_1(tmp_path: Path) -> None:
    path = tmp_path / "bad.waypoints"
    write_wpl(path, BACKING)
    rows = path.read_text().splitlines()
    cells = rows[2].split("\t")
    assert cells[3] == "194"
    cells[4] = "2.000000"
    path.write_text("\n".join([*rows[:2], "\t".join(cells), *rows[3:]]) + "\n")
    with pytest.raises(WaypointFileError) as e:
        read_wpl(path)
    assert (e.value.field, e.value.value) == ("line 3 PARAM1", 2.0)
    assert "MAV_CMD_DO_SET_REVERSE takes 0 (forward) or 1 (reverse)" in str(e.value)


def test_mission_with_no_waypoints_round_trips(tmp_path: Path) -> None:
    only_home = WaypointMission(GeoPoint(10.0, 20.0, 30.0), [])
    for name in ("home.waypoints", "home.plan"):
        write_waypoint_file(tmp_path / name, only_home)
        assert read_waypoint_file(tmp_path / name) == only_home


# --------------------------------------------------------------------------- WPL layout and pymavlink


def test_wpl_layout_is_what_qgc_and_mavproxy_expect(tmp_path: Path) -> None:
    path = tmp_path / "route.waypoints"
    write_wpl(path, MISSION)
    raw = path.read_bytes()
    assert b"\r" not in raw
    lines = raw.decode().split("\n")
    assert lines[0] == "QGC WPL 110"
    assert lines[-1] == ""  # one trailing newline, no blank or comment lines QGC would reject
    rows = [line.split("\t") for line in lines[1:-1]]  # QGC splits on TAB only
    assert len(rows) == 1 + len(MISSION.waypoints)
    assert all(len(row) == 12 for row in rows)
    assert rows[0][:4] == ["0", "1", "0", "16"]
    assert rows[0][11] == "1"
    for seq, row in enumerate(rows[1:], start=1):
        assert row[:4] == [str(seq), "0", "3", "16"]
        assert row[11] == "1"
    assert rows[1][8] == "52.12355670"
    assert rows[1][9] == "4.76553210"


def test_pymavlink_loads_written_wpl(tmp_path: Path) -> None:
    path = tmp_path / "route.waypoints"
    write_wpl(path, MISSION)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == 1 + len(MISSION.waypoints)
    mav = mavutil.mavlink.MAVLink(None, srcSystem=255)
    for seq, point in enumerate([MISSION.home, *MISSION.waypoints]):
        item = loader.wp(seq)
        assert item.seq == seq
        assert item.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT
        expected_frame = (
            mavutil.mavlink.MAV_FRAME_GLOBAL if seq == 0 else mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        )
        assert item.frame == expected_frame
        assert item.current == (1 if seq == 0 else 0)
        assert item.autocontinue == 1
        assert item.x == pytest.approx(point.lat, abs=1e-9)
        assert item.y == pytest.approx(point.lon, abs=1e-9)
        assert item.z == pytest.approx(point.alt, abs=1e-9)
        # MAVProxy sends MISSION_ITEM_INT with int(x * 1e7): the 1e-7 grid must survive the text.
        assert abs(int(item.x * 1e7) - round(point.lat * 1e7)) <= 1
        assert len(item.pack(mav)) > 0  # every field fits its MAVLink wire type


def test_read_handwritten_mavproxy_sample(tmp_path: Path) -> None:
    path = tmp_path / "mav.txt"
    path.write_text(MAVPROXY_SAMPLE)
    assert read_wpl(path) == MAVPROXY_SAMPLE_MISSION
    assert mavwp.MAVWPLoader().load(str(path)) == 3  # the sample really is pymavlink's format


def test_read_file_saved_by_pymavlink(tmp_path: Path) -> None:
    loader = mavwp.MAVWPLoader()
    frames = [mavutil.mavlink.MAV_FRAME_GLOBAL, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT]
    for seq, point in enumerate([MISSION.home, *MISSION.waypoints]):
        loader.add(
            mavutil.mavlink.MAVLink_mission_item_message(
                1,
                1,
                seq,
                frames[min(seq, 1)],
                mavutil.mavlink.MAV_CMD_NAV_WAYPOINT,
                0,
                1,
                0,
                0,
                0,
                0,
                point.lat,
                point.lon,
                point.alt,
            )
        )
    path = tmp_path / "saved.waypoints"
    loader.save(str(path))
    assert_close(read_wpl(path), MISSION, deg=5e-7)  # pymavlink's own %f keeps only 6 decimals


def test_read_accepts_what_pymavlink_accepts(tmp_path: Path) -> None:
    # Comments, blank lines, spaces instead of TABs, CRLF, a BOM and Mission Planner's command-0 home row.
    text = (
        "\ufeffQGC WPL 110\r\n"
        "# home\r\n"
        "0 1 0 0 0 0 0 0 -35.363262 149.165237 584.090027 1\r\n"
        "\r\n"
        "# first turn\r\n"
        "1\t0\t3\t16\t0\t0\t0\t0\t-35.362938\t149.165085\t0\t1\r\n"
        "2 0 3 16 0 0 0 0 -35.362881 149.165222 0 1\r\n"
    )
    path = tmp_path / "edited.waypoints"
    path.write_bytes(text.encode("utf-8"))
    assert read_wpl(path) == MAVPROXY_SAMPLE_MISSION


# --------------------------------------------------------------------------- .plan layout and QGC samples


def test_plan_layout_matches_qgc_loader(tmp_path: Path) -> None:
    path = tmp_path / "route.plan"
    write_plan(path, MISSION, cruise_speed_m_s=2.5)
    plan = json.loads(path.read_text())
    # PlanMasterController / JsonHelper::validateExternalQGCJsonFile
    assert plan["fileType"] == "Plan"
    assert plan["version"] == 1
    assert plan["groundStation"] == "QGroundControl"
    assert plan["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert plan["rallyPoints"] == {"points": [], "version": 2}
    mission = plan["mission"]
    # MissionController::_loadJsonMissionFileV2
    assert mission["version"] == 2
    assert mission["firmwareType"] == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mission["vehicleType"] == mavutil.mavlink.MAV_TYPE_GROUND_ROVER
    assert mission["cruiseSpeed"] == 2.5
    assert isinstance(mission["hoverSpeed"], float)
    assert mission["plannedHomePosition"] == [MISSION.home.lat, MISSION.home.lon, MISSION.home.alt]
    assert len(mission["items"]) == len(MISSION.waypoints)
    # MissionItem::load(QJsonObject) + SimpleMissionItem::load
    for seq, (item, point) in enumerate(zip(mission["items"], MISSION.waypoints, strict=True), start=1):
        assert item["type"] == "SimpleItem"
        assert item["command"] == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT
        assert item["frame"] == mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert item["autoContinue"] is True
        assert item["doJumpId"] == seq
        assert item["params"] == [0, 0, 0, 0, point.lat, point.lon, point.alt]
        assert item["AltitudeMode"] == 1
        assert item["Altitude"] == point.alt
        assert item["AMSLAltAboveTerrain"] is None


def test_read_qgc_authored_plan(tmp_path: Path) -> None:
    # What QGC 4.x saves for an ArduPilot rover: yaw (param4) NaN written as null, extra keys.
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": 2,
            "firmwareType": 3,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 5,
            "items": [
                {
                    "AMSLAltAboveTerrain": None,
                    "Altitude": 0,
                    "AltitudeMode": 1,
                    "autoContinue": True,
                    "command": 16,
                    "doJumpId": 1,
                    "frame": 3,
                    "params": [0, 0, 0, None, 47.3977419, 8.5455938, 0],
                    "type": "SimpleItem",
                },
                {
                    "AMSLAltAboveTerrain": None,
                    "Altitude": 0,
                    "AltitudeMode": 1,
                    "autoContinue": True,
                    "command": 16,
                    "doJumpId": 2,
                    "frame": 3,
                    "params": [0, 0, 0, None, 47.3981, 8.5461, 0],
                    "type": "SimpleItem",
                },
            ],
            "plannedHomePosition": [47.3975, 8.5453, 488.1],
            "vehicleType": 10,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    path = tmp_path / "qgc.plan"
    path.write_text(json.dumps(plan, indent=4))
    assert read_plan(path) == WaypointMission(
        GeoPoint(47.3975, 8.5453, 488.1),
        [GeoPoint(47.3977419, 8.5455938, 0.0), GeoPoint(47.3981, 8.5461, 0.0)],
    )


# --------------------------------------------------------------------------- dispatch


@pytest.mark.parametrize("name", ["m.waypoints", "m.txt", "m.plan", "M.PLAN", "m.WayPoints"])
def test_dispatch_on_suffix(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    write_waypoint_file(path, MISSION)
    is_plan = name.lower().endswith(".plan")
    assert path.read_text().startswith("{" if is_plan else "QGC WPL 110\n")
    assert read_waypoint_file(path) == MISSION


def test_unknown_suffix_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "route.kml"
    with pytest.raises(WaypointFileError, match=r"route\.kml: '\.kml': unknown waypoint file type"):
        write_waypoint_file(path, MISSION)
    assert not path.exists()
    path.write_text("<kml/>")
    with pytest.raises(WaypointFileError, match="unknown waypoint file type"):
        read_waypoint_file(path)


# --------------------------------------------------------------------------- bad WPL input

GOOD_ROW_1 = "1\t0\t3\t16\t0\t0\t0\t0\t-35.362938\t149.165085\t0\t1"


def wpl_with_row_1(row: str) -> str:
    lines = MAVPROXY_SAMPLE.splitlines()
    lines[2] = row
    return "\n".join(lines) + "\n"


def test_good_wpl_fixture_reads(tmp_path: Path) -> None:
    # Guards the bad-WPL cases below: each must differ from a file that is valid.
    path = tmp_path / "good.waypoints"
    path.write_text(wpl_with_row_1(GOOD_ROW_1))
    assert read_wpl(path) == MAVPROXY_SAMPLE_MISSION


@pytest.mark.parametrize(
    ("text", "field", "fragments"),
    [
        ("", "line 1", ["file is empty", "QGC WPL 110"]),
        (
            "QGC WPL 120\n" + MAVPROXY_SAMPLE.split("\n", 1)[1],
            "line 1",
            ["'QGC WPL 120'", "not a QGC WPL 110"],
        ),
        ('{"fileType": "Plan"}', "line 1", ["not a QGC WPL 110"]),
        ("QGC WPL 110\n\n# nothing here\n", None, ["no mission items", "home"]),
        (wpl_with_row_1(GOOD_ROW_1.rsplit("\t", 1)[0]), "line 3", ["11 columns", "expected 12"]),
        (wpl_with_row_1(GOOD_ROW_1.replace("-35.362938", "abc")), "line 3 X/LAT", ["'abc'", "not a number"]),
        (
            wpl_with_row_1(GOOD_ROW_1.replace("\t16\t", "\t16.0\t")),
            "line 3 COMMAND",
            ["'16.0'", "not an integer"],
        ),
        (
            wpl_with_row_1(GOOD_ROW_1.replace("\t16\t", "\t22\t")),
            "line 3 COMMAND",
            ["= 22", "unsupported command", "16 (MAV_CMD_NAV_WAYPOINT)"],
        ),
        (
            wpl_with_row_1(GOOD_ROW_1.replace("1\t0\t3", "1\t0\t10")),
            "line 3 COORD_FRAME",
            ["= 10", "frame 3"],
        ),
        (wpl_with_row_1(GOOD_ROW_1.replace("1\t0\t3", "1\t2\t3")), "line 3 CURRENT_WP", ["= 2", "0 or 1"]),
        (wpl_with_row_1(GOOD_ROW_1.replace("1\t0\t3", "5\t0\t3")), "line 3 INDEX", ["= 5", "expected 1"]),
        (wpl_with_row_1(GOOD_ROW_1[:-1] + "0"), "line 3 AUTOCONTINUE", ["= 0", "autocontinue 1"]),
        (
            wpl_with_row_1(GOOD_ROW_1.replace("-35.362938", "91.0")),
            "line 3 X/LAT",
            ["= 91.0", "between -90 and 90"],
        ),
        (wpl_with_row_1(GOOD_ROW_1.replace("149.165085", "nan")), "line 3 Y/LON", ["= nan", "longitude"]),
        (wpl_with_row_1(GOOD_ROW_1.replace("\t0\t1", "\tinf\t1")), "line 3 Z/ALT", ["= inf", "altitude"]),
        (
            MAVPROXY_SAMPLE.replace("0\t0\t0\t16", "0\t0\t3\t16", 1),
            "line 2 COORD_FRAME",
            ["= 3", "home", "frame 0"],
        ),
        (MAVPROXY_SAMPLE.replace("0\t0\t0\t16", "0\t0\t0\t22", 1), "line 2 COMMAND", ["= 22", "unsupported"]),
    ],
    ids=[
        "empty",
        "wrong-version",
        "json-not-wpl",
        "header-only",
        "column-count",
        "lat-not-number",
        "command-not-int",
        "unsupported-command",
        "bad-frame",
        "bad-current",
        "index-out-of-order",
        "autocontinue-0",
        "lat-out-of-range",
        "lon-nan",
        "alt-inf",
        "home-frame",
        "home-command",
    ],
)
def test_bad_wpl_raises_named_error(
    tmp_path: Path, text: str, field: str | None, fragments: list[str]
) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(WaypointFileError) as info:
        read_wpl(path)
    err = info.value
    assert err.field == field
    message = str(err)
    assert message.startswith(f"{path}: ")
    if field:
        assert field in message
    for fragment in fragments:
        assert fragment in message


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.waypoints"
    with pytest.raises(WaypointFileError, match=r"nowhere\.waypoints: file not found") as info:
        read_waypoint_file(path)
    assert isinstance(info.value, InputError)
    assert info.value.exit_code == 2


def test_binary_file_and_directory(tmp_path: Path) -> None:
    binary = tmp_path / "photo.waypoints"
    binary.write_bytes(b"QGC WPL 110\n\xff\xfe\x00garbage")
    with pytest.raises(WaypointFileError, match="not a text file"):
        read_wpl(binary)
    directory = tmp_path / "dir.plan"
    directory.mkdir()
    with pytest.raises(WaypointFileError, match=r"dir\.plan: cannot read"):
        read_plan(directory)


# --------------------------------------------------------------------------- bad .plan input


def good_plan() -> dict[str, Any]:
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": 3,
            "vehicleType": 10,
            "cruiseSpeed": 2,
            "hoverSpeed": 2,
            "plannedHomePosition": [52.0, 4.0, 3.0],
            "items": [
                {
                    "type": "SimpleItem",
                    "command": 16,
                    "frame": 3,
                    "autoContinue": True,
                    "doJumpId": i + 1,
                    "params": [0, 0, 0, 0, 52.0 + i / 1000, 4.0, 0],
                }
                for i in range(3)
            ],
        },
    }


def mutate(change: Callable[[dict[str, Any]], object]) -> dict[str, Any]:
    plan = good_plan()
    change(plan)
    return plan


def test_good_plan_fixture_reads(tmp_path: Path) -> None:
    # Guards the bad-plan cases below: each must differ from a plan that is valid.
    path = tmp_path / "good.plan"
    path.write_text(json.dumps(good_plan()))
    mission = read_plan(path)
    assert mission.home == GeoPoint(52.0, 4.0, 3.0)
    assert [p.lat for p in mission.waypoints] == [52.0, 52.001, 52.002]


@pytest.mark.parametrize(
    ("plan", "field", "fragments"),
    [
        ([1, 2], "(top level)", ["must be a JSON object"]),
        (mutate(lambda p: p.update(fileType="Mission")), "fileType", ["'Mission'", '"Plan"']),
        (mutate(lambda p: p.update(version=2)), "version", ["= 2", "unsupported version"]),
        (mutate(lambda p: p.pop("groundStation")), "groundStation", ["must be a string"]),
        (mutate(lambda p: p.pop("rallyPoints")), "rallyPoints", ["must be a JSON object"]),
        (mutate(lambda p: p.pop("mission")), "mission", ["must be a JSON object"]),
        (mutate(lambda p: p["mission"].update(version=1)), "mission.version", ["= 1", "writes 2"]),
        (mutate(lambda p: p["mission"].pop("firmwareType")), "mission.firmwareType", ["not a number"]),
        (
            mutate(lambda p: p["mission"].update(plannedHomePosition=[52.0, 4.0])),
            "mission.plannedHomePosition",
            ["[52.0, 4.0]", "[latitude, longitude, altitude]"],
        ),
        (
            mutate(lambda p: p["mission"].update(plannedHomePosition=[152.0, 4.0, 0])),
            "mission.plannedHomePosition[0]",
            ["= 152.0", "latitude"],
        ),
        (mutate(lambda p: p["mission"].update(items={})), "mission.items", ["must be a list"]),
        (
            mutate(lambda p: p["mission"]["items"].__setitem__(1, "wp")),
            "mission.items[1]",
            ['"wp"', "JSON object"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][2].update(type="ComplexItem")),
            "mission.items[2].type",
            ["'ComplexItem'", "SimpleItem"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][2].update(command=20)),
            "mission.items[2].command",
            ["= 20", "unsupported command", "16 (MAV_CMD_NAV_WAYPOINT)"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][0].update(command="16")),
            "mission.items[0].command",
            ['"16"', "not a number"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][0].update(frame=0)),
            "mission.items[0].frame",
            ["= 0", "frame 3"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][1].update(autoContinue=False)),
            "mission.items[1].autoContinue",
            ["false", "autoContinue true"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][1].update(autoContinue=1)),
            "mission.items[1].autoContinue",
            ["= 1", "true or false"],
        ),
        (mutate(lambda p: p["mission"]["items"][2]["params"].pop()), "mission.items[2].params", ["7 values"]),
        (
            mutate(lambda p: p["mission"]["items"][2]["params"].__setitem__(4, "52.0")),
            "mission.items[2].params",
            ['"52.0"', "not a number"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][2]["params"].__setitem__(5, True)),
            "mission.items[2].params",
            ["true", "not a number"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][2]["params"].__setitem__(6, None)),
            "mission.items[2].params",
            ["null", "not a number"],
        ),
        (
            mutate(lambda p: p["mission"]["items"][2]["params"].__setitem__(5, 181.5)),
            "mission.items[2].params[5]",
            ["= 181.5", "longitude"],
        ),
    ],
    ids=[
        "top-level-list",
        "wrong-filetype",
        "wrong-version",
        "no-groundstation",
        "no-rally",
        "no-mission",
        "mission-version",
        "no-firmwaretype",
        "home-2-values",
        "home-lat-range",
        "items-not-list",
        "item-not-object",
        "complex-item",
        "unsupported-command",
        "command-string",
        "bad-frame",
        "autocontinue-false",
        "autocontinue-int",
        "params-6",
        "lat-string",
        "lon-bool",
        "alt-null",
        "lon-range",
    ],
)
def test_bad_plan_raises_named_error(tmp_path: Path, plan: object, field: str, fragments: list[str]) -> None:
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(plan, indent=4))
    with pytest.raises(WaypointFileError) as info:
        read_plan(path)
    err = info.value
    assert err.field == field
    message = str(err)
    assert message.startswith(f"{path}: {field}")
    for fragment in fragments:
        assert fragment in message


def test_malformed_json_names_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.plan"
    path.write_text('{\n    "fileType": "Plan",\n    "version": 1,,\n}\n')
    with pytest.raises(WaypointFileError) as info:
        read_plan(path)
    assert info.value.field is not None
    assert info.value.field.startswith("line 3 column")
    assert "malformed JSON" in str(info.value)
    assert '"version": 1,,' in str(info.value)


def test_empty_plan_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.plan"
    path.write_text("")
    with pytest.raises(WaypointFileError, match=r"line 1 column 1 .*malformed JSON"):
        read_plan(path)


# --------------------------------------------------------------------------- refusing to write bad missions


@pytest.mark.parametrize(
    ("mission", "field"),
    [
        (WaypointMission(GeoPoint(math.nan, 4.0, 0.0), []), "home.lat"),
        (WaypointMission(GeoPoint(52.0, 4.0, math.inf), []), "home.alt"),
        (
            WaypointMission(GeoPoint(52.0, 4.0, 0.0), [GeoPoint(52.0, 4.0), GeoPoint(52.0, 200.0)]),
            "waypoints[1].lon",
        ),
    ],
)
@pytest.mark.parametrize("suffix", [".waypoints", ".plan"])
def test_write_refuses_invalid_coordinates(
    tmp_path: Path, mission: WaypointMission, field: str, suffix: str
) -> None:
    path = tmp_path / f"bad{suffix}"
    with pytest.raises(WaypointFileError) as info:
        write_waypoint_file(path, mission)
    assert info.value.field == field
    assert not path.exists()  # nothing half-written for a GCS to load


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan])
def test_write_plan_refuses_bad_cruise_speed(tmp_path: Path, speed: float) -> None:
    with pytest.raises(WaypointFileError, match="cruise_speed_m_s"):
        write_plan(tmp_path / "m.plan", MISSION, cruise_speed_m_s=speed)


def test_write_into_missing_directory(tmp_path: Path) -> None:
    path = tmp_path / "no" / "such" / "dir" / "m.waypoints"
    with pytest.raises(WaypointFileError, match="cannot write"):
        write_wpl(path, MISSION)
