"""Throughput of `fishaware tune`: closed-loop runs per wall minute with 1 and 2 local workers.

Four short closed-loop runs (net_inspection, 2 k_BL values x 2 seeds, 15 s of sim each) per
configuration, each into a fresh folder, plus the in-process executor (no pool) for reference.
Prints wall time, runs per minute, sim seconds per wall second and the speed-up over one worker.

    .venv/bin/python benchmarks/bench_tune.py [--duration 15] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from sim_tests.tune import run_sweep
from sim_tests.tune_config import sweep_from_mapping


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=15.0, help="sim s per run")
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    sweep = sweep_from_mapping(
        {
            "name": "bench",
            "scenarios": ["net_inspection"],
            "seeds": [0, 1],
            "duration_s": args.duration,
            "grid": {"standoff_body_lengths": [3.0, 5.0]},
        },
        "bench",
    )
    rows = []
    for w in args.workers:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = run_sweep(sweep, Path(tmp), workers=w, plots=False, progress=False)
            wall = time.perf_counter() - t0
        n = len(out.executed)
        rows.append((w, n, wall))
    base = next((wall for w, _, wall in rows if w == 1), rows[0][2])
    print(f"load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print("| workers | runs | wall s | runs/min | sim s per wall s | speed-up vs 1 worker |")
    print("|---|---|---|---|---|---|")
    for w, n, wall in rows:
        label = "in process" if w == 0 else str(w)
        print(f"| {label} | {n} | {wall:.1f} | {60 * n / wall:.2f} | "
              f"{n * args.duration / wall:.2f} | {base / wall:.2f}x |")  # fmt: skip


if __name__ == "__main__":
    main()
