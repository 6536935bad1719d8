"""`sweep` (run a spec's cases on the process pool or Ray, rows to Parquet) and `sweep report` (per-axis
tables, a PNG, or any DuckDB query over the rows).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rover_planner.cli.plan import check_output
from rover_planner.common.errors import InputError


def _progress(total: int, initial: int) -> tuple[Any, Any]:
    """A progress bar on stderr (tqdm: done of total, failed, cases per minute and time left; a plain line
    per case where stderr is not a terminal), and its update for one row."""
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, unit="case", file=sys.stderr, dynamic_ncols=True, smoothing=0.1,
               disable=not sys.stderr.isatty(),
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_fmt}{postfix}]")
    failed = 0
    done = initial

    def update(row: dict[str, Any]) -> None:
        nonlocal failed, done
        failed += bool(row["error"])
        done += 1
        bar.set_postfix_str(f"{failed} failed", refresh=False)
        bar.update(1)
        if bar.disable:
            what = f"error: {row['error']}" if row["error"] else "goal" if row["goal"] else "no goal" \
                if row["goal"] is not None else "planned"
            world = "" if row["world"] is None else f" world {row['world']}"
            print(f"rover-planner: {done}/{total} {row['mission']}{world} {row['algorithm']}: {what} "
                  f"({row['wall_s']:.1f} s)", file=sys.stderr, flush=True)

    return bar, update


def cmd_sweep(args: argparse.Namespace) -> int:
    from rover_planner.operations.sweep import pending, run_sweep
    from rover_planner.operations.sweep_executor import PoolExecutor, RayExecutor
    from rover_planner.operations.sweep_results import ResultsDir
    from rover_planner.operations.sweep_spec import load_spec

    if args.workers is not None and args.workers < 1:
        raise InputError("sweep", "--workers", args.workers, "must be at least 1")
    if args.workers is not None and args.ray:
        raise InputError("sweep", "--workers", args.workers, "sets the local pool; with --ray, Ray's CPUs say")
    spec = load_spec(args.spec)
    results = ResultsDir(args.out)
    if results.root.exists() and not results.root.is_dir():
        raise InputError(args.out, "--out", "", "is a file; name a folder for the results")
    held = results.sweep_name()
    if held not in (None, spec.name):  # one folder, one sweep: its report and spec.yaml would say another's
        raise InputError(args.out, "--out", "", f"holds the cases of sweep {held!r}, not {spec.name!r}: name "
                         "another folder (or give the spec that sweep's name)")
    todo = len(pending(spec, results, args.retry_failed))
    executor = RayExecutor(None if args.ray == "local" else args.ray) if args.ray else PoolExecutor(args.workers)
    print(f"rover-planner: sweep {spec.name}: {len(spec.cases)} cases, {len(spec.cases) - todo} already in "
          f"{args.out}, {todo} to run on {executor.describe()}", file=sys.stderr, flush=True)
    bar, update = _progress(len(spec.cases), len(spec.cases) - todo)
    try:
        s = run_sweep(spec, args.out, executor, keep_logs=args.logs, retry_failed=args.retry_failed, on_row=update)
    finally:
        bar.close()
    print(f"rover-planner: ran {s.ran} cases in {s.wall_s:.1f} s ({s.per_minute:.1f} per minute), {s.failed} "
          f"failed, {s.skipped} skipped; rows in {Path(args.out) / 'cases'}", file=sys.stderr)
    if args.logs and s.skipped:
        print(f"rover-planner: --logs keeps the logs of the cases run now; the {s.skipped} already in {args.out} were "
              "not run again (--retry-failed reruns the failed ones; a new --out all of them)", file=sys.stderr)
    return 0


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from rover_planner.operations.sweep_report import render_report_png, report
    from rover_planner.operations.sweep_results import ResultsDir
    from rover_planner.operations.sweep_sql import print_query

    results = ResultsDir(args.results)
    results.check()
    if args.sql:
        print(print_query({"cases": results.cases}, args.sql, args.format))
        return 0
    check_output("--png", args.png, ".png")
    check_output("--md", args.md)
    text = report(results, args.baseline)
    print(text.plain)
    if args.md:
        try:
            Path(args.md).write_text(text.markdown + "\n")
        except OSError as e:
            raise InputError(args.md, "--md", "", e.strerror or str(e)) from None
    png = args.png or str(results.root / "report.png")
    render_report_png(png, results, args.baseline)
    print(f"wrote image: {png}", file=sys.stderr)
    return 0
