"""Simulator speed: real-time factor of the open-loop net inspection at 300 and 2,000 fish.

Prints a table: fish, simulated seconds, wall seconds, real-time factor (sim s per wall s), and
the cost of the camera model per frame. Run: ``.venv/bin/python benchmarks/bench_sim.py``.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time

import numpy as np

from sim_tests.runner import run_scenario
from sim_tests.scenario import load_scenario
from sim_tests.world import World

SIM_S = 30.0


def main() -> None:
    base = load_scenario("net_inspection")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print(f"scenario net_inspection open loop, dt {base.dt_s} s, {SIM_S:.0f} s simulated")
    print("fish   sim s   wall s   real-time factor   camera frame (ms)")
    for n in (300, 2000):
        cfg = dataclasses.replace(
            base,
            school=dataclasses.replace(base.school, n_fish=n),
            metrics=dataclasses.replace(base.metrics, observe_every_s=0.0),
        )
        run_scenario(cfg, seed=1, duration_s=2.0)  # warm-up (imports, caches)
        t0 = time.perf_counter()
        m = run_scenario(cfg, seed=1, duration_s=SIM_S).metrics
        wall = time.perf_counter() - t0
        world = World(cfg, 1)
        for _ in range(20):
            world.step(0.1, np.array([0.3, 0.0, 0.0]), 0.0)
        t1 = time.perf_counter()
        frames = 50
        for _ in range(frames):
            world.observe()
        cam_ms = (time.perf_counter() - t1) / frames * 1e3
        print(
            f"{n:5d}   {m['duration_s']:5.1f}   {wall:6.2f}   {SIM_S / wall:16.1f}x"
            f"   {cam_ms:17.2f}"
        )


if __name__ == "__main__":
    main()
