"""The real-time budget counts the planning thread's CPU time; the wall clock only judges staleness.

On a shared machine a solve waits for the CPU (other processes, the perception threads): in a
``fishaware run`` on 2 busy cores the planning thread got 31 ms of CPU in a 98 ms solve. Such a
plan is as good as a fast one, and a fallback computed after the same wait would go out no
earlier, so it is sent; one older than its first stage (``dt_s``) is stale and is not.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import planner.mpc as mpc
from fishaware.mission import MissionConfig, MissionTracker
from fishaware.types import FishForecast
from planner.config import PlannerConfig
from planner.mpc import Planner, PlanStatus
from planner.synthetic import vehicle_state


class _WaitingClock:
    """``time`` as the planner sees it on a busy machine: every wall-clock read finds
    ``wait_s`` more gone by; the thread's own CPU clock is the real one."""

    def __init__(self, wait_s: float) -> None:
        self.wait_s = wait_s
        self._t = time.perf_counter()

    def perf_counter(self) -> float:
        self._t += self.wait_s
        return self._t

    @staticmethod
    def thread_time() -> float:
        return time.thread_time()


def _solve(cfg: PlannerConfig, wait_s: float, monkeypatch: pytest.MonkeyPatch):
    planner = Planner(cfg)
    now = 5.0
    times = planner.horizon_times(now)
    p = np.array([0.0, 0.0, 6.0])
    mission = MissionTracker(MissionConfig(kind="hold"), p + np.array([1.0, 0.0, 0.0]), now)
    state = vehicle_state(p, np.zeros(3), 0.0, 0.0, now)
    ref = mission.reference(p, now, times)
    planner.solve(state, FishForecast.empty(now, times), ref, now)  # QP built, not timed below
    now += 0.1
    times = planner.horizon_times(now)
    state = vehicle_state(p, np.zeros(3), 0.0, 0.0, now)
    ref = mission.reference(p, now, times)
    monkeypatch.setattr(mpc, "time", _WaitingClock(wait_s))
    res = planner.solve(state, FishForecast.empty(now, times), ref, now)
    print(f"wait {wait_s * 1e3:.0f} ms per clock read: {res.status.value}, "
          f"{res.solve_time_s * 1e3:.0f} ms wall: {res.detail!r}")  # fmt: skip
    return res


def test_a_plan_that_waited_for_the_cpu_is_sent(monkeypatch):
    # 0.1 s of wall clock gone by when the plan is judged: over the 80 ms budget, under dt_s
    res = _solve(PlannerConfig(), 0.05, monkeypatch)
    assert res.solve_time_s > PlannerConfig().time_budget_s
    assert res.status is PlanStatus.OK and res.command.reason == "mpc"


def test_a_stale_plan_is_discarded(monkeypatch):
    res = _solve(PlannerConfig(), 0.2, monkeypatch)
    assert res.status is PlanStatus.OVER_BUDGET and "stale after 250.0 ms" in res.detail
    assert res.command.reason == "hold"


def test_cpu_over_budget_is_discarded():
    planner = Planner(PlannerConfig(time_budget_s=1e-6))
    now = 5.0
    times = planner.horizon_times(now)
    p = np.array([0.0, 0.0, 6.0])
    state = vehicle_state(p, np.zeros(3), 0.0, 0.0, now)
    ref = MissionTracker(MissionConfig(kind="hold"), p + np.array([1.0, 0.0, 0.0]), now).reference(
        p, now, times
    )
    res = planner.solve(state, FishForecast.empty(now, times), ref, now)
    assert res.status is PlanStatus.OVER_BUDGET and "of CPU, budget 0.0 ms" in res.detail


def test_no_budget_no_staleness(monkeypatch):
    # the simulator's setting (time_budget_s 0): however long the wall clock says, it is sent
    res = _solve(PlannerConfig(time_budget_s=0.0), 0.5, monkeypatch)
    assert res.status is PlanStatus.OK
    assert PlannerConfig(time_budget_s=0.0).stale_after_s == float("inf")
