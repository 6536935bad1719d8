"""`logs index`: many MCAP logs turned into one Parquet table, one row per log, read in parallel.

A row is the log's `replay --json` figures (`log_row`: the same analysis, flattened) plus what the log
says of itself: the mission, the command that recorded it, the vehicle (its sysid and autopilot software
from AUTOPILOT_VERSION) and when it started (its first message, UTC). A log that cannot be read is a row
with its `error`, never a stopped index. The parts of a log cut by size are a row each, as `replay`
analyses them, named by `first_part` and `part` so that a query can group them. `logs query` asks DuckDB
about the table (`sweep_sql`).

Example:
    >>> [name for name, _ in COLUMNS][:6]
    ['path', 'first_part', 'part', 'log', 'complete', 'problem']
"""

from __future__ import annotations

import datetime as dt
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from rover_planner.common.errors import InputError, RoverPlannerError
from rover_planner.operations.sweep_results import write_rows
from rover_planner.telemetry.log_analysis import analyse
from rover_planner.telemetry.log_table import COLUMNS as FIGURES
from rover_planner.telemetry.log_table import log_row
from rover_planner.telemetry.recorder import part_path

COLUMNS: tuple[tuple[str, str], ...] = (
    ("path", "str"), ("first_part", "str"), ("part", "int"), *FIGURES, ("mission_name", "str"),
    ("command", "str"), ("vehicle_sysid", "int"), ("autopilot_sw", "int"), ("started", "time"), ("bytes", "int"),
    ("error", "str"))


def part_of(path: Path) -> tuple[Path, int]:
    """The first part of the log `path` belongs to, and which part it is (a log cut by size: `run.mcap`,
    `run.2.mcap`, ...; a name like `run.2.mcap` is a part only if `run.mcap` is beside it).

    >>> part_of(Path("/no/such/run.2.mcap"))
    (PosixPath('/no/such/run.2.mcap'), 1)
    """
    stem, _, number = path.stem.rpartition(".")
    first = path.with_name(f"{stem}{path.suffix}")
    if stem and number.isdigit() and int(number) >= 2 and part_path(first, int(number)) == path and first.is_file():
        return first, int(number)
    return path, 1


def logs_under(folder: Path) -> list[Path]:
    """The MCAP logs in `folder` and its subfolders, in name order."""
    return sorted(p for p in folder.rglob("*.mcap") if p.is_file())


def _about(path: Path) -> dict[str, Any]:
    """What the log says of itself: its metadata records and the time of its first message."""
    from mcap.reader import make_reader

    out: dict[str, Any] = {"mission_name": "", "command": "", "vehicle_sysid": None, "autopilot_sw": None,
                           "started": None}
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is not None and summary.statistics is not None and summary.statistics.message_count:
            ns = summary.statistics.message_start_time
            out["started"] = dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC)
        for record in reader.iter_metadata():
            meta = dict(record.metadata)
            if record.name == "rover-planner":
                out["mission_name"], out["command"] = meta.get("mission_name", ""), meta.get("command", "")
            elif record.name == "autopilot_version":
                out["vehicle_sysid"] = int(meta["sysid"]) if meta.get("sysid", "").isdigit() else None
                sw = meta.get("flight_sw_version", "")
                out["autopilot_sw"] = int(sw) if sw.isdigit() else None
    return out


def index_one(path: str | Path) -> dict[str, Any]:
    """One log's row (its `error` says why a figure is missing)."""
    path = Path(path)
    first, part = part_of(path)
    row: dict[str, Any] = {name: None for name, _ in COLUMNS} | {"path": str(path), "first_part": str(first),
                                                                  "part": part, "error": ""}
    try:
        row["bytes"] = path.stat().st_size
        row |= log_row(analyse(path))
        row |= _about(path)
    except RoverPlannerError as e:  # a damaged log is a row that says so, in our words
        row["error"] = str(e).splitlines()[0]
    except Exception as e:  # or in the library's, named
        row["error"] = f"{type(e).__name__}: {e}".splitlines()[0]
    return row


def index_logs(folder: str | Path, out: str | Path, workers: int | None = None) -> list[dict[str, Any]]:
    """Index every log under `folder` into the Parquet file `out`; the rows, in name order."""
    folder = Path(folder)
    if not folder.exists():
        raise InputError(str(folder), None, "", "no such folder")
    if not folder.is_dir():
        raise InputError(str(folder), None, "", "not a folder of logs")
    if Path(out).suffix.lower() != ".parquet":
        raise InputError(str(out), "--out", "", "must name a .parquet file")
    if not Path(out).resolve().parent.is_dir():
        raise InputError(str(out), "--out", "", "its folder does not exist")
    paths = logs_under(folder)
    workers = max(1, min(workers or os.cpu_count() or 1, len(paths)))
    if workers == 1:
        rows = [index_one(p) for p in paths]
    else:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = list(pool.map(index_one, paths, chunksize=max(1, len(paths) // (8 * workers))))
    write_rows(Path(out), rows, COLUMNS)
    return rows
