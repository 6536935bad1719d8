"""The commands on recorded logs: `replay` (analyse, plot, export as tlog, re-send to a ground
station, stream to Foxglove), `import-tlog`, and `layout` (the Foxglove layout for logs and live views).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from importlib import resources
from pathlib import Path

from rover_planner.cli.plan import check_output
from rover_planner.common.errors import InputError, LogFileError


class _ProgressBar:
    """A progress bar on stderr (a terminal only), shown once reading has taken more than a second."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.t0 = time.monotonic()
        self.shown = False

    def __call__(self, fraction: float) -> None:
        if sys.stderr.isatty() and time.monotonic() - self.t0 > 1.0:
            bar = "#" * int(30 * fraction)
            print(f"\r{self.label} [{bar:<30}] {100 * fraction:3.0f}%", end="", file=sys.stderr, flush=True)
            self.shown = True

    def done(self) -> None:
        if self.shown:
            print(f"\r{self.label} [{'#' * 30}] 100%", file=sys.stderr, flush=True)


def cmd_replay(args: argparse.Namespace) -> int:
    from rover_planner.telemetry.log_analysis import analyse, fleet_rovers
    from rover_planner.telemetry.log_report import comparison_table, summary_json, summary_text

    check_output("--png", args.png, ".png")
    check_output("--tlog", args.tlog)
    analyses = []
    for path in args.logs:
        # A fleet's log: one analysis per rover (its link, its topics, its events), named path:rover.
        for rover in fleet_rovers(path) or [None]:
            bar = _ProgressBar(Path(path).name + (f" {rover[0]}" if rover else ""))
            a = analyse(path, progress=bar, series=bool(args.png), rover=rover)
            bar.done()
            if a.problem:
                print(f"rover-planner: warning: {path}: {a.problem}", file=sys.stderr)
            if rover is not None:
                a.path = f"{path}:{rover[0]}"
            analyses.append(a)
    if args.json:
        out = [summary_json(a) for a in analyses]
        print(json.dumps(out[0] if len(out) == 1 else out))
    else:
        print(summary_text(analyses[0]) if len(analyses) == 1 else comparison_table(analyses))
    if args.png:
        from rover_planner.telemetry.log_report import render_log_png

        try:
            render_log_png(args.png, analyses[0])
        except OSError as e:
            raise InputError(args.png, "--png", "", e.strerror or str(e)) from None
        print(f"wrote image: {args.png}", file=sys.stderr)
    if args.tlog:
        from rover_planner.telemetry.tlog import export_tlog

        n = export_tlog(args.logs[0], args.tlog)
        print(f"wrote {n} frames to {args.tlog}", file=sys.stderr)
        _warn_if_none(n, args.logs[0])
    if args.udp:
        from rover_planner.telemetry.log_playback import play

        rate = None if args.rate == "max" else float(args.rate)
        print(f"replaying the vehicle's frames to {args.udp} at {args.rate}x...", file=sys.stderr, flush=True)
        bar = _ProgressBar(f"replay to {args.udp}")
        span = max(analyses[0].wall_s, 1e-9)
        n = play(args.logs[0], args.udp, rate, on_progress=lambda sent, log_s: bar(min(log_s / span, 1.0)))
        bar.done()
        print(f"sent {n} frames to {args.udp}", file=sys.stderr)
        _warn_if_none(n, args.logs[0])
    if args.live:
        from rover_planner.telemetry.live_view import LiveView
        from rover_planner.telemetry.log_playback import stream_live
        from rover_planner.telemetry.recorder import advertise_run_topics

        view = LiveView(*args.live)
        try:
            advertise_run_topics(view)  # the rest as the log names them, while it streams
            print(f"rover-planner: waiting for Foxglove on {view.url} (Open connection, Foxglove WebSocket); "
                  "Ctrl-C to stop", file=sys.stderr, flush=True)
            view.wait_for_subscriber()
            print(f"rover-planner: streaming {args.logs[0]} at {args.rate}x", file=sys.stderr, flush=True)
            bar = _ProgressBar(f"replay to {view.url}")
            span = max(analyses[0].wall_s, 1e-9)
            stream_live(args.logs[0], view, None if args.rate == "max" else float(args.rate),
                        on_progress=lambda sent, log_s: bar(min(log_s / span, 1.0)))
            bar.done()
        finally:
            view.close()
        print(f"rover-planner: {view.summary()}", file=sys.stderr)
    return 0


def _warn_if_none(frames: int, log: str) -> None:
    if frames == 0:
        print(f"rover-planner: warning: {log} holds no frames the vehicle sent", file=sys.stderr)


def cmd_layout(args: argparse.Namespace) -> int:
    """Write the shipped Foxglove layout (telemetry/foxglove_layout.json) to `--out`."""
    text = resources.files("rover_planner.telemetry").joinpath("foxglove_layout.json").read_text()
    try:
        Path(args.out).write_text(text)
    except OSError as e:
        raise InputError(args.out, "--out", "", e.strerror or str(e)) from None
    print(f"wrote the Foxglove layout to {args.out} (Foxglove: Layouts, Import from file)", file=sys.stderr)
    return 0


def cmd_import_tlog(args: argparse.Namespace) -> int:
    from rover_planner.telemetry.tlog import import_tlog

    if Path(args.out).suffix.lower() != ".mcap":
        raise LogFileError(args.out, None, "", "must name a .mcap file")
    n = import_tlog(args.tlog, args.out)
    print(f"imported {n} frames from {args.tlog} into {args.out}")
    if n == 0:
        print(f"rover-planner: warning: {args.tlog} holds no MAVLink frames", file=sys.stderr)
    return 0


def cmd_logs_index(args: argparse.Namespace) -> int:
    from rover_planner.operations.log_index import index_logs

    if args.workers is not None and args.workers < 1:
        raise InputError("logs index", "--workers", args.workers, "must be at least 1")
    t0 = time.monotonic()
    rows = index_logs(args.logdir, args.out, args.workers)
    bad = [r for r in rows if r["error"]]
    for r in bad:
        said = r["error"] if r["error"].startswith(r["path"]) else f"{r['path']}: {r['error']}"
        print(f"rover-planner: warning: {said}", file=sys.stderr)
    if not rows:
        print(f"rover-planner: warning: {args.logdir}: no *.mcap logs in it or its subfolders: the table is empty",
              file=sys.stderr)
    print(f"indexed {len(rows)} log{'' if len(rows) == 1 else 's'} ({len(bad)} unreadable) into {args.out} in "
          f"{time.monotonic() - t0:.1f} s", file=sys.stderr)
    return 0


def cmd_logs_query(args: argparse.Namespace) -> int:
    from rover_planner.operations.sweep_sql import print_query

    if not Path(args.index).is_file():
        raise InputError(args.index, None, "", "no such logs index (write one with `logs index`)")
    print(print_query({"logs": Path(args.index)}, args.sql, args.format))
    return 0
