"""Pictures of a plan: the map, the rover's clearance, start, goals and routes, as PNG.

Example:
    >>> from rover_planner.mission.schema import parse_mission
    >>> from rover_planner.mission.plan import plan_mission
    >>> m = parse_mission("origin: {lat: 52, lon: 4}\\nmap: {size: [6, 4], resolution: 1}\\n"
    ...                   "start: [0, 0]\\ngoal: [5, 3]", "m.yaml")
    >>> import tempfile, os; path = os.path.join(tempfile.mkdtemp(), "r.png")
    >>> render_png(path, m, [plan_mission(m)])
    >>> open(path, "rb").read(4) == b"\\x89PNG"
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on a rover's companion computer or in CI

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from rover_planner.common.errors import InputError
from rover_planner.mission.plan import Plan
from rover_planner.mission.schema import Mission
from rover_planner.planning.fleet import FleetPlan
from rover_planner.planning.planner import planning_grid

_ROUTE_COLOURS = {"amended": "tab:blue", "astar": "tab:orange", "paper": "tab:purple"}


def render_png(path: str | Path, mission: Mission, plans: Sequence[Plan]) -> None:
    """Draw `mission`'s map with each plan's route (several overlay for comparison) into `path`."""
    fig, ax = _map_figure(mission)
    for plan in plans:
        c = _ROUTE_COLOURS.get(plan.algorithm, "tab:green")
        m = plan.metrics
        ax.plot(plan.cells[:, 0], plan.cells[:, 1], "-", color=c, lw=2,
                label=f"{plan.algorithm}: {m.length_m:.1f} m, {m.turns} turns")
        wp = np.array([(w.x, w.y) for w in plan.waypoints])
        ax.plot(wp[:, 0], wp[:, 1], "o", color=c, ms=5)
    ax.plot(*mission.start, "s", color="tab:green", ms=10, label="start")
    goals = np.array(mission.goals)
    ax.plot(goals[:, 0], goals[:, 1], "*", color="tab:red", ms=14, label="goal")
    _save(fig, ax, path)


def render_fleet_png(path: str | Path, mission: Mission, fleet: FleetPlan) -> None:
    """Draw a fleet mission's map with every rover's route, start (square) and goals (stars), a colour each."""
    fig, ax = _map_figure(mission)
    for i, (rover, route) in enumerate(zip(mission.fleet, fleet.routes, strict=True)):
        c = f"C{i % 10}"
        # Wider under narrower, so that a stretch two rovers share shows both.
        ax.plot(route.cells[:, 0], route.cells[:, 1], "-", color=c, lw=max(1.5, 5.0 - 1.5 * i),
                label=f"{rover.name}: {route.travel_s:.1f} s ({route.waits_s:.1f} s waiting)")
        ax.plot(*rover.start, "s", color=c, ms=9)
        goals = np.array(rover.goals)
        ax.plot(goals[:, 0], goals[:, 1], "*", color=c, ms=13)
    _save(fig, ax, path)


def _map_figure(mission: Mission) -> tuple[plt.Figure, plt.Axes]:
    """A figure of the map: free, the (first) rover's clearance, known obstacles, obstacles only the world has."""
    grid = mission.grid
    inflated = planning_grid(grid, mission.vehicle.radius_m)
    # 0 free, 1 clearance (inflation), 2 known obstacle, 3 obstacle only the world has.
    layer = np.where(inflated, 1, 0)
    layer[mission.world.blocked & ~grid.blocked] = 3
    layer[grid.blocked] = 2
    cmap = ListedColormap(["white", "#d9d9d9", "#404040", "#e8a0a0"])
    size = min(12.0, max(4.0, grid.width / 12))
    fig, ax = plt.subplots(figsize=(size, size * grid.height / grid.width + 0.8))
    ax.imshow(layer, origin="lower", cmap=cmap, vmin=0, vmax=3, interpolation="nearest",
              extent=(-0.5, grid.width - 0.5, -0.5, grid.height - 0.5))
    ax.set_title(f"{mission.name} ({grid.width}x{grid.height} cells of {grid.resolution} m)")
    ax.set_xlabel("x (cells, east)")
    ax.set_ylabel("y (cells, north)")
    return fig, ax


def _save(fig: plt.Figure, ax: plt.Axes, path: str | Path) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)  # clear of the axis label
    try:
        fig.savefig(path, dpi=100, bbox_inches="tight")
    except OSError as e:
        raise InputError(str(path), "--png", "", f"cannot write image: {e.strerror or e}") from None
    finally:
        plt.close(fig)
