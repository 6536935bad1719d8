"""A real ArduRover SITL, freshly booted, in a private network namespace with only loopback, and the product
run against it there: ArduPilot SITL binds 0.0.0.0, so it never runs on the host's network.

`boot_and_run(model, home, steps)` re-runs this file under `unshare -rn`; inside, `_inside` brings loopback up,
starts the binary named by ROVER_PLANNER_ARDUROVER (booting begins when a client connects to its first serial
port, tcp:127.0.0.1:5760), runs each step in turn and prints one JSON line per step. A step is a
`rover-planner` command line (its return code, output and wall seconds), optionally interrupted after some
seconds, optionally with a ground station sending a go-to through `serve`, and always followed by a look at
the vehicle (mode, armed, position, the STATUSTEXT it said meanwhile).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from sitl_harness import hears_ctrl_c

BINARY = os.environ.get("ROVER_PLANNER_ARDUROVER", "")
VEHICLE_URL = "tcp:127.0.0.1:5760"


def defaults_for(model: str) -> str:
    """ArduPilot's default parameter files for `model`, as Tools/autotest/pysim/vehicleinfo.py pairs them."""
    root = Path(os.environ.get("ROVER_PLANNER_ARDUROVER_PARAMS") or
                Path(BINARY).resolve().parents[3] / "Tools" / "autotest" / "default_params")
    files = ["rover.parm"] + (["rover-skid.parm"] if model == "rover-skid" else [])
    return ",".join(str(root / f) for f in files)


def boot_and_run(model: str, home: str | list[str], steps: list[dict[str, Any]], speedup: float = 1.0,
                 timeout_s: float = 900.0) -> list[dict[str, Any]]:
    """Boot ArduRover `model` at `home` (LAT,LON,ALT,YAW) and run `steps`; one result per step. A list of homes
    boots a fleet: instance i (`-I i`, its first serial port tcp:127.0.0.1:5760 + 10 i) with sysid i + 1."""
    spec = {"binary": BINARY, "model": model, "defaults": defaults_for(model), "home": home, "speedup": speedup,
            "steps": steps}
    r = subprocess.run(["unshare", "-rn", sys.executable, __file__, json.dumps(spec)], capture_output=True,
                       text=True, timeout=timeout_s)
    results = [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]
    if r.returncode != 0 or len(results) != len(steps):
        raise AssertionError(f"the namespace run failed ({r.returncode}): {r.stderr[-2000:]}")
    return results


def _inside(spec: dict[str, Any]) -> None:
    from pymavlink import mavutil

    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    homes = spec["home"] if isinstance(spec["home"], list) else [spec["home"]]
    with tempfile.TemporaryDirectory() as work:
        sitls = []
        for i, home in enumerate(homes):
            os.makedirs(f"{work}/{i}")
            fleet = ["--sysid", str(i + 1)] if len(homes) > 1 else []
            sitls.append(subprocess.Popen([spec["binary"], "--model", spec["model"], "--speedup", str(spec["speedup"]),
                                           "--defaults", spec["defaults"], "--home", home, f"-I{i}", *fleet, "-w"],
                                          cwd=f"{work}/{i}", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        try:
            time.sleep(1.0)  # it listens on 5760 within a moment, and boots once a client connects
            for step in spec["steps"]:
                print(json.dumps(_step(step, mavutil)), flush=True)
        finally:
            for sitl in sitls:
                sitl.terminate()
            for sitl in sitls:
                try:
                    sitl.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    sitl.kill()
                    sitl.wait(timeout=10)


def _step(step: dict[str, Any], mavutil: Any) -> dict[str, Any]:
    argv = [sys.executable, "-m", "rover_planner", *step["argv"]]
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=hears_ctrl_c)
    result: dict[str, Any] = {"argv": step["argv"], "stop_s": None}
    head = ""
    if step.get("goto") is not None:  # serve: a go-to from a ground station, then SIGTERM
        result.update(_send_goto(mavutil, step["goto"]))
        proc.send_signal(signal.SIGTERM)
    elif step.get("interrupt_on") is not None:  # Ctrl-C once the output shows the mission under way
        assert proc.stdout is not None
        for line in proc.stdout:
            head += line
            if step["interrupt_on"] in line:
                break
        proc.send_signal(signal.SIGINT)
        result["stop_s"] = 0.0
        t_sig = time.monotonic()
    out, err = proc.communicate(timeout=step.get("timeout_s", 900))
    if result["stop_s"] is not None:
        result["stop_s"] = time.monotonic() - t_sig
    result.update({"rc": proc.returncode, "out": head + out, "err": err, "wall_s": time.monotonic() - t0})
    result.update(_look(mavutil, step.get("watch_s", 3.0)))
    return result


def _send_goto(mavutil: Any, goto: dict[str, Any]) -> dict[str, Any]:
    """A ground station on serve's GCS port: heartbeats until it hears the vehicle, then DO_REPOSITION; its
    answers and texts until the rover is at the point (or `timeout_s`)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    gcs = mavutil.mavlink_connection(goto["url"], source_system=250, source_component=190, dialect="ardupilotmega")
    acks: list[int] = []
    texts: list[str] = []
    t0 = time.monotonic()
    arrived = None
    last = None
    try:
        deadline = t0 + 60
        while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None and time.monotonic() < deadline:
            gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        sent = time.monotonic()
        gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0,
                                 float("nan"), round(goto["lat"] * 1e7), round(goto["lon"] * 1e7), 0.0)
        deadline = sent + goto.get("timeout_s", 240)
        last_beat = 0.0
        while time.monotonic() < deadline and arrived is None:
            if time.monotonic() - last_beat > 1.0:
                last_beat = time.monotonic()
                gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT", "GLOBAL_POSITION_INT"], blocking=True,
                                 timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_DO_REPOSITION:
                acks.append(msg.result)
            elif msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
                if msg.text == "Mission Complete" and mavlink.MAV_RESULT_ACCEPTED in acks:
                    arrived = time.monotonic() - sent  # the vehicle's own word: within its WP_RADIUS
            else:
                last = (msg.lat / 1e7, msg.lon / 1e7)
    finally:
        gcs.close()
    return {"goto_acks": acks, "goto_texts": texts, "goto_arrived_s": arrived, "goto_last": last}


def _look(mavutil: Any, seconds: float) -> dict[str, Any]:
    """The vehicle as it is now: mode, armed, where, and what it says, over `seconds`."""
    conn = mavutil.mavlink_connection(VEHICLE_URL, source_system=254, dialect="ardupilotmega")
    seen: dict[str, Any] = {"texts": [], "positions": []}
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = conn.recv_match(type=["HEARTBEAT", "STATUSTEXT", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1:
                seen["mode"], seen["armed"] = msg.custom_mode, bool(msg.base_mode & 128)
            elif msg.get_type() == "STATUSTEXT":
                seen["texts"].append(msg.text)
            elif msg.get_type() == "GLOBAL_POSITION_INT":
                seen["positions"].append((msg.lat / 1e7, msg.lon / 1e7))
    finally:
        conn.close()
    return seen


if __name__ == "__main__":
    _inside(json.loads(sys.argv[1]))
