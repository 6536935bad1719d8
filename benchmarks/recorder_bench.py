"""How many MAVLink messages per second the MCAP recorder sustains (decoded JSON + raw frame), on one core.

The frames are the stub's telemetry in the proportions a `run` with lidar receives
(ATTITUDE, GLOBAL_POSITION_INT, OBSTACLE_DISTANCE and DISTANCE_SENSOR at 10 Hz, the
rest at 1 Hz), parsed once by pymavlink as the link does. Measured in the same run:

- recorder: `Recorder.frame(link, "in", frame, msg)` for every message, then `close()`
  (summary and index included), into a real file;
- parse: pymavlink parsing the same frames (what the link loop pays per message anyway);
- tlog: appending timestamp + frame to a file, as MAVProxy records a .tlog.

Target: recorder >= 50,000 msg/s.

    python benchmarks/recorder_bench.py [--messages 200000]
"""

from __future__ import annotations

import argparse
import struct
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.telemetry.recorder import Recorder

TARGET = 50_000


def telemetry_frames(n: int) -> list[bytes]:
    """`n` packed frames of a rover's telemetry mix."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frames: list[bytes] = []
    t = 0
    while len(frames) < n:
        t += 100
        batch = [
            mavlink.MAVLink_attitude_message(t, 0.01, -0.02, 1.5 + t * 1e-6, 0.001, 0.002, 0.3),
            mavlink.MAVLink_global_position_int_message(t, -353632620 + t, 1491652370 + t, 584000, 0, 95, -12, 0,
                                                        9000),
            mavlink.MAVLink_obstacle_distance_message(t * 1000, 0, [(t + 37 * i) % 2000 + 20 for i in range(72)],
                                                      5, 20, 1200, 5.0, 0.0, 12),
            mavlink.MAVLink_distance_sensor_message(t, 20, 1200, 350, 0, 1, 0, 255),
        ]
        if t % 1000 == 0:
            batch += [
                mavlink.MAVLink_heartbeat_message(10, 3, 129, 10, 4, 3),
                mavlink.MAVLink_sys_status_message(0, 0, 0, 200, 12600, -1, -1, 0, 0, 0, 0, 0, 0),
                mavlink.MAVLink_vfr_hud_message(0.95, 0.95, 90, 40, 0.0, 0.0),
                mavlink.MAVLink_mission_current_message(2, 5, 1, 1),
                mavlink.MAVLink_nav_controller_output_message(0.0, 0.0, 90, 90, 12, 0.0, 0.0, 0.0),
                mavlink.MAVLink_statustext_message(6, b"Reached waypoint #2", 0, 0),
            ]
        for m in batch:
            frames.append(m.pack(mav))
            mav.seq = (mav.seq + 1) % 256  # pack() leaves the sequence to the sender, as send() does
    return frames[:n]


def bench(n: int) -> None:
    frames = telemetry_frames(n)
    t0 = time.perf_counter()
    parser = mavlink.MAVLink(None)
    msgs = [parser.parse_char(f) for f in frames]
    parse_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(Path(d) / "bench.mcap")
        t0 = time.perf_counter()
        for f, m in zip(frames, msgs, strict=True):
            rec.frame("vehicle", "in", f, m)
        rec.close()
        rec_s = time.perf_counter() - t0
        size = (Path(d) / "bench.mcap").stat().st_size
        t0 = time.perf_counter()
        with open(Path(d) / "bench.tlog", "wb") as out:
            for f in frames:
                out.write(struct.pack(">Q", time.time_ns() // 1000) + f)
        tlog_s = time.perf_counter() - t0
    rate = n / rec_s
    print(f"{n} messages ({sum(map(len, frames)) / n:.0f} B/frame on average); MCAP {size / n:.1f} B/message")
    print(f"{'':10s} {'msg/s':>10s} {'us/msg':>8s}")
    for name, s in (("recorder", rec_s), ("parse", parse_s), ("tlog", tlog_s)):
        print(f"{name:10s} {n / s:10.0f} {1e6 * s / n:8.2f}")
    print(f"recorder / target {TARGET}: {rate / TARGET:.2f}x ({'met' if rate >= TARGET else 'MISSED'}); "
          f"recording costs {rec_s / parse_s:.2f}x what parsing the same messages costs; "
          f"{rec_s / tlog_s:.0f}x a bare tlog append")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages", type=int, default=200_000)
    bench(p.parse_args().messages)


if __name__ == "__main__":
    main()
