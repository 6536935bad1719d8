"""`rover-planner sweep`: every case of a spec run on an executor, each row written as it finishes.

The results folder is the sweep's state (sweep_results.py): cases already there are skipped, so the same
command resumes a sweep stopped by Ctrl-C, a reboot or a lost cluster; `retry_failed` runs again the
cases whose row has an error.

Example:
    >>> import tempfile
    >>> from rover_planner.operations.sweep_executor import PoolExecutor
    >>> from rover_planner.operations.sweep_spec import parse_spec
    >>> spec = parse_spec("missions: [../paper_setup3.yaml]\\nplan_only: true\\n", "missions/sweeps/x.yaml")
    >>> out = Path(tempfile.mkdtemp())
    >>> s = run_sweep(spec, out, PoolExecutor(1))
    >>> (s.total, s.ran, s.failed), run_sweep(spec, out, PoolExecutor(1)).skipped
    ((1, 1, 0), 1)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rover_planner.operations.sweep_case import COLUMNS
from rover_planner.operations.sweep_executor import Executor
from rover_planner.operations.sweep_results import ResultsDir
from rover_planner.operations.sweep_spec import Case, SweepSpec


@dataclass
class SweepSummary:
    """What a run of the command did."""

    total: int  # cases in the spec
    skipped: int = 0  # already in the results folder
    ran: int = 0
    failed: int = 0  # rows with an error
    wall_s: float = 0.0

    @property
    def per_minute(self) -> float:
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else 0.0


def pending(spec: SweepSpec, results: ResultsDir, retry_failed: bool = False) -> list[Case]:
    """The spec's cases that the results folder does not hold yet (or holds with an error, `retry_failed`)."""
    done = results.done() - (results.failed() if retry_failed else set())
    return [c for c in spec.cases if c.case_id not in done]


def _write_worlds(spec: SweepSpec, results: ResultsDir) -> None:
    """Each generated world's mission file, once, for anyone to drive it again by hand."""
    seen = set()
    for c in spec.cases:
        if c.world is not None and (c.mission, c.world) not in seen:
            seen.add((c.mission, c.world))
            doc: dict[str, Any] = yaml.safe_load(c.document)
            doc.pop("planner", None)  # the world alone: the planner settings are the case's
            results.write_text(f"worlds/{c.mission}-{c.world}.yaml", yaml.safe_dump(doc, sort_keys=False))


def run_sweep(spec: SweepSpec, out: str | Path, executor: Executor, keep_logs: bool = False,
              retry_failed: bool = False, on_row: Callable[[dict[str, Any]], None] | None = None) -> SweepSummary:
    """Run the cases of `spec` not yet in `out` on `executor`; `on_row(row)` after each is written."""
    results = ResultsDir(out)
    results.create()
    results.write_text("spec.yaml", spec.text)
    _write_worlds(spec, results)
    todo = pending(spec, results, retry_failed)
    summary = SweepSummary(len(spec.cases), skipped=len(spec.cases) - len(todo))
    t0 = time.monotonic()
    for result in executor.run(todo, keep_logs):
        results.add(result.row, COLUMNS, result.log)
        summary.ran += 1
        summary.failed += bool(result.row["error"])
        summary.wall_s = time.monotonic() - t0
        if on_row is not None:
            on_row(result.row)
    summary.wall_s = time.monotonic() - t0
    return summary
