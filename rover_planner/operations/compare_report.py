"""`compare` results shown: the table (text or Markdown), the amended/astar ratios and verdict, JSON, the bar chart.

Example:
    >>> from rover_planner.operations.compare import CompareRow
    >>> rows = [CompareRow("s1", "astar", plan_ms=1.0, turns=4, travel_s=20.0, goal=True),
    ...         CompareRow("s1", "amended", plan_ms=2.0, turns=2, travel_s=15.0, goal=True)]
    >>> ratios(rows)
    [('s1', 2.0, 0.75)]
"""

from __future__ import annotations

import statistics
from dataclasses import asdict
from pathlib import Path
from typing import Any

from rover_planner.common.text_table import text_table
from rover_planner.operations.compare import CompareRow

_COLUMNS = [
    ("mission", lambda r: r.mission), ("algorithm", lambda r: r.algorithm),
    ("plan ms", lambda r: _num(r.plan_ms, 2)), ("expanded", lambda r: _num(r.expanded, 0)),
    ("length m", lambda r: _num(r.length_m, 1)), ("turns", lambda r: _num(r.turns, 0)),
    ("heading change deg", lambda r: _num(r.heading_change_deg, 0)),
    ("predicted s", lambda r: _num(r.predicted_s, 1)), ("travel s", lambda r: _num(r.travel_s, 1)),
    ("travel/predicted", lambda r: _num(r.travel_vs_predicted, 2)), ("pivoting s", lambda r: _num(r.pivot_s, 1)),
    ("driven m", lambda r: _num(r.driven_m, 1)), ("turns driven", lambda r: _num(r.driven_turns, 0)),
    ("replans", lambda r: str(r.replans)), ("replan ms", lambda r: _num(r.replan_ms, 1)),
    ("collisions", lambda r: str(r.collisions)), ("violations", lambda r: _num(r.violations, 0)),
    ("goal", lambda r: "yes" if r.goal else "no"),
]


def _num(value: float | int | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def ratios(rows: list[CompareRow]) -> list[tuple[str, float | None, float | None]]:
    """Per mission: amended/astar planning time and travel time (None where either is missing)."""
    out = []
    for mission in dict.fromkeys(r.mission for r in rows):
        by = {r.algorithm: r for r in rows if r.mission == mission}
        a, b = by.get("amended"), by.get("astar")
        if a is None or b is None:
            continue
        plan = a.plan_ms / b.plan_ms if a.plan_ms and b.plan_ms else None
        travel = a.travel_s / b.travel_s if a.goal and b.goal and a.travel_s and b.travel_s else None
        out.append((mission, plan, travel))
    return out


SAME = 0.02  # travel times within 2% are "the same": the simulator's 20 ms steps and the wall-time link


def verdict(rows: list[CompareRow]) -> str:
    """One line: what amended did to travel time, turns and planning time against astar."""
    rs = ratios(rows)
    travel = [t for _, _, t in rs if t is not None]
    plan = [p for _, p, _ in rs if p is not None]
    if not travel:
        return "verdict: no mission where both amended and astar reached the goal"
    by = {(r.mission, r.algorithm): r for r in rows}
    fewer = sum(1 for m, _, _ in rs if (by[m, "amended"].driven_turns or 0) <= (by[m, "astar"].driven_turns or 0))
    faster = sum(t < 1 - SAME for t in travel)
    slower = sum(t > 1 + SAME for t in travel)
    planning = f"; its planning took {statistics.median(plan):.2f}x astar's (median)" if plan else ""
    return (f"verdict: amended drove faster than astar on {faster} of {len(travel)} missions, as fast on "
            f"{len(travel) - faster - slower}, slower on {slower} (travel time {min(travel):.2f}-{max(travel):.2f}x, "
            f"median {statistics.median(travel):.2f}x), with no more turns driven on {fewer}/{len(rs)}{planning}")


def table(rows: list[CompareRow], markdown: bool = False) -> str:
    """The rows, the ratios and the verdict, as an aligned text table or as Markdown."""
    cells = [[f(r) for _, f in _COLUMNS] for r in rows]
    heads = [h for h, _ in _COLUMNS]
    if markdown:
        lines = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
    else:
        lines = text_table(heads, cells, left=2)
    failures = [f"{r.mission} {r.algorithm}: {r.error}" for r in rows if r.error]
    rs = ratios(rows)
    if rs:
        lines += ["", "amended / astar: " + "; ".join(
            f"{m} planning {_num(p, 2)}x, travel {_num(t, 2)}x" for m, p, t in rs), verdict(rows)]
    if failures:
        lines += ["", *(f"- {f}" if markdown else f for f in failures)]
    return "\n".join(lines)


def compare_json(rows: list[CompareRow]) -> dict[str, Any]:
    return {"rows": [asdict(r) | {"travel_vs_predicted": r.travel_vs_predicted} for r in rows],
            "ratios": [{"mission": m, "planning": p, "travel": t} for m, p, t in ratios(rows)],
            "verdict": verdict(rows)}


def render_compare_png(path: str | Path, rows: list[CompareRow]) -> None:
    """Grouped bars: travel time and turns driven per mission, one bar per algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    missions = list(dict.fromkeys(r.mission for r in rows))
    algorithms = list(dict.fromkeys(r.algorithm for r in rows))
    by = {(r.mission, r.algorithm): r for r in rows}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    width = 0.8 / len(algorithms)
    x = np.arange(len(missions))
    for ax, (label, value) in zip(axes, (("travel time (s, simulated)", lambda r: r.travel_s),
                                         ("turns driven", lambda r: r.driven_turns)), strict=True):
        for i, algorithm in enumerate(algorithms):
            vals = [value(by[m, algorithm]) if (m, algorithm) in by else None for m in missions]
            bars = ax.bar(x + (i - (len(algorithms) - 1) / 2) * width, [v or 0 for v in vals], width,
                          label=algorithm)
            for bar, m in zip(bars, missions, strict=True):
                r = by.get((m, algorithm))
                if r is not None and not r.goal:
                    ax.annotate("no goal", (bar.get_x() + bar.get_width() / 2, bar.get_height()), ha="center",
                                va="bottom", fontsize=7, color="red")
        ax.set_xticks(x, missions)
        ax.set_title(label)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
