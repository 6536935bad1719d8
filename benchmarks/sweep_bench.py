"""Sweep throughput: cases per minute with 1 and 2 workers on the process pool and on Ray, and Ray's overhead.

    .venv/bin/python benchmarks/sweep_bench.py [--cases 8] [--no-ray]

The cases are real lock-stepped drives (paper set-up 3, generated worlds, astar and amended, no link loss),
the same for every executor. For each executor and worker count it prints the wall time of the whole run
(the pool's start-up included; Ray's `ray.init` timed apart, once), cases per minute, and the overhead per
case: the end-to-end time per case times the workers, less the mean time a case took inside its worker
(its row's `wall_s`). Targets (issue 19): 2 workers >= 1.8x the cases per minute of 1; Ray's overhead per
case under 5% of a case's time. Nothing here is a test: run it by hand on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rover_planner.operations.sweep import run_sweep  # noqa: E402
from rover_planner.operations.sweep_executor import Executor, PoolExecutor, RayExecutor  # noqa: E402
from rover_planner.operations.sweep_results import read_rows  # noqa: E402
from rover_planner.operations.sweep_spec import SweepSpec, parse_spec  # noqa: E402


def spec(cases: int) -> SweepSpec:
    worlds = max(1, cases // 2)
    text = f"""
name: bench
missions:
  - generate: {{base: {REPO / "missions" / "paper_setup3.yaml"}, worlds: {worlds}, obstacles: 2,
                shapes: [{{rect: [1, 2]}}, {{segment: 2}}], seed: 11}}
algorithms: [astar, amended]
known: none
"""
    return parse_spec(text, str(REPO / "benchmarks" / "bench_sweep.yaml"))


def measure(name: str, executor: Executor, workers: int, s: SweepSpec) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        summary = run_sweep(s, Path(tmp), executor)
        wall = time.monotonic() - t0
        rows = read_rows(Path(tmp) / "cases")
    inside = statistics.mean(r["wall_s"] for r in rows)
    per_case = wall * workers / len(rows)
    out = {"wall_s": wall, "per_minute": 60 * len(rows) / wall, "case_s": inside, "overhead_s": per_case - inside,
           "failed": summary.failed}
    print(f"{name:<8} {workers} worker(s): {len(rows)} cases in {wall:6.1f} s = {out['per_minute']:5.1f} cases/min; "
          f"a case {inside:.2f} s inside its worker, {per_case - inside:+.2f} s per case around it "
          f"({100 * (per_case - inside) / inside:+.1f}%); {summary.failed} failed", flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=8)
    p.add_argument("--no-ray", action="store_true")
    p.add_argument("--ray-niceness", type=int, metavar="N",
                   help="Ray's worker niceness (RAY_worker_niceness; Ray's default is 15)")
    args = p.parse_args()
    if args.ray_niceness is not None:
        os.environ["RAY_worker_niceness"] = str(args.ray_niceness)  # noqa: SIM112 - Ray spells it so
    s = spec(args.cases)
    print(f"{len(s.cases)} cases (paper set-up 3, generated worlds, astar and amended, known none)", flush=True)
    results = {("pool", n): measure("pool", PoolExecutor(n), n, s) for n in (1, 2)}
    if not args.no_ray:
        import ray

        for n in (1, 2):
            t0 = time.monotonic()
            ray.init(num_cpus=n, include_dashboard=False, log_to_driver=False)
            print(f"ray.init(num_cpus={n}): {time.monotonic() - t0:.1f} s (not counted below)", flush=True)
            # The first task of a worker loads the planner core: one unmeasured case warms every worker.
            run_sweep(spec(2 * n), Path(tempfile.mkdtemp()), RayExecutor())
            results["ray", n] = measure("ray", RayExecutor(), n, s)
            ray.shutdown()
    for kind in ("pool", "ray"):
        if (kind, 2) in results:
            speedup = results[kind, 2]["per_minute"] / results[kind, 1]["per_minute"]
            print(f"{kind}: 2 workers / 1 worker = {speedup:.2f}x cases per minute "
                  f"({'met' if speedup >= 1.8 else 'missed'}: target >= 1.8x)")
    if ("ray", 1) in results:
        pool, ray_ = results["pool", 1], results["ray", 1]
        extra = (ray_["wall_s"] - pool["wall_s"]) / len(s.cases)
        share = extra / pool["case_s"]
        print(f"Ray's overhead per case against the pool, 1 worker: {extra:+.2f} s = {100 * share:+.1f}% of a case "
              f"({pool['case_s']:.2f} s) ({'met' if share < 0.05 else 'missed'}: target < 5%)")


if __name__ == "__main__":
    main()
