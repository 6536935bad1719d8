"""`sweep report`: the results as per-axis tables (text and Markdown) and a PNG, each figure a DuckDB query.

Per algorithm over every case, then per value of each axis that varies (mission, known, turn cost, ...)
and algorithm: cases, failed (rows with an error, left out of the rest), goal rate, cases with a collision,
travel time's median and 10th-90th percentiles over the drives that reached the goal, and the travel time
over the baseline algorithm's on the same case (same world, settings and seed: `pair_id`), its median
and 10th-90th percentiles over the pairs where both reached the goal.

Example:
    >>> _pct([0.5, 1.0, 2.0])
    '1.00 (0.50-2.00)'
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rover_planner.common.text_table import text_table
from rover_planner.operations.sweep_results import ResultsDir
from rover_planner.operations.sweep_sql import connect

# The axes a report breaks the cases down by (algorithm is in every table).
AXES = ("mission", "known", "turn_cost", "connectivity", "heuristic", "loss", "latency_ms", "seed")

_GROUPED = """
WITH base AS (
    SELECT pair_id, travel_s AS base_travel FROM cases WHERE algorithm = $baseline AND goal AND error = ''),
c AS (SELECT cases.*, travel_s / base_travel AS ratio FROM cases LEFT JOIN base USING (pair_id))
SELECT {keys}, count(*) AS cases, count(*) FILTER (WHERE error <> '') AS failed,
    avg(goal::INT) FILTER (WHERE error = '') AS goal_rate,
    count(*) FILTER (WHERE error = '' AND collisions > 0) AS collided,
    quantile_cont(travel_s, [0.1, 0.5, 0.9]) FILTER (WHERE goal AND error = '') AS travel,
    quantile_cont(ratio, [0.1, 0.5, 0.9]) FILTER (WHERE goal AND error = '' AND ratio IS NOT NULL) AS ratio,
    count(ratio) FILTER (WHERE goal AND error = '') AS pairs,
    median(driven_turns) FILTER (WHERE goal AND error = '') AS turns,
    median(plan_ms) FILTER (WHERE error = '') AS plan_ms,
    min(case_index) AS first
FROM c GROUP BY {keys} ORDER BY first
"""


@dataclass
class Report:
    plain: str
    markdown: str


def _pct(q: list[float] | None, digits: int = 2) -> str:
    """A (p10, median, p90) triple as `median (p10-p90)`."""
    if not q or q[1] is None:
        return "-"
    return f"{q[1]:.{digits}f} ({q[0]:.{digits}f}-{q[2]:.{digits}f})"


def _num(v: Any, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def varying_axes(con: Any) -> list[str]:
    """The axes with more than one value among the cases."""
    counts = con.execute("SELECT " + ", ".join(f"count(DISTINCT {a})" for a in AXES) + " FROM cases").fetchone()
    return [a for a, n in zip(AXES, counts, strict=True) if n > 1]


def grouped(con: Any, keys: list[str], baseline: str) -> tuple[list[str], list[list[str]]]:
    """The table by `keys` (axes, then algorithm): its heads and formatted rows."""
    cur = con.execute(_GROUPED.format(keys=", ".join(keys)), {"baseline": baseline})
    names = [d[0] for d in cur.description]
    heads = [*keys, "cases", "failed", "goal %", "collided", "travel s median (p10-p90)",
             f"travel / {baseline} median (p10-p90)", "pairs", "turns driven", "plan ms"]
    rows = []
    for values in cur.fetchall():
        r = dict(zip(names, values, strict=True))
        rows.append([*(str(r[k]) for k in keys), str(r["cases"]), str(r["failed"]),
                     _num(None if r["goal_rate"] is None else 100 * r["goal_rate"], ".0f"), str(r["collided"]),
                     _pct(r["travel"], 1), _pct(r["ratio"]), str(r["pairs"]), _num(r["turns"], ".0f"),
                     _num(r["plan_ms"], ".2f")])
    return heads, rows


def report(results: ResultsDir, baseline: str = "astar") -> Report:
    """Every table of the report, as aligned text and as Markdown."""
    con = connect({"cases": results.cases})
    total, failed, sweeps = con.execute(
        "SELECT count(*), count(*) FILTER (WHERE error <> ''), string_agg(DISTINCT sweep, ', ') FROM cases").fetchone()
    head = f"sweep {sweeps}: {total} cases, {failed} failed (baseline for ratios: {baseline})"
    plain, md = [head], [head]
    for keys in [["algorithm"], *([a, "algorithm"] for a in varying_axes(con) if a != "algorithm")]:
        heads, rows = grouped(con, keys, baseline)
        title = "by " + " and ".join(keys)
        plain += ["", title, *text_table(heads, rows, left=len(keys))]
        md += ["", f"**{title}**", "", "| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|",
               *("| " + " | ".join(r) + " |" for r in rows)]
    errors = con.execute("SELECT error, count(*) AS n FROM cases WHERE error <> '' GROUP BY error "
                         "ORDER BY n DESC LIMIT 5").fetchall()
    if errors:
        lines = [f"{n} x {e}" for e, n in errors]
        plain += ["", "errors (most common first):", *lines]
        md += ["", "errors (most common first):", "", *(f"- {x}" for x in lines)]
    return Report("\n".join(plain), "\n".join(md))


def render_report_png(path: str | Path, results: ResultsDir, baseline: str = "astar") -> None:
    """Travel time's spread per algorithm (box plots, goal reached), by the first axis that varies, and the
    goal rate beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    con = connect({"cases": results.cases})
    axis = next((a for a in varying_axes(con) if a != "algorithm"), None)
    key = axis or "'all'"
    rows = con.execute(f"SELECT {key}::VARCHAR AS g, algorithm, list(travel_s) FILTER (WHERE goal AND error = ''), "
                       f"avg(goal::INT) FILTER (WHERE error = ''), min(case_index) AS first FROM cases "
                       f"GROUP BY g, algorithm ORDER BY first").fetchall()
    groups = list(dict.fromkeys(r[0] for r in rows))
    algorithms = list(dict.fromkeys(r[1] for r in rows))
    by = {(r[0], r[1]): r for r in rows}
    fig, (ax, ax_goal) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [2, 1]})
    width = 0.8 / len(algorithms)
    x = np.arange(len(groups))
    colours = plt.get_cmap("tab10")
    for i, algorithm in enumerate(algorithms):
        offset = (i - (len(algorithms) - 1) / 2) * width
        data = [(by.get((g, algorithm)) or (None, None, None))[2] or [] for g in groups]
        present = [j for j, d in enumerate(data) if d]
        if present:
            bp = ax.boxplot([data[j] for j in present], positions=x[present] + offset, widths=width * 0.9,
                            patch_artist=True, showfliers=True, whis=(10, 90), manage_ticks=False)
            for box in bp["boxes"]:
                box.set_facecolor(colours(i))
                box.set_alpha(0.6)
        ax.plot([], [], "s", color=colours(i), label=algorithm)
        rates = [100 * ((by.get((g, algorithm)) or (None,) * 4)[3] or 0) for g in groups]
        ax_goal.bar(x + offset, rates, width, color=colours(i), label=algorithm)
    for a in (ax, ax_goal):
        a.set_xticks(x, groups, rotation=15 if len(groups) > 4 else 0)
        a.set_xlabel(axis or "")
    ax.set_ylabel("travel time (s, simulated)")
    ax.set_title("travel time, goal reached (box: quartiles; whiskers: 10th-90th percentile)", fontsize=9)
    ax.legend(fontsize=8)
    ax_goal.set_ylabel("goal reached (%)")
    ax_goal.set_ylim(0, 105)
    ax_goal.set_title("goal rate", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
