"""The bundled simulator as a child process on a free loopback port, for `run` without `--connect`.

Example:
    >>> 0 < free_udp_port() < 65536
    True
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from rover_planner.mavlink.signing import ENV_KEY


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing uses right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class SitlProcess:
    """`rover-sitl --mission M --connect udpin:127.0.0.1:PORT --speedup N` (`--lockstep` when `speedup`
    is None), stopped by `stop()`."""

    def __init__(self, mission: Path, speedup: float | None, extra: list[str] | None = None,
                 signing_key: bytes | None = None) -> None:
        self.port = free_udp_port()
        self.url = f"udpout:127.0.0.1:{self.port}"  # where we connect: the stub listens there
        # A signing key goes by the environment, never the command line (which `ps` shows anyone).
        env = {k: v for k, v in os.environ.items() if k != ENV_KEY}
        if signing_key is not None:
            env[ENV_KEY] = signing_key.hex()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl_stub", "--mission", str(mission), "--connect",
             f"udpin:127.0.0.1:{self.port}", *(["--lockstep"] if speedup is None else ["--speedup", f"{speedup:g}"]),
             *(extra or [])],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)

    def wait_ready(self, timeout_s: float = 15.0) -> None:
        """Wait (at most `timeout_s`) until the simulator says it has bound its port, so that nothing we
        send first is lost to a socket not yet open (or until it exits: `exited()` tells)."""
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while self.proc.poll() is None and time.monotonic() < deadline:
            if select.select([self.proc.stdout], [], [], min(0.1, max(deadline - time.monotonic(), 0)))[0]:
                self.proc.stdout.readline()  # "rover-sitl: vehicle 1 on udpin:... (bound ...)"
                return

    def exited(self) -> int | None:
        """The exit code if the simulator has stopped, else None."""
        return self.proc.poll()

    def error(self) -> str:
        """The last line the simulator wrote to stderr (after it stopped)."""
        if self.proc.stderr is None:
            return ""
        lines = self.proc.stderr.read().strip().splitlines()
        return lines[-1] if lines else ""

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 5 s: only the process we started."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
