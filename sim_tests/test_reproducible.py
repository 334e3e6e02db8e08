"""Seeded closed-loop runs reproduce exactly, on an idle machine or a busy one.

The simulated closed loop has one thread and one clock (the physics step count): the link's
timeouts, the autopilot's failsafes, the controller's watchdogs and the planner's budget (solver
work, not wall time) all count sim time. So the same case and seed give the same metrics.json
(every key but the wall-clock timings of ``sim_tests.metrics.WALL_CLOCK_KEYS``), with two
CPU-bound processes beside the second run.
"""

import json
import multiprocessing as mp
import os
import time

import pytest

from sim_tests.metrics import reproducible_part
from sim_tests.sil import run_case

pytestmark = [pytest.mark.sil, pytest.mark.slow]


def _spin(seconds: float) -> None:
    end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < end:
        x = (x * 1103515245 + 12345) % 2147483648


def test_same_case_and_seed_give_identical_metrics_with_the_machine_busy():
    first = run_case("transit", 3)
    hogs = [mp.Process(target=_spin, args=(120.0,), daemon=True) for _ in range(2)]
    for h in hogs:
        h.start()
    try:
        load_before = os.getloadavg()[0]
        second = run_case("transit", 3)
    finally:
        for h in hogs:
            h.terminate()
            h.join(timeout=5.0)
    a, b = reproducible_part(first), reproducible_part(second)
    print(
        f"wall {first['wall_time_s']:.1f} s idle-ish vs {second['wall_time_s']:.1f} s beside two "
        f"CPU-bound processes (load {load_before:.1f}); {len(json.dumps(a))} bytes compared"
    )
    assert json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)
    # the comparison covers the closed loop's own figures, not just the world's
    assert a["closed_loop"]["command_rate_hz"] > 9.0 and a["task_progress"] >= 0.95
    assert "solve_ms_median" not in a["closed_loop"] and "wall_time_s" not in a
