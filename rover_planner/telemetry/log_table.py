"""A log's `replay --json` figures as one flat row: the lists summed, the links' loss as the worst one's.

`sweep` and `logs index` both write these rows, so a query over either says what `replay --json` says of
each log. Every value is taken from `summary_json`, never computed again.

Example:
    >>> from rover_planner.telemetry.log_analysis import LinkQuality, LogAnalysis, Upload
    >>> a = LogAnalysis("a.mcap", True, "", "m.yaml", planning_ms=[1.0, 2.5], uploads=[Upload(5, 0.2, 1, True)],
    ...                 links=[LinkQuality("vehicle", 1, 1, received=90, lost=10)])
    >>> row = log_row(a)
    >>> row["planning_ms"], row["uploads"], row["upload_resent"], row["link_loss"]
    (3.5, 1, 1, 0.1)
"""

from __future__ import annotations

from typing import Any

from rover_planner.telemetry.log_analysis import LogAnalysis
from rover_planner.telemetry.log_report import summary_json

# replay --json's scalar fields, as they are.
SCALARS = ("sim_s", "wall_s", "track_samples", "samples_without_fix", "distance_m", "moving_s", "pivoting_s",
           "stopped_s", "turns", "waypoints_reached", "plans", "replans", "obstacle_reports", "min_clearance_m",
           "clearance_radius_m", "clearance_violations", "collision_spells", "clearance_events", "collisions")
# What the lists become (name, type): "int", "float", "str" or "bool", for the Parquet schema.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("log", "str"), ("complete", "bool"), ("problem", "str"), ("mission", "str"),
    ("sim_s", "float"), ("wall_s", "float"), ("track_samples", "int"), ("samples_without_fix", "int"),
    ("distance_m", "float"), ("moving_s", "float"), ("pivoting_s", "float"), ("stopped_s", "float"),
    ("turns", "int"), ("waypoints_reached", "int"), ("plans", "int"), ("replans", "int"),
    ("obstacle_reports", "int"), ("min_clearance_m", "float"), ("clearance_radius_m", "float"),
    ("clearance_violations", "int"), ("collision_spells", "int"), ("clearance_events", "int"),
    ("collisions", "int"),
    ("uploads", "int"), ("upload_items", "int"), ("upload_resent", "int"), ("upload_s", "float"),
    ("uploads_refused", "int"), ("uploads_unanswered", "int"), ("planning_ms", "float"), ("link_loss", "float"),
)


def log_row(a: LogAnalysis) -> dict[str, Any]:
    """`summary_json(a)` flattened: one value per column of COLUMNS."""
    j = summary_json(a)
    ups = j["uploads"]
    return {"log": j["log"], "complete": j["complete"], "problem": j["problem"] or "", "mission": j["mission"] or "",
            **{k: j[k] for k in SCALARS},
            "uploads": len(ups), "upload_items": sum(u["items"] for u in ups),
            "upload_resent": sum(u["resent"] for u in ups), "upload_s": sum(u["seconds"] for u in ups),
            "uploads_refused": sum(u["answered"] and not u["accepted"] for u in ups),
            "uploads_unanswered": sum(not u["answered"] for u in ups),
            "planning_ms": sum(j["planning_ms"]), "link_loss": max((q["loss"] for q in j["links"]), default=0.0)}
