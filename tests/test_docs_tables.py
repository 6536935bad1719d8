"""The tables docs/paper.md says a command generated are what that command gives now.

Every block opened by `<!-- generated: rover-planner compare ... --md FILE -->` is run again (the drives are
lock-stepped, so every figure reproduces) and its table compared with the page's, row by row, but for the
columns that time the planner in wall-clock milliseconds. A table left from an earlier commit fails here.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PAGE = REPO / "docs" / "paper.md"
BLOCK = re.compile(r"<!-- generated: rover-planner (compare [^>]*?) --md FILE -->\n(.*?)<!-- end -->", re.S)
WALL_CLOCK = {"plan ms", "replan ms"}


def table(text: str) -> list[dict[str, str]]:
    """The first Markdown table in `text`, as rows of {column: cell}, without the wall-clock columns."""
    lines = [line for line in text.splitlines() if line.startswith("|")]
    heads = [h.strip() for h in lines[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    return [{h: c for h, c in zip(heads, row, strict=True) if h not in WALL_CLOCK} for row in rows]


BLOCKS = BLOCK.findall(PAGE.read_text())


def test_the_page_has_generated_tables():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize(("command", "shown"), BLOCKS, ids=[c.split(" --")[1] for c, _ in BLOCKS])
def test_a_generated_table_is_what_its_command_gives(command, shown, tmp_path):
    out = tmp_path / "table.md"
    done = subprocess.run([sys.executable, "-m", "rover_planner", *command.split(), "--md", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert table(out.read_text()) == table(shown)
