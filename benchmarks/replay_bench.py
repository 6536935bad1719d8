"""Log analysis speed: `rover-planner replay LOG.mcap --json` against pymavlink's `mavlogdump.py` on the same messages.

A real `run` of the warehouse mission is recorded (or `--from LOG.mcap`), then copied
`--copies` times end to end (every record, times shifted) into one long log, which is
exported as a tlog with `replay --tlog`. Both tools are timed as the commands a user
runs, best of `--repeat`: ours computing the whole summary, mavlogdump only reading
(`--quiet`: parse every frame, print nothing) and, for reference, printing JSON.
Target: ours at least 3x faster than `mavlogdump.py --quiet`.

    python benchmarks/replay_bench.py [--copies 20] [--repeat 3] [--from LOG.mcap]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from rover_planner.telemetry.log_reader import LogReader

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def record_run(path: Path) -> None:
    subprocess.run([str(BIN / "rover-planner"), "run", str(REPO / "missions" / "warehouse.yaml"), "--log", str(path)],
                   check=True, stdout=subprocess.DEVNULL, timeout=900)


def long_log(src: Path, dst: Path, copies: int) -> int:
    """`copies` copies of every message of `src`, one after the other; returns the message count."""
    reader = LogReader(src)
    records = list(reader.messages())
    span = records[-1][1].log_time - records[0][1].log_time + 1_000_000
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(library="rover-planner replay_bench")
        ids: dict[int, int] = {}
        schemas: dict[int, int] = {}
        with open(src, "rb") as g:
            summary = make_reader(g).get_summary()
        assert summary is not None, f"{src} has no summary"
        for sid, s in summary.schemas.items():
            schemas[sid] = w.register_schema(s.name, s.encoding, s.data)
        for cid, ch in summary.channels.items():
            ids[cid] = w.register_channel(ch.topic, ch.message_encoding, schemas[ch.schema_id], dict(ch.metadata))
        for name, meta in reader.metadata.items():
            w.add_metadata(name, meta)
        n = 0
        for k in range(copies):
            for ch, m in records:
                t = m.log_time + k * span
                w.add_message(ids[ch.id], t, m.data, t, m.sequence)
                n += 1
        w.finish()
    return n


def best(cmd: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, timeout=3600)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--copies", type=int, default=20)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--from", dest="source", help="an existing log instead of recording a run")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        src = Path(args.source) if args.source else Path(d) / "run.mcap"
        if not args.source:
            print("recording a run of missions/warehouse.yaml ...", flush=True)
            record_run(src)
        big, tlog = Path(d) / "long.mcap", Path(d) / "long.tlog"
        n = long_log(src, big, args.copies)
        export = subprocess.run([str(BIN / "rover-planner"), "replay", str(big), "--tlog", str(tlog)], check=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=3600)
        frames = int(re.search(r"wrote (\d+) frames", export.stderr).group(1))
        print(f"log: {n} MCAP messages ({big.stat().st_size / 1e6:.1f} MB); tlog: {frames} frames "
              f"({tlog.stat().st_size / 1e6:.1f} MB)")
        ours = best([str(BIN / "rover-planner"), "replay", str(big), "--json"], args.repeat)
        quiet = best([sys.executable, str(BIN / "mavlogdump.py"), "--quiet", str(tlog)], args.repeat)
        as_json = best([sys.executable, str(BIN / "mavlogdump.py"), "--format", "json", str(tlog)], args.repeat)
    print(f"{'':32s} {'s':>8s} {'frames/s':>10s}")
    for name, s in (("rover-planner replay --json", ours), ("mavlogdump.py --quiet", quiet),
                    ("mavlogdump.py --format json", as_json)):
        print(f"{name:32s} {s:8.2f} {frames / s:10.0f}")
    ratio = quiet / ours
    print(f"mavlogdump --quiet / ours: {ratio:.2f}x faster (target 3x: {'met' if ratio >= 3 else 'MISSED'}); "
          f"mavlogdump --format json / ours: {as_json / ours:.2f}x")



if __name__ == "__main__":
    main()
