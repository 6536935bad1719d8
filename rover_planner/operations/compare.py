"""`rover-planner compare`: each algorithm planned, then driven in the simulator, on each mission, to show
what turn minimisation buys on a real rover model (the paper's Table 1, reproduced honestly).

For every mission and algorithm: the first plan on what the planner knows (`known`: `none` is the
paper's unknown environment, `full` the true world, `map` the mission's map), timed as the median of
`repeats` runs; then the mission driven over MAVLink exactly as `run` drives it (bundled simulator,
replanning on the lidar), recorded to an MCAP log, and the log analysed for the travel and pivot time.

Example:
    >>> known_setting("full")
    'world'
"""

from __future__ import annotations

import statistics
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from rover_planner.common.errors import PlanningError
from rover_planner.mission.plan import plan_mission
from rover_planner.mission.schema import Mission, load_mission
from rover_planner.operations.drive import DriveOptions, drive
from rover_planner.operations.mission_runner import known_grid
from rover_planner.planning.grid import GridMap
from rover_planner.telemetry.log_analysis import LogAnalysis, analyse
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog

if TYPE_CHECKING:
    from rover_planner.telemetry.live_view import LiveView

KNOWN = {"full": "world", "none": "none", "map": "map"}


def known_setting(known: str) -> str:
    """`compare --known` in `run --known` terms."""
    return KNOWN[known]


@dataclass
class CompareRow:
    """One mission and algorithm: the plan's figures, then the drive's."""

    mission: str
    algorithm: str
    plan_ms: float | None = None  # median over the repeats
    expanded: int | None = None
    length_m: float | None = None
    turns: int | None = None
    heading_change_deg: float | None = None
    predicted_s: float | None = None  # the drive's first plan's predicted travel time (travel_time.py)
    travel_s: float | None = None  # simulated
    pivot_s: float | None = None
    driven_m: float | None = None
    driven_turns: int | None = None
    replans: int = 0
    replan_ms: float = 0.0  # all planning during the drive
    collisions: int = 0
    violations: int | None = 0  # clearance violation spells (None: the log could not tell)
    goal: bool = False
    error: str = ""

    @property
    def travel_vs_predicted(self) -> float | None:
        """Simulated over predicted travel time (1.0: the prediction was right)."""
        return self.travel_s / self.predicted_s if self.goal and self.travel_s and self.predicted_s else None


def plan_figures(row: CompareRow, mission: Mission, known: str, repeats: int) -> None:
    """The first plan on what the planner knows, `repeats` times; its figures into `row`."""
    start_view = replace(mission, grid=GridMap(known_grid(mission, known_setting(known)), mission.grid.resolution))
    times = []
    for _ in range(repeats):
        plan = plan_mission(start_view, row.algorithm)
        times.append(plan.plan_ms)
    row.plan_ms = statistics.median(times)
    row.expanded = plan.expanded
    row.length_m = plan.metrics.length_m
    row.turns = plan.metrics.turns
    row.heading_change_deg = plan.metrics.heading_change_deg


def drive_figures(row: CompareRow, mission: Mission, path: Path, known: str, options: DriveOptions,
                  log_path: Path, live: LiveView | None = None, session: tuple[str, list[str]] | None = None
                  ) -> LogAnalysis:
    """Drive the mission with `row.algorithm`; the run's and its log's figures into `row` (`live`: streamed there
    as it is recorded; `session`: the command and command line the log names, compare's by default). Returns the
    log's analysis, for figures beyond the row's (a sweep's)."""
    rec = Recorder(log_path, live=live)
    log = RunLog(rec, mission)
    log.session(*(session or ("compare", ["rover-planner", "compare", str(path), "--algorithm", row.algorithm])))
    settings = replace(mission.planner, algorithm=row.algorithm)
    try:
        s = drive(mission, path, settings, known_setting(known), log, options, show=lambda text: None)
        row.goal = True
        row.replans, row.replan_ms, row.collisions = s.replans, s.planning_ms, s.collisions
        row.violations = s.clearance_violations
        row.predicted_s = s.predicted_travel_s
    except PlanningError as e:  # a result, not a failure: the paper's method may dead-end, a goal be walled in
        row.error = str(e)
    finally:
        rec.close()
    a = analyse(log_path)
    row.pivot_s, row.driven_m, row.driven_turns = a.pivoting_s, a.distance_m, a.turns
    if row.goal:
        row.travel_s = s.travel_s  # from the first position report to the goal, simulated
    else:  # as far as it got
        row.travel_s, row.replans, row.collisions, row.replan_ms = a.sim_s, a.replans, a.collisions, sum(
            a.planning_ms)
        row.violations = a.clearance_violations
    return a


def compare(paths: list[Path], algorithms: list[str], known: str = "none", options: DriveOptions = DriveOptions(),
            repeats: int = 5, log_dir: Path | None = None, progress: Callable[[str], None] | None = None,
            live: LiveView | None = None) -> list[CompareRow]:
    """Plan and drive every mission with every algorithm; one row each, in order (`live`: every drive streamed to
    that live view, one after the other)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        logs = log_dir or Path(tmp)
        for path in paths:
            mission = load_mission(path)
            for algorithm in algorithms:
                row = CompareRow(mission.name, algorithm)
                if progress is not None:
                    progress(f"{mission.name}: {algorithm}")
                try:
                    plan_figures(row, mission, known, repeats)
                except PlanningError as e:
                    row.error = str(e)
                drive_figures(row, mission, Path(path), known, options, logs / f"{mission.name}-{algorithm}.mcap",
                              live)
                rows.append(row)
    return rows
