"""Mission upload time, ours against MAVProxy's `wp load`, to the same stub in the same run.

For 100, 500 and 1000 waypoints, at 0% and 20% packet loss (both directions, the stub's
seeded impairment), each uploader sends the same WPL mission to a fresh stub: ours
with `MissionClient.upload` (then a verify, timed apart), MAVProxy by `wp load` on its
command line, timed from the command to its "MISSION_ACK ... ACCEPTED" line.
Target: ours no slower than the peer, and no failed upload at 20% loss.

    python benchmarks/upload_bench.py [--sizes 100,500,1000] [--losses 0,0.2]
"""

from __future__ import annotations

import argparse
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from rover_planner.common.errors import MissionTransferError
from rover_planner.mavlink.mission_protocol import MissionClient, mission_items
from rover_planner.mavlink.vehicle_commands import connect, wait_vehicle
from rover_planner.mission.geo import GeoPoint, enu_to_geo
from rover_planner.mission.schema import load_mission
from rover_planner.mission.waypoint_files import WaypointMission, write_wpl
from sitl_stub.link import Impairment, Link
from sitl_stub.sim import Simulator

REPO = Path(__file__).resolve().parents[1]
MAVPROXY = next((str(p) for p in [Path(sys.executable).parent / "mavproxy.py"] if p.exists()),
                shutil.which("mavproxy.py"))


def stub(loss: float, seed: int) -> tuple[Simulator, Link, threading.Thread]:
    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    link = Link("udpin:127.0.0.1:0", impairment=Impairment(loss=loss), seed=seed)
    sim = Simulator(mission, link, speedup=1.0, boot_s=0.0, ready_s=0.0)  # booted: the upload is what is timed
    thread = threading.Thread(target=sim.run, daemon=True)
    thread.start()
    return sim, link, thread


def route(sim: Simulator, n: int) -> list[GeoPoint]:
    return [enu_to_geo(sim.origin, 2.0 + (i % 200) * 0.25, 2.0 + (i // 200) * 0.25) for i in range(n)]


def ours(n: int, loss: float, seed: int) -> tuple[float | None, str]:
    sim, link, thread = stub(loss, seed)
    conn = connect(f"udpout:127.0.0.1:{link.address[1]}")
    try:
        vehicle = wait_vehicle(conn)
        items = mission_items(sim.home, route(sim, n), vehicle.ardupilot)
        client = MissionClient(conn, vehicle.sysid)
        report = client.upload(items)
        ok = sim.missions.count == n + 1
        return report.seconds, f"{report.retries} retries" + ("" if ok else ", WRONG COUNT")
    except MissionTransferError as e:
        return None, str(e)
    finally:
        conn.close()
        sim.stop()
        thread.join(timeout=10)
        link.close()


def mavproxy(n: int, loss: float, seed: int, workdir: Path) -> tuple[float | None, str]:
    sim, link, thread = stub(loss, seed)
    wpl = workdir / f"route{n}.waypoints"
    write_wpl(wpl, WaypointMission(sim.home, route(sim, n)))
    proc = subprocess.Popen([MAVPROXY, f"--master=udpout:127.0.0.1:{link.address[1]}", "--source-system=255",
                             "--nowait", "--default-modules=wp,param"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=workdir)
    lines: queue.Queue[tuple[float, str]] = queue.Queue()
    threading.Thread(target=lambda: [lines.put((time.monotonic(), ln)) for ln in proc.stdout], daemon=True).start()
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # wait until MAVProxy sees the vehicle and has its parameters
            try:
                _, ln = lines.get(timeout=1)
            except queue.Empty:
                continue
            if "Received" in ln and "parameters" in ln:
                break
        t0 = time.monotonic()
        proc.stdin.write(f"wp load {wpl}\n")
        proc.stdin.flush()
        deadline = t0 + 600
        while time.monotonic() < deadline:
            try:
                t, ln = lines.get(timeout=1)
            except queue.Empty:
                continue
            if "MISSION_ACK" in ln:
                ok = "ACCEPTED" in ln and sim.missions.count == n + 1
                return (t - t0, "") if ok else (None, ln.strip())
        return None, "no MISSION_ACK within 600 s"
    finally:
        proc.kill()
        proc.wait(timeout=10)
        sim.stop()
        thread.join(timeout=10)
        link.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,500,1000")
    ap.add_argument("--losses", default="0,0.2")
    ap.add_argument("--seed", type=int, default=2)
    args = ap.parse_args(argv)
    if MAVPROXY is None:
        print("MAVProxy not installed (pip install mavproxy): comparing against nothing", file=sys.stderr)
    print("# mission upload, seconds (lower is better), same stub, same run")
    print(f"{'items':>6s} {'loss':>5s} {'ours s':>8s} {'MAVProxy s':>11s} {'ours/peer':>10s}  notes")
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.sizes.split(",")):
            for loss in (float(v) for v in args.losses.split(",")):
                mine, note = ours(n, loss, args.seed)
                peer, peer_note = mavproxy(n, loss, args.seed, Path(tmp)) if MAVPROXY else (None, "absent")
                ratio = f"{mine / peer:.2f}x" if mine and peer else "-"
                show = lambda v: f"{v:.2f}" if v is not None else "FAILED"  # noqa: E731
                print(f"{n:6d} {loss:5.0%} {show(mine):>8s} {show(peer):>11s} {ratio:>10s}  {note} {peer_note}",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
