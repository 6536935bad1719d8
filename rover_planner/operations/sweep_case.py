"""One case of a sweep, run in a worker (a pool process or a Ray task): its row, and its log if kept.

The figures are `compare`'s own (`plan_figures`, `drive_figures`: the same code, so the same numbers) and
the drive's log's `replay --json` figures (`log_row`). Anything the case raises is caught and becomes the
row's `error`: a sweep never loses a case nor stops for one.

Example (a plan-only case, no simulator):
    >>> from rover_planner.operations.sweep_spec import parse_spec
    >>> spec = parse_spec("missions: [../paper_setup1.yaml]\\nplan_only: true\\n", "missions/sweeps/x.yaml")
    >>> row = run_case(spec.cases[0]).row
    >>> row["mission"], row["length_m"], row["turns"], row["error"]
    ('paper_setup1', 13.0, 1, '')
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rover_planner.common.errors import PlanningError
from rover_planner.mission.schema import load_mission
from rover_planner.operations.compare import KNOWN, CompareRow, drive_figures, plan_figures
from rover_planner.operations.drive import DriveOptions
from rover_planner.operations.sweep_spec import Case
from rover_planner.telemetry.log_table import log_row

_COMPARE_KNOWN = {v: k for k, v in KNOWN.items()}  # a sweep says map | none | world, as `run --known` does

# The row's columns and their types, in order: the case's axes, compare's figures, the log's, the run's.
AXES: tuple[tuple[str, str], ...] = (
    ("case_id", "str"), ("pair_id", "str"), ("sweep", "str"), ("case_index", "int"), ("mission", "str"),
    ("mission_file", "str"), ("world", "int"), ("world_seed", "int"), ("hidden", "int"), ("algorithm", "str"),
    ("known", "str"), ("turn_cost", "str"), ("connectivity", "int"), ("heuristic", "str"), ("loss", "float"),
    ("latency_ms", "float"), ("seed", "int"), ("plan_only", "bool"))
FIGURES: tuple[tuple[str, str], ...] = (
    ("goal", "bool"), ("travel_s", "float"), ("pivot_s", "float"), ("driven_m", "float"),
    ("driven_turns", "int"), ("replans", "int"), ("replan_ms", "float"), ("collisions", "int"),
    ("violations", "int"), ("predicted_s", "float"), ("travel_vs_predicted", "float"),
    ("plan_ms", "float"), ("expanded", "int"), ("length_m", "float"), ("turns", "int"),
    ("heading_change_deg", "float"), ("plan_error", "str"),
    ("uploads", "int"), ("upload_resent", "int"), ("min_clearance_m", "float"), ("link_loss", "float"))
RUN: tuple[tuple[str, str], ...] = (("wall_s", "float"), ("host", "str"), ("error", "str"))
COLUMNS = AXES + FIGURES + RUN
# Wall-clock timings and where it ran: what differs between two runs of the same case.
WALL_COLUMNS = ("plan_ms", "replan_ms", "wall_s", "host")
_FROM_LOG = ("uploads", "upload_resent", "min_clearance_m", "link_loss")
_PLAN = ("plan_ms", "expanded", "length_m", "turns", "heading_change_deg")
_DRIVE = ("goal", "travel_s", "pivot_s", "driven_m", "driven_turns", "replans", "replan_ms", "collisions", "violations",
          "predicted_s", "travel_vs_predicted")


@dataclass
class CaseResult:
    """What a worker sends back: the row, and the drive's MCAP log when asked to keep it."""

    row: dict[str, Any]
    log: bytes | None = None


def axes_row(case: Case) -> dict[str, Any]:
    """The row's axis columns, every figure empty."""
    row: dict[str, Any] = {name: None for name, _ in COLUMNS}
    row |= {"case_id": case.case_id, "pair_id": case.pair_id, "sweep": case.sweep, "case_index": case.index,
            "mission": case.mission, "mission_file": case.mission_file, "world": case.world,
            "world_seed": case.world_seed, "hidden": case.hidden, "algorithm": case.algorithm, "known": case.known,
            "turn_cost": case.turn_cost, "connectivity": case.connectivity, "heuristic": case.heuristic,
            "loss": case.loss, "latency_ms": case.latency_ms, "seed": case.seed, "plan_only": case.plan_only,
            "host": f"{socket.gethostname()}:{os.getpid()}", "error": ""}
    return row


def failed_row(case: Case, error: BaseException | str) -> dict[str, Any]:
    """The row of a case that raised (or whose worker died) before it had figures."""
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return axes_row(case) | {"error": text.splitlines()[0] if text else "failed"}


def sitl_args(case: Case) -> tuple[str, ...]:
    """The simulator's link impairments for the case (none: its defaults)."""
    args: tuple[str, ...] = ("--seed", str(case.seed))
    if case.loss:
        args += ("--loss", f"{case.loss:g}")
    if case.latency_ms:
        args += ("--latency", f"{case.latency_ms:g}")
    return args


def run_case(case: Case, keep_log: bool = False) -> CaseResult:
    """Plan (and unless `plan_only`, drive) the case; never raises but for Ctrl-C."""
    t0 = time.monotonic()
    row = axes_row(case)
    log: bytes | None = None
    figures = CompareRow(case.mission, case.algorithm)
    known = _COMPARE_KNOWN[case.known]
    planned = driven = False
    with tempfile.TemporaryDirectory(prefix="rover-sweep-") as tmp:
        path = Path(tmp) / f"{case.mission}.yaml"
        log_path = Path(tmp) / f"{case.case_id}.mcap"
        try:
            path.write_text(case.document, encoding="utf-8")
            mission = load_mission(path)
            try:
                plan_figures(figures, mission, known, case.repeats)
            except PlanningError as e:  # a result, as in compare: the drive says what happens then
                figures.error = str(e)
            planned = True
            if not case.plan_only:
                # The log names the sweep and the case, not the temporary file the worker drove.
                session = ("sweep", ["rover-planner", "sweep", case.sweep, f"case {case.case_id}:", case.mission,
                                     case.algorithm])
                analysis = drive_figures(figures, mission, path, known,
                                         DriveOptions(timeout_s=case.timeout_s,
                                                      sitl_args=sitl_args(case)), log_path, session=session)
                flat = log_row(analysis)
                row |= {k: flat[k] for k in _FROM_LOG}
                driven = True
        except Exception as e:  # any failure is the case's row, never the sweep's end
            # The mission file's place is a temporary folder's: the same case says the same on any worker.
            row["error"] = failed_row(case, e)["error"].replace(str(path), f"{case.mission} (case {case.case_id})")
        if keep_log and log_path.is_file():
            log = log_path.read_bytes()  # a failed drive's too: what it recorded says why it failed
    compare = asdict(figures) | {"travel_vs_predicted": figures.travel_vs_predicted}
    if planned:
        row |= {k: compare[k] for k in _PLAN}
        row["plan_error"] = compare["error"]
    if driven:  # else no figure of a drive, rather than compare's zeros
        row |= {k: compare[k] for k in _DRIVE}
    row["wall_s"] = time.monotonic() - t0
    return CaseResult(row, log)
