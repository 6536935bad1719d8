"""Where a sweep's cases run: local worker processes (the default, nothing more to install) or Ray tasks.

Both take the cases and yield each `CaseResult` as it finishes, in whatever order; the caller writes the
rows, so workers need no access to the results folder (a Ray node writes nothing of its own). A worker
that dies, or a task Ray loses, is that case's error row.

Each worker loads the compiled planner core once (`warm_up`) and starts one simulator per case on a free
loopback port of its own machine, so cases never share a socket; forked from a forkserver that has the
simulator loaded (`fork_simulators`), so that a case does not pay half a second of CPU for its start.

Example:
    >>> PoolExecutor(2).describe()
    '2 local worker processes'
"""

from __future__ import annotations

import multiprocessing
import os
import socket
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol

from rover_planner.common.errors import RoverPlannerError
from rover_planner.operations.sweep_case import CaseResult, failed_row, run_case
from rover_planner.operations.sweep_spec import Case
from rover_planner.planning.settings import PlannerSettings


class Executor(Protocol):
    def describe(self) -> str: ...

    def run(self, cases: Sequence[Case], keep_logs: bool) -> Iterator[CaseResult]: ...


def _worker_start() -> None:
    from rover_planner.operations.sitl_process import fork_simulators
    from rover_planner.planning.planner import warm_up

    warm_up()
    fork_simulators()  # a worker starts a simulator per case: forked, each starts in milliseconds


def _checked(case: Case, keep_log: bool) -> CaseResult:
    """`run_case`, and the row checked to belong to `case` (what a worker sends back is matched by id)."""
    result = run_case(case, keep_log)
    assert result.row["case_id"] == case.case_id
    return result


STALL_MARGIN_S = 300.0  # a case's simulator start, its log's analysis, and what a busy machine adds


def stall_bound_s(cases: Sequence[Case], margin_s: float = STALL_MARGIN_S) -> float:
    """How long a sweep waits with nothing finished before it records what is left as failed. A case bounds
    its own waits (its drive's timeout_s, the simulator's start, each plan's max_planning_time_s), a hung
    worker or a cluster that stops answering does not: the longest case's drive and `repeats` plans at the
    planner's default limit, plus `margin_s`."""
    plan_s = PlannerSettings().max_planning_time_s
    return max(c.timeout_s + c.repeats * plan_s for c in cases) + margin_s


class PoolExecutor:
    """`workers` local processes (spawned, so a worker starts clean of the parent's threads and sockets).

    Parameters:
        workers (int | None, default None): how many; None: the CPU count.
        stall_s (float | None, default None): with no case finished for this long, the workers are killed and
            every case not finished is a row with that error; None: `stall_bound_s` of the cases.
    """

    def __init__(self, workers: int | None = None, stall_s: float | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.stall_s = stall_s

    def describe(self) -> str:
        return f"{self.workers} local worker process{'es' if self.workers != 1 else ''}"

    def run(self, cases: Sequence[Case], keep_logs: bool) -> Iterator[CaseResult]:
        if not cases:
            return
        ctx = multiprocessing.get_context("spawn")
        stall_s = self.stall_s if self.stall_s is not None else stall_bound_s(cases)
        with ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_worker_start) as pool:
            todo = list(cases)
            running: dict[Future[CaseResult], Case] = {}
            try:
                while todo or running:
                    # Keep a few cases queued per worker, not all: a broken pool then loses none unrun.
                    while todo and len(running) < 2 * self.workers:
                        case = todo.pop(0)
                        running[pool.submit(_checked, case, keep_logs)] = case
                    finished, _ = wait(running, timeout=stall_s, return_when=FIRST_COMPLETED)
                    if not finished:
                        _stop_workers(pool)
                        for case in [*running.values(), *todo]:
                            yield CaseResult(failed_row(case, f"no result from a worker within {stall_s:.0f} s"))
                        running.clear()
                        return
                    for future in finished:
                        case = running.pop(future)
                        try:
                            yield future.result()
                        except Exception as e:  # the worker died (BrokenProcessPool) or the result did not pickle
                            yield CaseResult(failed_row(case, e))
            finally:
                for future in running:
                    future.cancel()


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's worker processes (ours: it started them), so that leaving the pool does not wait on a
    hung one. ProcessPoolExecutor.kill_workers does it from Python 3.14; before, its process table."""
    kill = getattr(pool, "kill_workers", None)
    if kill is not None:
        kill()
        return
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.kill()
    pool.shutdown(wait=False, cancel_futures=True)


class RayExecutor:
    """Ray tasks, one case each (one CPU each), on the cluster at `address` (`auto`: the running one;
    None: a Ray instance started here, `ray_init` its `ray.init` arguments)."""

    def __init__(self, address: str | None = None, **ray_init: Any) -> None:
        self.address = address
        self.ray_init = ray_init

    def describe(self) -> str:
        return f"Ray at {self.address}" if self.address else "a local Ray instance"

    def _ray(self) -> Any:
        try:
            import ray
        except ImportError:
            raise RoverPlannerError("--ray needs Ray: pip install 'rover-planner[cluster]'") from None
        if not ray.is_initialized():
            _reachable(self.address)
            try:
                ray.init(address=self.address, log_to_driver=False, **self.ray_init)
            except ConnectionError as e:
                raise RoverPlannerError(f"cannot reach the Ray cluster at {self.address}: {e}") from None
        return ray

    def run(self, cases: Sequence[Case], keep_logs: bool) -> Iterator[CaseResult]:
        if not cases:
            return
        ray = self._ray()
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_case)
        pending = {task.remote(case, keep_logs): case for case in cases}
        stall_s = stall_bound_s(cases)
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=stall_s)
                if not done:
                    for case in pending.values():
                        yield CaseResult(failed_row(case, f"no result from Ray within {stall_s:.0f} s"))
                    return
                for ref in done:
                    case = pending.pop(ref)
                    try:
                        yield ray.get(ref)
                    except Exception as e:  # the task's worker died, or its node left the cluster
                        yield CaseResult(failed_row(case, e))
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


def _reachable(address: str | None, timeout_s: float = 5.0) -> None:
    """Fail in seconds, in one line, where a cluster's HOST:PORT does not answer: Ray itself retries for
    minutes, printing as it goes."""
    if not address or address == "auto" or "://" in address or ":" not in address:
        return
    host, _, port = address.rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except (OSError, ValueError) as e:
        raise RoverPlannerError(f"cannot reach the Ray cluster at {address}: {getattr(e, 'strerror', None) or e}"
                                ) from None


_warm = False


def _ray_case(case: Case, keep_log: bool) -> CaseResult:
    """A Ray task: Ray keeps its worker processes, so the core is loaded once per worker."""
    global _warm
    if not _warm:
        _worker_start()
        _warm = True
    return _checked(case, keep_log)
