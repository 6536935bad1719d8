"""Moving AI benchmark scenarios: astar 8-connected lengths equal the published optimum."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import MOVINGAI

from rover_planner.mission.map_files import load_movingai
from rover_planner.planning.amended_astar import amended_astar
from rover_planner.planning.astar import astar

MAPS = sorted(p.name for p in (MOVINGAI / "maps").glob("*.map")) if (MOVINGAI / "maps").is_dir() else ["absent"]


def rounding(text: str) -> float:
    """Half a unit in the last digit the file wrote (files keep 5-8 decimals or 6 digits).

    The generators also summed a slightly short sqrt(2), worth up to ~1e-9 of the length.
    """
    decimals = len(text.partition(".")[2])
    return 0.5 * 10.0**-decimals + 1e-9 * float(text)


def sample_scenarios(scen: Path, n: int) -> list[tuple[int, int, int, int, float, float]]:
    """n scenarios spread over the file, the longest (last bucket) included, with their rounding."""
    rows = [line.split("\t") for line in scen.read_text().splitlines()[1:] if line.strip()]
    picks = np.unique(np.linspace(0, len(rows) - 1, n).round().astype(int))
    return [
        (int(r[4]), int(r[5]), int(r[6]), int(r[7]), float(r[8]), rounding(r[8].strip()))
        for r in (rows[i] for i in picks)
    ]


@pytest.mark.parametrize("name", MAPS)
def test_astar_8c_matches_optimal_length(movingai_dir: Path, name: str) -> None:
    blocked = load_movingai(movingai_dir / "maps" / name)
    h = blocked.shape[0]
    for sx, sy, gx, gy, optimal, tol in sample_scenarios(movingai_dir / "scen" / f"{name}.scen", 12):
        # Moving AI rows count from the top; ours from the bottom.
        result = astar(blocked, (sx, h - 1 - sy), (gx, h - 1 - gy), connectivity=8)
        assert result is not None, f"{name}: no route for ({sx},{sy})->({gx},{gy})"
        assert abs(result.cost - optimal) <= tol, f"{name} ({sx},{sy})->({gx},{gy}): {result.cost} vs {optimal}"


@pytest.mark.parametrize("name", MAPS[:3])
def test_amended_without_turn_cost_is_shortest(movingai_dir: Path, name: str) -> None:
    blocked = load_movingai(movingai_dir / "maps" / name)
    h = blocked.shape[0]
    for sx, sy, gx, gy, optimal, tol in sample_scenarios(movingai_dir / "scen" / f"{name}.scen", 4):
        result = amended_astar(blocked, (sx, h - 1 - sy), (gx, h - 1 - gy), connectivity=8, turn_cost=0.0)
        assert result is not None
        assert abs(result.cost - optimal) <= tol
