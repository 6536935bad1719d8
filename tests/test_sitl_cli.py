"""`rover-sitl` as a process: it starts, streams, stops cleanly on SIGTERM, and refuses bad input in one line."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from conftest import MISSIONS, is_running
from pymavlink import mavutil


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sitl_process_streams_and_stops_cleanly_on_sigterm():
    port = _free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega")
    proc = subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "paper_setup1.yaml"),
                             "--connect", f"udpout:127.0.0.1:{port}", "--speedup", "10"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        assert hb is not None and hb.get_srcSystem() == 1
        t0 = gcs.recv_match(type="SYSTEM_TIME", blocking=True, timeout=10).time_boot_ms
        end, t1 = time.monotonic() + 30.0, t0
        while t1 - t0 < 2000 and time.monotonic() < end:  # simulated time goes on (at whatever pace the machine allows)
            msg = gcs.recv_match(type="SYSTEM_TIME", blocking=True, timeout=0.2)
            t1 = max(t1, msg.time_boot_ms) if msg is not None else t1
        assert t1 - t0 >= 2000
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        gcs.close()
    assert proc.returncode == 0, err
    assert "stopped at" in out and "Traceback" not in err


def test_sitl_bad_mission_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "m.yaml"
    bad.write_text("origin: {lat: 0, lon: 0}\nmap: {size: [5, 5], resolution: 1}\nstart: [9, 9]\ngoal: [1, 1]\n")
    r = subprocess.run([sys.executable, "-m", "sitl_stub", "--mission", str(bad)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "start = [9, 9]: outside the 5x5 map" in r.stderr


def test_sitl_port_in_use_is_one_line_exit_2():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "paper_setup1.yaml"),
                            "--connect", f"udpin:127.0.0.1:{port}", "--duration", "1"], capture_output=True,
                           text=True, timeout=60)
    assert r.returncode == 2 and "--connect" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("name, reason", [("log.txt", "must name a .mcap file"),
                                          ("plain/x.mcap", "plain is not a folder")])
def test_sitl_unusable_log_is_one_line_exit_2(tmp_path, name, reason):
    (tmp_path / "plain").write_text("")
    r = subprocess.run([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "paper_setup1.yaml"),
                        "--log", str(tmp_path / name), "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and reason in r.stderr


FORKED = """
import json, os, sys
with open(sys.argv[2], "a") as f:  # each time this module runs: as the starter, or again in a child
    f.write(f"{os.getpid()}\\n")
if __name__ == "__main__":
    from pathlib import Path
    from pymavlink import mavutil
    from rover_planner.operations.sitl_process import SitlProcess, fork_simulators

    fork_simulators()
    out = {"runs": []}
    for run in range(2):  # the first starts the forkserver; the second is forked from it loaded
        sim = SitlProcess(Path(sys.argv[1]), 1.0)
        sim.wait_ready()
        gcs = mavutil.mavlink_connection(sim.url, source_system=255, dialect="ardupilotmega")
        gcs.mav.heartbeat_send(6, 8, 0, 0, 0)  # the simulator answers the peer that spoke first
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        gcs.close()
        sim.stop()
        out["runs"].append([None if hb is None else hb.get_srcSystem(), sim.exited()])  # a code: it has ended
    bad = SitlProcess(Path(sys.argv[1]), 1.0, ["--frame", "boat"])
    bad.wait_ready()
    bad.proc.wait(timeout=30)
    out["bad"] = [bad.exited(), bad.error()]
    print(json.dumps(out))
"""


def test_a_forked_simulator_behaves_as_the_program_started_afresh(tmp_path):
    # Sweep workers fork their simulators from a forkserver that has the program loaded: it must behave as
    # `python -m sitl_stub` does (it answers, stops on SIGTERM with 0, exits 2 with its one-line
    # error), and never run its starter's main file again (multiprocessing would: a Ray worker's imports Ray).
    import json

    script, runs = tmp_path / "starter.py", tmp_path / "runs.txt"
    script.write_text(FORKED)
    r = subprocess.run([sys.executable, str(script), str(MISSIONS / "paper_setup1.yaml"), str(runs)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["runs"] == [[1, 0], [1, 0]]
    assert out["bad"] == [2, "rover-sitl: error: argument --frame: invalid choice: 'boat' (choose from 'skid', "
                             "'ackermann') (see rover-sitl --help)"]
    assert len(runs.read_text().split()) == 1


ABANDONED = """
import os, sys
from pathlib import Path
from rover_planner.operations.sitl_process import SitlProcess, fork_simulators

fork_simulators()
sim = SitlProcess(Path(sys.argv[1]), None)
sim.wait_ready()
print(sim.proc.pid, flush=True)
os._exit(0)  # dies without stopping it, as a sweep worker killed for hanging does
"""


def test_a_forked_simulator_stops_when_the_process_that_started_it_dies():
    r = subprocess.run([sys.executable, "-c", ABANDONED, str(MISSIONS / "paper_setup1.yaml")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    pid = int(r.stdout.strip().splitlines()[-1])
    deadline = time.monotonic() + 30.0
    while is_running(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    if is_running(pid):  # ours: started by the script this test ran
        os.kill(pid, signal.SIGKILL)
        pytest.fail(f"the simulator {pid} outlived the process that started it")
