"""Log analyses shown to people and programs: the summary table, `--json`, the comparison of several logs, the PNG.

Example:
    >>> from rover_planner.telemetry.log_analysis import LogAnalysis
    >>> a = LogAnalysis("a.mcap", True, "", "m.yaml", sim_s=12.0, distance_m=5.5)
    >>> summary_json(a)["distance_m"], comparison_table([a]).splitlines()[0].split()[:3]
    (5.5, ['log', 'sim', 's'])
"""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

import numpy as np

from rover_planner.common.text_table import text_table
from rover_planner.telemetry.log_analysis import LogAnalysis


def _ms(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{sum(values):.1f} ms total, median {statistics.median(values):.2f} ms"


def _spells(a: LogAnalysis) -> str:
    """The clearance spells of the report: violations only with a known radius, collisions with a map."""
    if a.collision_spells is None:
        return "-"
    close = (f"{a.clearance_violations} within {a.clearance_radius_m:g} m (vehicle.radius_m)"
             if a.clearance_violations is not None else "- within the radius (the log has no vehicle.radius_m)")
    return f"{close}, {a.collision_spells} with the centre inside a blocked cell"


def summary_text(a: LogAnalysis) -> str:
    """The summary table of one log."""
    ups = a.uploads
    up = (f"{len(ups)} ({sum(u.items for u in ups)} items, {sum(u.resent for u in ups)} resent, "
          f"{sum(u.seconds for u in ups):.2f} s, {sum(u.answered and not u.accepted for u in ups)} refused, "
          f"{sum(not u.answered for u in ups)} unanswered)") if ups else "0"
    clearance = f"{a.min_clearance_m:.2f} m (rover centre to the last /map's nearest blocked cell or edge)" \
        if a.min_clearance_m is not None else "-"
    rows = [
        ("log", f"{a.path} ({'complete' if a.complete else 'cut short'})"),
        ("mission", a.mission or "-"),
        ("duration", f"{a.sim_s:.1f} s vehicle time, {a.wall_s:.1f} s wall"),
        ("track", f"{len(a.track.t) if a.track is not None else 0} samples "
                  f"({a.samples_without_fix} without a valid fix ignored)"),
        ("distance driven", f"{a.distance_m:.1f} m"),
        ("moving / pivoting / stopped", f"{a.moving_s:.1f} s / {a.pivoting_s:.1f} s / {a.stopped_s:.1f} s"),
        ("turns driven", str(a.turns)),
        ("waypoints reached", str(a.waypoints_reached)),
        ("mission uploads", up),
        ("plans / replans", f"{a.plans} / {a.replans}, planning {_ms(a.planning_ms)}"),
        ("obstacle reports", str(a.obstacle_reports)),
        ("minimum clearance", clearance),
        ("clearance spells", _spells(a)),
        ("clearance events (live)", str(a.clearance_events)),
        ("collisions", str(a.collisions)),
    ]
    rows += [(f"link {q.link} {q.sysid}/{q.compid}", f"{q.received} received, {q.lost} lost ({100 * q.loss:.1f}%), "
                                                     f"{q.duplicates} duplicates") for q in a.links]
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    ways = sorted({w for c in a.messages.values() for w in c})
    if ways:
        name_w = max(len("message"), *(len(k) for k in a.messages))
        lines += ["", f"{'message':<{name_w}}  " + "  ".join(f"{w:>12}" for w in ways)]
        lines += [f"{k:<{name_w}}  " + "  ".join(f"{c[w]:>12}" for w in ways) for k, c in a.messages.items()]
    if a.problem:
        lines.append(f"warning: {a.problem}")
    return "\n".join(lines)


def summary_json(a: LogAnalysis) -> dict[str, Any]:
    """The `replay --json` object of one log."""
    return {
        "log": a.path, "complete": a.complete, "problem": a.problem or None, "mission": a.mission or None,
        "sim_s": a.sim_s, "wall_s": a.wall_s,
        "track_samples": len(a.track.t) if a.track is not None else 0, "samples_without_fix": a.samples_without_fix,
        "distance_m": a.distance_m,
        "moving_s": a.moving_s, "pivoting_s": a.pivoting_s, "stopped_s": a.stopped_s, "turns": a.turns,
        "waypoints_reached": a.waypoints_reached,
        "uploads": [{"items": u.items, "seconds": u.seconds, "resent": u.resent, "accepted": u.accepted,
                     "answered": u.answered} for u in a.uploads],
        "plans": a.plans, "replans": a.replans, "planning_ms": a.planning_ms,
        "obstacle_reports": a.obstacle_reports, "min_clearance_m": a.min_clearance_m,
        "clearance_radius_m": a.clearance_radius_m, "clearance_violations": a.clearance_violations,
        "collision_spells": a.collision_spells, "clearance_events": a.clearance_events, "collisions": a.collisions,
        "links": [{"link": q.link, "sysid": q.sysid, "compid": q.compid, "received": q.received, "lost": q.lost,
                   "duplicates": q.duplicates, "loss": q.loss} for q in a.links],
        "messages": {k: dict(c) for k, c in a.messages.items()},
    }


_COLUMNS = [("sim s", lambda a: f"{a.sim_s:.1f}"), ("dist m", lambda a: f"{a.distance_m:.1f}"),
            ("moving s", lambda a: f"{a.moving_s:.1f}"), ("pivot s", lambda a: f"{a.pivoting_s:.1f}"),
            ("turns", lambda a: str(a.turns)), ("wp", lambda a: str(a.waypoints_reached)),
            ("uploads", lambda a: str(len(a.uploads))), ("replans", lambda a: str(a.replans)),
            ("plan ms", lambda a: f"{sum(a.planning_ms):.1f}"),
            ("clear m", lambda a: f"{a.min_clearance_m:.2f}" if a.min_clearance_m is not None else "-"),
            ("viol", lambda a: _count(a.clearance_violations)), ("in cell", lambda a: _count(a.collision_spells)),
            ("coll", lambda a: str(a.collisions)),
            ("loss %", lambda a: f"{100 * max((q.loss for q in a.links), default=0.0):.1f}")]


def _count(n: int | None) -> str:
    return "-" if n is None else str(n)


def comparison_table(analyses: list[LogAnalysis]) -> str:
    """One row per log (the worst link's loss), for `replay a.mcap b.mcap ...`."""
    rows = [[a.path + ("" if a.complete else " (cut)"), *(f(a) for _, f in _COLUMNS)] for a in analyses]
    return "\n".join(text_table(["log", *(h for h, _ in _COLUMNS)], rows))


def render_log_png(path: str | Path, a: LogAnalysis) -> None:
    """The map with planned routes (a shade per replan), driven track, discovered obstacles and collisions;
    beside it, speed and heading over vehicle time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.1, 1]})
    if a.grid is not None:
        blocked, res = a.grid
        h, w = blocked.shape
        ax.imshow(blocked, origin="lower", cmap="Greys", extent=(0, w * res, 0, h * res), vmin=0, vmax=1.4)
    if len(a.obstacles):
        ax.scatter(a.obstacles[:, 0], a.obstacles[:, 1], s=2, c="tab:red", alpha=0.3, label="lidar obstacles")
    cmap = plt.get_cmap("viridis")
    for i, r in enumerate(a.routes):
        ax.plot(r[:, 0], r[:, 1], "--", lw=1.2, color=cmap(i / max(len(a.routes) - 1, 1)),
                label="planned" if i == 0 else ("replans" if i == 1 else None))
    if a.track is not None:
        ax.plot(a.track.east, a.track.north, "-", lw=2, color="tab:blue", label="driven")
    if a.collision_points:
        c = np.array(a.collision_points)
        ax.scatter(c[:, 0], c[:, 1], marker="x", s=80, c="red", label="collision", zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(Path(a.path).name)
    if ax.get_legend_handles_labels()[1]:
        ax.legend(loc="best", fontsize=8)
    if a.track is not None:
        t = a.track.t - a.track.t[0]
        ax_t.plot(t, a.track.speed, color="tab:blue")
        ax_t.set_ylabel("speed (m/s)", color="tab:blue")
        ax_h = ax_t.twinx()
        heading = a.track.heading.copy()
        heading[1:][np.abs(np.diff(heading)) > 180.0] = np.nan  # no vertical line where it wraps past north
        ax_h.plot(t, heading, color="tab:orange", lw=1)
        ax_h.set_ylabel("heading (deg)", color="tab:orange")
        ax_h.set_ylim(0, 360)
    ax_t.set_xlabel("vehicle time (s)")
    ax_t.set_title("speed and heading")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
