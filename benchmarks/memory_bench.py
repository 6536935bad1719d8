"""Memory per search state: `amended` on a 4096x4096 map must stay under 4 GiB.

Each case runs in a fresh process, builds a seeded map (25% blocked), loads the
compiled core, then plans corner to corner; the peak resident size above the
baseline (map, interpreter, numba) divided by the number of (cell, heading)
states is the cost per state. Target: <= 16 bytes per state for amended 4c.

    python benchmarks/memory_bench.py [--size 4096]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = """
import json, resource, sys, time
import numpy as np
from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.astar import AStar
size, conn, algo = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
blocked = np.random.default_rng(5).random((size, size)) < 0.25
blocked[0, 0] = blocked[-1, -1] = False
AmendedAStar(np.zeros((4, 4), dtype=bool), conn, 1.0).plan((0, 0), (3, 3))
AStar(np.zeros((4, 4), dtype=bool), conn).plan((0, 0), (3, 3))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
t0 = time.perf_counter()
planner = AmendedAStar(blocked, conn, 4.0) if algo == "amended" else AStar(blocked, conn)
r = planner.plan((0, 0), (size - 1, size - 1))
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
states = size * size * (conn if algo == "amended" else 1)
print(json.dumps({"base": base, "peak": peak, "states": states, "s": dt, "found": r is not None,
                  "expanded": 0 if r is None else r.expanded}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=4096)
    args = ap.parse_args(argv)
    print(f"# memory per state, {args.size}x{args.size}, 25% blocked, corner to corner")
    print(f"{'planner':12s} {'states':>12s} {'expanded':>12s} {'search MiB':>11s} {'B/state':>8s} {'peak MiB':>9s} "
          f"{'time s':>7s}")
    for algo, conn in (("astar", 4), ("amended", 4), ("amended", 8)):
        out = subprocess.run([sys.executable, "-c", CHILD, str(args.size), str(conn), algo],
                             capture_output=True, text=True, timeout=1800)
        if out.returncode != 0:
            print(f"{algo} {conn}c failed: {out.stderr.strip().splitlines()[-1]}")
            continue
        m = json.loads(out.stdout)
        used = m["peak"] - m["base"]
        print(f"{algo + f' {conn}c':12s} {m['states']:12d} {m['expanded']:12d} {used / 2**20:11.0f} "
              f"{used / m['states']:8.1f} {m['peak'] / 2**20:9.0f} {m['s']:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
