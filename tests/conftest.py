"""Shared fixtures: where the repository, its missions and the shared benchmark data are."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# `HYPOTHESIS_PROFILE=thorough pytest` runs the property tests 20x longer.
settings.register_profile("default", max_examples=300, deadline=None)
settings.register_profile("thorough", max_examples=6000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
SHARED = Path(os.environ.get("ROVER_PLANNER_SHARED", REPO.parent / "shared"))
MOVINGAI = SHARED / "benchmarks" / "movingai"


def process_state(pid: int) -> tuple[str, int] | None:
    """A process's state letter and parent pid (/proc/PID/stat), None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return fields[0], int(fields[1])


def is_running(pid: int) -> bool:
    """Whether the process exists and has not exited (a zombie has)."""
    state = process_state(pid)
    return state is not None and state[0] != "Z"


@pytest.fixture
def movingai_dir() -> Path:
    if not (MOVINGAI / "maps").is_dir():
        pytest.skip(f"Moving AI benchmarks not found at {MOVINGAI} (set ROVER_PLANNER_SHARED)")
    return MOVINGAI
