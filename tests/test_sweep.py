"""`rover-planner sweep`: the same rows on the process pool and on Ray, errors as rows, resuming, the report,
and rows that say what `compare` says of the same drive.

Real drives: each case starts the bundled simulator (lock-stepped, UDP on 127.0.0.1) and the rows go to
real Parquet files. Nothing asserts how fast anything ran.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import MISSIONS, is_running, process_state

from rover_planner.operations.sweep import run_sweep
from rover_planner.operations.sweep_case import COLUMNS, WALL_COLUMNS
from rover_planner.operations.sweep_results import ResultsDir, read_rows
from rover_planner.operations.sweep_spec import load_spec

# A generated world x 3 algorithms x 2 turn costs x a clean and a 10%-lossy link: 12 lock-stepped drives.
SPEC12 = f"""
name: twelve
missions:
  - generate: {{base: {MISSIONS / "paper_setup3.yaml"}, worlds: 1, obstacles: 2,
                shapes: [{{rect: [1, 2]}}, {{segment: 2}}], seed: 5}}
algorithms: [astar, amended, paper]
known: none
planner: {{turn_cost: [auto, 1.0]}}
link: {{loss: [0.0, 0.1]}}
timeout_s: 120
"""


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_planner", *args], capture_output=True, text=True,
                          timeout=timeout)


def _rows(results: Path) -> dict[str, dict]:
    return {r["case_id"]: r for r in read_rows(results / "cases")}


def _same_but_wall(a: dict) -> dict:
    return {k: v for k, v in a.items() if k not in WALL_COLUMNS}


@pytest.fixture(scope="module")
def pool_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "twelve.yaml").write_text(SPEC12)
    r = _cli("sweep", str(d / "twelve.yaml"), "--out", str(d / "pool"), "--workers", "2", "--logs")
    assert r.returncode == 0, r.stderr
    return d, r


def test_every_case_is_a_row_with_its_figures(pool_run):
    d, r = pool_run
    rows = _rows(d / "pool")
    assert len(rows) == 12 and "ran 12 cases" in r.stderr and "0 failed" in r.stderr
    assert {(x["loss"], x["algorithm"], x["turn_cost"]) for x in rows.values()} == {
        (loss, a, tc) for loss in (0.0, 0.1) for a in ("astar", "amended", "paper") for tc in ("auto", "1")}
    for x in rows.values():
        assert x["error"] == "" and x["hidden"] == 2 and x["known"] == "none"
        assert x["travel_s"] > 0 and x["uploads"] >= 1 and x["wall_s"] > 0
        assert x["goal"] or x["plan_error"], x  # a drive that did not reach the goal says why
    # astar and amended always find a way in a generated world (it keeps the goal reachable).
    assert all(x["goal"] for x in rows.values() if x["algorithm"] != "paper")
    assert all((x["link_loss"] > 0) == (x["loss"] > 0) for x in rows.values())
    assert len(list((d / "pool" / "logs").glob("*.mcap"))) == 12
    assert sorted(p.name for p in (d / "pool" / "worlds").iterdir()) == ["paper_setup3-0.yaml"]


def test_ray_gives_the_same_rows_as_the_process_pool(pool_run):
    ray = pytest.importorskip("ray")
    from rover_planner.operations.sweep_executor import RayExecutor

    d, _ = pool_run
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        s = run_sweep(load_spec(d / "twelve.yaml"), d / "ray", RayExecutor())
    finally:
        ray.shutdown()
    assert (s.ran, s.failed) == (12, 0)
    pool, on_ray = _rows(d / "pool"), _rows(d / "ray")
    assert pool.keys() == on_ray.keys()
    for case_id in pool:
        assert _same_but_wall(on_ray[case_id]) == _same_but_wall(pool[case_id]), case_id


def test_a_row_says_what_compare_says_of_the_same_drive(pool_run):
    d, _ = pool_run
    row = next(x for x in _rows(d / "pool").values() if x["loss"] == 0 and x["algorithm"] == "amended"
               and x["turn_cost"] == "auto")
    r = _cli("compare", str(d / "pool" / "worlds" / "paper_setup3-0.yaml"), "--algorithms", "amended", "--known",
             "none", "--repeats", "1", "--json")
    assert r.returncode == 0, r.stderr
    (c,) = json.loads(r.stdout)["rows"]
    for k in ("goal", "travel_s", "pivot_s", "driven_m", "driven_turns", "replans", "collisions", "violations",
              "predicted_s", "expanded", "length_m", "turns", "heading_change_deg"):
        assert row[k] == c[k], k


def test_logs_index_gives_what_replay_json_gives(pool_run, tmp_path):
    d, _ = pool_run
    logs = sorted((d / "pool" / "logs").glob("*.mcap"))
    out = tmp_path / "logs.parquet"
    r = _cli("logs", "index", str(d / "pool" / "logs"), "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    index = {Path(x["path"]).name: x for x in read_rows(out)}
    replay = _cli("replay", *map(str, logs), "--json")
    assert replay.returncode == 0, replay.stderr
    for j in json.loads(replay.stdout):
        x = index[Path(j["log"]).name]
        assert x["error"] == "" and x["vehicle_sysid"] in (1, None) and x["started"] is not None
        assert x["mission_name"] == "paper_setup3" and x["command"] == "sweep"
        for k in ("complete", "sim_s", "distance_m", "pivoting_s", "turns", "replans", "min_clearance_m",
                  "collisions", "clearance_violations", "waypoints_reached"):
            assert x[k] == j[k], k
        assert x["uploads"] == len(j["uploads"]) and x["upload_resent"] == sum(u["resent"] for u in j["uploads"])
        assert x["planning_ms"] == pytest.approx(sum(j["planning_ms"]))
        assert x["link_loss"] == max((q["loss"] for q in j["links"]), default=0.0)
    assert any(x["vehicle_sysid"] == 1 for x in index.values())  # from AUTOPILOT_VERSION (which a loss may drop)
    q = _cli("logs", "query", str(out), "--sql", "SELECT count(*) AS n, sum(collisions) AS c FROM logs", "--format",
             "json")
    assert q.returncode == 0, q.stderr
    assert json.loads(q.stdout) == [{"n": 12, "c": sum(x["collisions"] for x in index.values())}]


def test_report_tables_png_and_sql(pool_run, tmp_path):
    d, _ = pool_run
    r = _cli("sweep", "report", str(d / "pool"), "--png", str(tmp_path / "r.png"), "--md", str(tmp_path / "r.md"))
    assert r.returncode == 0, r.stderr
    assert "twelve: 12 cases, 0 failed" in r.stdout and "by turn_cost and algorithm" in r.stdout
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| algorithm | cases | failed | goal % |" in (tmp_path / "r.md").read_text()
    q = _cli("sweep", "report", str(d / "pool"), "--sql",
             "SELECT algorithm, count(*) AS n FROM cases GROUP BY algorithm ORDER BY algorithm", "--format", "csv")
    assert q.returncode == 0, q.stderr
    assert q.stdout.splitlines() == ["algorithm,n", "amended,4", "astar,4", "paper,4"]
    bad = _cli("sweep", "report", str(d / "pool"), "--sql", "SELECT nope FROM cases")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "nope" in bad.stderr


PLAN_ONLY = f"""
missions: [{MISSIONS / "paper_setup1.yaml"}, {MISSIONS / "paper_setup2.yaml"}]
algorithms: [astar, amended]
planner: {{connectivity: [4, 8], heuristic: [auto, manhattan]}}
plan_only: true
"""


def test_a_case_that_raises_is_a_row_with_its_error_and_a_resumed_sweep_runs_only_the_missing(tmp_path):
    spec = tmp_path / "plans.yaml"
    spec.write_text(PLAN_ONLY)
    out = tmp_path / "out"
    r = _cli("sweep", str(spec), "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert len(rows) == 16 and "ran 16 cases" in r.stderr and "4 failed" in r.stderr
    for x in rows.values():
        if x["connectivity"] == 8 and x["heuristic"] == "manhattan":  # the mission schema refuses it
            assert x["error"].startswith("MissionError: ") and "over-estimates on 8-connected grids" in x["error"]
            assert x["length_m"] is None and x["goal"] is None
        else:
            assert x["error"] == "" and x["length_m"] > 0 and x["goal"] is None  # planned, not driven
    # Remove three rows (one of them failed): a rerun runs those three and nothing else.
    gone = sorted(rows)[:3]
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir() if p.stem not in gone}
    for case_id in gone:
        (out / "cases" / f"{case_id}.parquet").unlink()
    r = _cli("sweep", str(spec), "--out", str(out), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert "13 already in" in r.stderr and "ran 3 cases" in r.stderr and "13 skipped" in r.stderr
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir() if p.stem not in gone} == kept
    again = _rows(out)
    assert again.keys() == rows.keys()
    assert all(_same_but_wall(again[i]) == _same_but_wall(rows[i]) for i in gone)
    # --retry-failed runs the four failed cases again, and only them.
    r = _cli("sweep", str(spec), "--out", str(out), "--workers", "1", "--retry-failed")
    assert r.returncode == 0 and "ran 4 cases" in r.stderr and "4 failed" in r.stderr, r.stderr


def test_rows_follow_the_column_list(tmp_path):
    (tmp_path / "s.yaml").write_text(f"missions: [{MISSIONS / 'paper_setup3.yaml'}]\nplan_only: true\n")
    run_sweep(load_spec(tmp_path / "s.yaml"), tmp_path / "o", _pool(1))
    import pyarrow.parquet as pq

    assert pq.read_schema(next((tmp_path / "o" / "cases").glob("*.parquet"))).names == [n for n, _ in COLUMNS]
    assert ResultsDir(tmp_path / "o").done() == {load_spec(tmp_path / "s.yaml").cases[0].case_id}


def _pool(n: int):
    from rover_planner.operations.sweep_executor import PoolExecutor

    return PoolExecutor(n)


@pytest.mark.parametrize("text, message", [
    ("", "the file is empty"),
    ("missions: []", "missions = []: is required"),
    ("missions: [no-such.yaml]", "mission file not found"),
    ("missions: [{M}]\nalgorithms: [astar, dijkstra]", "algorithms = 'dijkstra': must be one of amended, astar"),
    ("missions: [{M}]\nknown: [full]", "known = 'full': must be one of map, none, world"),
    ("missions: [{M}]\nlink: {{loss: [1.5]}}", "link.loss = 1.5: must be from 0 to 1"),
    ("missions: [{M}]\nlink: {{jitter: 3}}", "link.jitter = 3: unknown field"),
    ("missions: [{M}]\nplanner: {{connectivity: 6}}", "planner.connectivity = 6: must be 4 or 8"),
    ("missions: [{M}]\nseeds: [1, 1]", "seeds = [1, 1]: names a value twice"),
    ("missions: [{M}]\nworkers: 3", "workers = 3: unknown field"),
    ("missions: [{{generate: {{base: {M}, shapes: [{{star: 3}}]}}}}]", "missions[0].generate.shapes[0]"),
    ("missions: [{{generate: {{base: {M}, obstacles: 90, shapes: [{{rect: [3, 3]}}]}}}}]", "no room for hidden"),
    ("missions: [{M}\n  algorithms: x", "not valid YAML"),
])
def test_a_bad_spec_is_one_line_naming_the_field_and_exit_2(tmp_path, text, message):
    spec = tmp_path / "bad.yaml"
    spec.write_text(text.format(M=MISSIONS / "paper_setup1.yaml"))
    r = _cli("sweep", str(spec), "--out", str(tmp_path / "out"), timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith(f"rover-planner: error: {spec}") and message in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_a_ray_cluster_that_does_not_answer_is_one_line(tmp_path):
    pytest.importorskip("ray")
    spec = tmp_path / "s.yaml"
    spec.write_text(f"missions: [{MISSIONS / 'paper_setup1.yaml'}]\nplan_only: true\n")
    r = _cli("sweep", str(spec), "--out", str(tmp_path / "out"), "--ray", "127.0.0.1:1", timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.splitlines()[-1].startswith("rover-planner: error: cannot reach the Ray cluster at 127.0.0.1:1")


@pytest.mark.parametrize("args, message", [(["--workers", "0"], "--workers = 0: must be at least 1"),
                                           (["--ray", "--workers", "2"], "sets the local pool")])
def test_bad_options_are_one_line_and_exit_2(tmp_path, args, message):
    spec = tmp_path / "s.yaml"
    spec.write_text(f"missions: [{MISSIONS / 'paper_setup1.yaml'}]\nplan_only: true\n")
    r = _cli("sweep", str(spec), "--out", str(tmp_path / "out"), *args, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and message in r.stderr, r.stderr


def test_a_log_that_cannot_be_read_is_a_row_with_its_error(tmp_path):
    (tmp_path / "logs" / "deep").mkdir(parents=True)
    (tmp_path / "logs" / "deep" / "bad.mcap").write_bytes(b"not a log")
    r = _cli("logs", "index", str(tmp_path / "logs"), "--out", str(tmp_path / "i.parquet"), timeout=60)
    assert r.returncode == 0 and "1 unreadable" in r.stderr, r.stderr
    (row,) = read_rows(tmp_path / "i.parquet")
    assert row["path"].endswith("deep/bad.mcap") and "not an MCAP file" in row["error"] and row["sim_s"] is None
    bad = _cli("logs", "index", str(tmp_path / "logs"), "--out", str(tmp_path / "i.csv"), timeout=60)
    assert bad.returncode == 2 and "must name a .parquet file" in bad.stderr


def _live_workers() -> set[int]:
    """This process's children that are multiprocessing's spawned workers and have not exited."""
    out = set()
    for proc in Path("/proc").glob("[0-9]*"):
        state = process_state(int(proc.name))
        if state is None or state[1] != os.getpid() or not is_running(int(proc.name)):
            continue
        try:
            if b"spawn_main" in (proc / "cmdline").read_bytes():
                out.add(int(proc.name))
        except (FileNotFoundError, ProcessLookupError):
            continue
    return out


def test_a_worker_past_the_stall_bound_is_killed_and_what_it_held_is_a_row_with_that_error(tmp_path):
    from rover_planner.operations.sweep_executor import PoolExecutor

    # A thousand plans of the outdoor site's 400x300 cells per case, tens of seconds: far past a 2 s bound, as a
    # hung worker would be. The worker must be gone after, not left planning.
    spec = tmp_path / "long-spec.yaml"
    spec.write_text(f"name: long\nmissions: [{MISSIONS / 'outdoor_site.yaml'}]\nalgorithms: [astar, amended]\n"
                    "plan_only: true\nrepeats: 1000\ntimeout_s: 1\n")
    before = _live_workers()
    rows = [r.row for r in PoolExecutor(1, stall_s=2.0).run(load_spec(spec).cases, keep_logs=False)]
    assert sorted(r["algorithm"] for r in rows) == ["amended", "astar"]
    assert [r["error"] for r in rows] == ["no result from a worker within 2 s"] * 2
    deadline = time.monotonic() + 30.0  # killed: gone as soon as they are reaped
    while _live_workers() - before and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _live_workers() - before


def test_a_results_folder_holds_one_sweep_and_logs_index_says_what_it_found(tmp_path):
    first, other = tmp_path / "first.yaml", tmp_path / "other.yaml"
    body = f"missions: [{MISSIONS / 'paper_setup1.yaml'}]\nalgorithms: [astar]\nplan_only: true\n"
    first.write_text(f"name: first\n{body}")
    other.write_text(f"name: other\n{body}")
    out = tmp_path / "out"
    assert _cli("sweep", str(first), "--out", str(out), "--workers", "1").returncode == 0
    r = _cli("sweep", str(other), "--out", str(out), "--workers", "1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "holds the cases of sweep 'first', not 'other'" in r.stderr
    kept = _cli("sweep", str(first), "--out", str(out), "--workers", "1", "--logs")  # resumed: nothing run again
    assert kept.returncode == 0 and "the 1 already in" in kept.stderr, kept.stderr
    (tmp_path / "empty").mkdir()
    empty = _cli("logs", "index", str(tmp_path / "empty"), "--out", str(tmp_path / "e.parquet"))
    assert empty.returncode == 0 and "no *.mcap logs in it" in empty.stderr and "indexed 0 logs" in empty.stderr
    missing = _cli("logs", "index", str(tmp_path / "nowhere"), "--out", str(tmp_path / "m.parquet"))
    assert missing.returncode == 2 and "nowhere: no such folder" in missing.stderr, missing.stderr
