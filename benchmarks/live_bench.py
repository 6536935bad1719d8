"""What `--live` costs: a run's wall time and the recorder's throughput, without and with a Foxglove client.

Measured in the same run, alternating, best of `--repeats`:

- recorder: `Recorder.frame` over recorder_bench's telemetry mix into a real file, with no live
  view, with a live view nobody watches, and with one a client (tests/live_client.js, the
  @foxglove/ws-protocol client under node) is subscribed to every topic of;
- run: `rover-planner run missions/paper_setup1.yaml` (lock-stepped, so the same drive each
  time) without `--live`, and with `--live` and that client connected from the start.

Target: with a client connected, under 10% slower (ratio < 1.10) on both. The client needs node
and the npm packages the tests install (`$ROVER_PLANNER_NPM_CACHE`, default
~/.cache/rover-planner-npm; run tests/test_live_view.py once).

    python benchmarks/live_bench.py [--messages 100000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from recorder_bench import telemetry_frames

from rover_planner.telemetry.live_view import LiveView
from rover_planner.telemetry.recorder import Recorder

REPO = Path(__file__).resolve().parent.parent
CLIENT_JS = REPO / "tests" / "live_client.js"
NPM_CACHE = Path(os.environ.get("ROVER_PLANNER_NPM_CACHE", Path.home() / ".cache" / "rover-planner-npm"))
TARGET = 1.10
CONNECT_S = 30.0  # for the client to connect and subscribe


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def client(port: int) -> subprocess.Popen[bytes]:
    """The node client on `port`, subscribing to every topic and counting what it receives (its output is thrown
    away)."""
    return subprocess.Popen(["node", str(CLIENT_JS), "--count", f"ws://127.0.0.1:{port}"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, env={**os.environ, "NODE_PATH": str(NPM_CACHE / "node_modules")})


def wait_subscribed(proc: subprocess.Popen[bytes], topics: int) -> None:
    """Until the client has subscribed to `topics` topics (read from its output, at most CONNECT_S); then its
    output goes on being read and dropped, as a viewer would consume it."""
    assert proc.stdout is not None
    deadline = time.monotonic() + CONNECT_S
    seen = 0
    while seen < topics and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise SystemExit("live_bench: the client ended before subscribing (is the npm cache installed?)")
        seen += b'"event":"subscribe"' in line
    drain(proc)


def drain(proc: subprocess.Popen[bytes]) -> None:
    """Read the client's output on a thread, so that it never waits on a full pipe."""
    threading.Thread(target=lambda: proc.stdout.read(), daemon=True).start()  # type: ignore[union-attr]


def record(frames: list[bytes], msgs: list[object], live: LiveView | None) -> float:
    """Seconds to record every frame (close included)."""
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(Path(d) / "bench.mcap", live=live)
        t0 = time.perf_counter()
        for f, m in zip(frames, msgs, strict=True):
            rec.frame("vehicle", "in", f, m)
        rec.close()
        return time.perf_counter() - t0


def recorder_bench(n: int, repeats: int) -> dict[str, float]:
    frames = telemetry_frames(n)
    parser = mavlink.MAVLink(None)
    msgs = [parser.parse_char(f) for f in frames]
    topics = len({m.get_type() for m in msgs}) + 8  # the MAVLink topics and the run's own
    unwatched = LiveView("127.0.0.1", 0)
    watched = LiveView("127.0.0.1", 0)
    record(frames[:2000], msgs[:2000], watched)  # every MAVLink topic advertised, for the client to subscribe
    viewer = client(watched.port)
    wait_subscribed(viewer, topics)
    best = {"no live view": float("inf"), "live, no client": float("inf"), "live, client": float("inf")}
    try:
        for _ in range(repeats):
            for name, live in (("no live view", None), ("live, no client", unwatched), ("live, client", watched)):
                best[name] = min(best[name], record(frames, msgs, live))
    finally:
        viewer.kill()
        viewer.wait(timeout=10)
        unwatched.close()
        watched.close()
    print(f"recorder, {n} frames (decoded + raw), best of {repeats}; live view: {watched.summary()}")
    for name, s in best.items():
        print(f"  {name:16s} {n / s:10.0f} msg/s {1e6 * s / n:7.2f} us/msg  {s / best['no live view']:.3f}x")
    return best


def run_once(live: bool) -> float:
    """Wall seconds of one lock-stepped run of the paper's set-up 1 (a client connected throughout with `live`)."""
    with tempfile.TemporaryDirectory() as d:
        args = [sys.executable, "-m", "rover_planner", "run", "missions/paper_setup1.yaml", "--log", f"{d}/r.mcap"]
        port = free_tcp_port()
        viewer = None
        t0 = time.perf_counter()
        proc = subprocess.Popen(args + (["--live", f"127.0.0.1:{port}"] if live else []), cwd=REPO,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if live:
            viewer = client(port)
            drain(viewer)
        code = proc.wait(timeout=300)
        s = time.perf_counter() - t0
        if viewer is not None:
            viewer.kill()
            viewer.wait(timeout=10)
        if code != 0:
            raise SystemExit(f"live_bench: the run exited with {code}")
        return s


def run_bench(repeats: int) -> dict[str, float]:
    run_once(False)  # the compiled core cached, the files in the page cache
    best = {"no live view": float("inf"), "live, client": float("inf")}
    for _ in range(repeats):
        best["no live view"] = min(best["no live view"], run_once(False))
        best["live, client"] = min(best["live, client"], run_once(True))
    print(f"run missions/paper_setup1.yaml (lock-step), wall seconds, best of {repeats}")
    for name, s in best.items():
        print(f"  {name:16s} {s:7.2f} s  {s / best['no live view']:.3f}x")
    return best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages", type=int, default=100_000)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    rec = recorder_bench(a.messages, a.repeats)
    run = run_bench(a.repeats)
    for what, best in (("recorder", rec), ("run", run)):
        ratio = best["live, client"] / best["no live view"]
        print(f"{what} with a client / without live: {ratio:.3f}x (target < {TARGET}: "
              f"{'met' if ratio < TARGET else 'MISSED'})")


if __name__ == "__main__":
    main()
