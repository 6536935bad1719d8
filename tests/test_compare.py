"""`rover-planner compare` on the paper's three setups: every row complete, the structural facts true."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import MISSIONS

from rover_planner.telemetry.log_reader import LogReader

PAPER = [str(MISSIONS / f"paper_setup{i}.yaml") for i in (1, 2, 3)]
FIELDS = ("plan_ms", "expanded", "length_m", "turns", "heading_change_deg", "travel_s", "pivot_s", "driven_m",
          "driven_turns")


def _compare(*args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_planner", "compare", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def unknown(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    r = _compare(*PAPER, "--known", "none", "--repeats", "3", "--json", "--md",
                 str(d / "table.md"), "--png", str(d / "bars.png"), "--logs", str(d / "logs"))
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), d


def test_every_row_is_complete_and_structurally_right(unknown):
    out, _ = unknown
    rows = {(r["mission"], r["algorithm"]): r for r in out["rows"]}
    assert len(rows) == 9
    for setup in ("paper_setup1", "paper_setup2", "paper_setup3"):
        astar, amended, paper = (rows[setup, a] for a in ("astar", "amended", "paper"))
        for r in (astar, amended):
            assert r["goal"] and not r["error"] and r["collisions"] == 0
            assert all(r[f] is not None for f in FIELDS), r
            assert r["travel_s"] > 0 and r["driven_m"] > 0
        # Amended's cost is length + turns x turn cost on the same map, and astar's route is shortest:
        # amended cannot plan more turns.
        assert amended["turns"] <= astar["turns"]
        # The literal quadrant method either reaches the goal or says why it stopped; never a collision.
        assert paper["collisions"] == 0 and (paper["goal"] or "dead-ended" in paper["error"])
    assert {r["mission"] for r in out["ratios"]} == {"paper_setup1", "paper_setup2", "paper_setup3"}
    assert all(r["planning"] > 0 and r["travel"] > 0 for r in out["ratios"])
    assert out["verdict"].startswith("verdict: amended drove faster than astar on ")


def test_markdown_png_and_logs(unknown):
    _, d = unknown
    md = (d / "table.md").read_text().splitlines()
    assert md[0].startswith("| mission | algorithm | plan ms |")
    assert len([x for x in md if x.startswith("| paper")]) == 9
    assert any(line.startswith("amended / astar:") for line in md) and any(x.startswith("verdict:") for x in md)
    assert (d / "bars.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((d / "logs").glob("paper_setup*-*.mcap"))) == 9


def test_with_the_true_world_known_nothing_is_replanned(tmp_path):
    r = _compare(PAPER[1], "--known", "full", "--algorithms", "astar,amended", "--repeats", "1", "--json",
                 "--logs", str(tmp_path))
    assert r.returncode == 0, r.stderr
    for row in json.loads(r.stdout)["rows"]:
        assert row["goal"] and row["replans"] == 0 and row["collisions"] == 0
        # The drive plans from the way the rover faces (the table's first plan leaves that rotation free).
        plans = [json.loads(m.data) for ch, m in LogReader(tmp_path / f"paper_setup2-{row['algorithm']}.mcap")
                 .messages() if ch.topic == "/planner/events" and json.loads(m.data)["kind"] == "plan"]
        assert len(plans) == 1 and row["driven_m"] == pytest.approx(plans[0]["length_m"], abs=0.3)
        # With nothing to discover, the drive takes the (simulated) time its plan predicted, to 5%.
        assert row["predicted_s"] == pytest.approx(plans[0]["predicted_travel_s"])
        assert 0.95 <= row["travel_vs_predicted"] <= 1.05, row


@pytest.mark.parametrize("args, message", [(["--algorithms", "astar,dijkstra"], "--algorithms"),
                                           (["--png", "x.txt"], "must name a .png file"),
                                           (["--md", "/no/such/dir/t.md"], "its folder does not exist")])
def test_bad_options_are_one_line_errors(args, message):
    r = _compare(PAPER[0], *args, timeout=60)
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1
