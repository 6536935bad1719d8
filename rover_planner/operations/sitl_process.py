"""The bundled simulator as a child process on a free loopback port, for `run` without `--connect`.

By default each simulator is a fresh `python -m sitl_stub`, which spends about half a second of CPU on
its imports and compiled kernels before it listens. A process that starts many (a sweep worker) calls
`fork_simulators()` once: from then on each simulator is forked from a forkserver (multiprocessing's)
that has loaded the program once (`sitl_stub.forkserver_preload`), and starts in milliseconds. Either
way it is the same program with the same arguments, environment and exit code; only its start differs.
A forked simulator is the forkserver's child, not its starter's, so it holds a lifeline pipe to its starter
and stops (as on SIGTERM) when that closes: a worker killed mid-drive leaves no simulator behind.

Example:
    >>> 0 < free_udp_port() < 65536
    True
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import re
import runpy
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import types
from collections.abc import Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import IO, Any

from rover_planner.mavlink.signing import ENV_KEY

PRELOAD = "sitl_stub.forkserver_preload"  # by name: rover_planner never imports the simulator's code
_forkserver: Any = None  # the multiprocessing context simulators are forked from, once fork_simulators() ran


def fork_simulators() -> None:
    """Start this process's simulators from now on by forking them from a forkserver that has the program
    loaded (started at the first simulator; it lives as long as this process)."""
    global _forkserver
    if _forkserver is None:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([PRELOAD])
        _forkserver = ctx


def _stop_when_closed(lifeline: Connection) -> None:
    """SIGTERM to ourselves (the simulator stops as `stop()` would stop it) once the process that started us
    has closed its end of `lifeline`, by stop() or by dying: a forked simulator is the forkserver's child,
    not its starter's, so nothing else would stop it when a worker is killed."""
    with contextlib.suppress(OSError):  # a closed end reads as EOF, or (after a fork) as an error: both mean gone
        lifeline.poll(None)
    os.kill(os.getpid(), signal.SIGTERM)


def _simulator_main(argv: list[str], env: dict[str, str], cwd: str, out: Connection, err: Connection,
                    lifeline: Connection) -> None:
    """A forked simulator: `python -m sitl_stub ARGV` run in the forkserver's child, with our environment and
    folder, its stdout and stderr the pipes `out` and `err`, stopped when `lifeline` closes."""
    threading.Thread(target=_stop_when_closed, args=(lifeline,), name="lifeline", daemon=True).start()
    os.dup2(out.fileno(), 1)
    os.dup2(err.fileno(), 2)
    out.close()
    err.close()
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    sys.argv = ["rover-sitl", *argv]
    runpy.run_module("sitl_stub", run_name="__main__", alter_sys=True)  # its SystemExit is the exit code


@contextlib.contextmanager
def _no_main_module() -> Iterator[None]:
    """multiprocessing prepares a child to run its starter's main module again (as spawn does: a Ray worker's
    imports Ray, a script without a __main__ guard fails); a simulator needs nothing of it, so for as long as
    a child is being started the main module is an empty one."""
    main = sys.modules["__main__"]
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


class _ForkedSimulator:
    """The part of subprocess.Popen SitlProcess uses, for a simulator forked from the forkserver."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        pipes = [_forkserver.Pipe(duplex=False) for _ in range(2)]
        lifeline, self._lifeline = _forkserver.Pipe(duplex=False)  # we keep the end it waits on the close of
        self._process = _forkserver.Process(target=_simulator_main, args=(argv, env, os.getcwd(), pipes[0][1],
                                                                          pipes[1][1], lifeline), name="rover-sitl")
        with _no_main_module():
            self._process.start()
        lifeline.close()
        self.pid = self._process.pid
        streams: list[IO[str]] = []
        for read, write in pipes:
            write.close()
            streams.append(os.fdopen(os.dup(read.fileno()), "r"))
            read.close()
        self.stdout, self.stderr = streams

    def poll(self) -> int | None:
        return self._process.exitcode

    def send_signal(self, sig: int) -> None:
        # The forkserver reaps our simulator and tells its exit code a moment later: in between the pid is gone
        # though the code is not known yet (as Popen.send_signal, a process already gone is no error).
        if self._process.exitcode is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        code = self._process.exitcode
        if code is None:
            raise subprocess.TimeoutExpired("rover-sitl", timeout or 0.0)
        return int(code)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing uses right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class SitlProcess:
    """`rover-sitl --mission M --connect udpin:127.0.0.1:PORT --speedup N` (`--lockstep` when `speedup`
    is None), stopped by `stop()`."""

    def __init__(self, mission: Path, speedup: float | None, extra: list[str] | None = None,
                 signing_key: bytes | None = None, vehicles: int = 1) -> None:
        # One rover: a port picked here, so that `url` is known at once. A fleet: each rover's port picked by
        # the simulator (udpin port 0), `urls` known once wait_ready() has read them.
        self.vehicles = vehicles
        self.port = free_udp_port() if vehicles == 1 else 0
        self.url = f"udpout:127.0.0.1:{self.port}"  # where we connect: the stub listens there
        self.urls = [self.url] if vehicles == 1 else []
        # A signing key goes by the environment, never the command line (which `ps` shows anyone).
        env = {k: v for k, v in os.environ.items() if k != ENV_KEY}
        if signing_key is not None:
            env[ENV_KEY] = signing_key.hex()
        argv = ["--mission", str(mission), "--connect", f"udpin:127.0.0.1:{self.port}",
                *(["--lockstep"] if speedup is None else ["--speedup", f"{speedup:g}"]), *(extra or [])]
        self.proc: subprocess.Popen[str] | _ForkedSimulator
        if _forkserver is not None:
            self.proc = _ForkedSimulator(argv, env)
        else:
            self.proc = subprocess.Popen([sys.executable, "-m", "sitl_stub", *argv], stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True, env=env)

    def wait_ready(self, timeout_s: float = 15.0) -> None:
        """Wait (at most `timeout_s`) until the simulator says it has bound its port (a fleet: every rover's,
        into `urls`), so that nothing we send first is lost to a socket not yet open (or until it exits:
        `exited()` tells)."""
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while self.proc.poll() is None and time.monotonic() < deadline:
            if select.select([self.proc.stdout], [], [], min(0.1, max(deadline - time.monotonic(), 0)))[0]:
                # "rover-sitl: vehicle 1 on udpin:... (bound HOST:PORT), ..": a fleet's lines come together (and
                # the text stream reads them ahead of select), so the rest are read as they are.
                for _ in range(self.vehicles):
                    bound = re.search(r"\(bound ([\d.]+):(\d+)\)", self.proc.stdout.readline())
                    if self.vehicles > 1 and bound:
                        self.urls.append(f"udpout:{bound[1]}:{bound[2]}")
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
