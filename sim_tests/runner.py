"""Run a scenario open loop (or idle) and collect its metrics.

The closed-loop work drives the same ``World`` and ``MetricsRecorder`` with its own controller;
this runner is the fish-unaware baseline and the engine of ``fishaware sim``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fishaware.mission import MissionTracker
from sim_tests.follower import PathFollower
from sim_tests.metrics import MetricsRecorder
from sim_tests.scenario import ScenarioConfig
from sim_tests.world import World


@dataclass
class RunResult:
    """What a run leaves behind: the metrics, the recorder (for plots) and the final world."""

    metrics: dict[str, Any]
    recorder: MetricsRecorder
    world: World


def _observe(world: World, recorder: MetricsRecorder) -> None:
    recorder.record_detections(world.observe())


def run_scenario(
    cfg: ScenarioConfig,
    seed: int | None = None,
    duration_s: float | None = None,
    on_step: Callable[[float], None] | None = None,
) -> RunResult:
    """Simulate ``cfg`` for ``duration_s`` (default: the scenario's) with seed ``seed``.

    Args:
        cfg: the scenario.
        seed: random seed (default: the scenario's).
        duration_s: simulated time, s (default: the scenario's).
        on_step: called with the step length after every step (progress bars).
    """
    if duration_s is not None:
        cfg = dataclasses.replace(cfg, duration_s=float(duration_s))
    seed = cfg.seed if seed is None else int(seed)
    world = World(cfg, seed)
    recorder = MetricsRecorder(cfg)
    tracker = MissionTracker(
        cfg.mission, world.vehicle.position_m.copy(), 0.0, world.vehicle.yaw_rad
    )
    follower = PathFollower(cfg.follower, tracker)
    n_steps = max(1, round(cfg.duration_s / cfg.dt_s))
    obs_every = (
        max(1, round(cfg.metrics.observe_every_s / cfg.dt_s))
        if cfg.metrics.observe_every_s > 0
        else 0
    )
    complete = False
    wall0 = time.perf_counter()  # the run's edge: wall time only for the real-time factor
    for k in range(n_steps):
        if cfg.controller == "open_loop":
            cmd = follower.command(world.vehicle_state(), world.t_s)
            complete = bool(
                follower.last_reference is not None and follower.last_reference.complete
            )
            world.step(cfg.dt_s, cmd.velocity_m_s, cmd.yaw_rate_rad_s)
        else:
            world.step(cfg.dt_s, np.zeros(3), 0.0)
        recorder.record(
            world.t_s,
            cfg.dt_s,
            world.vehicle_shape(),
            world.vehicle.yaw_rad,
            world.school,
            world.static_objects,
            tracker.progress(),
        )
        if obs_every and k % obs_every == 0:
            _observe(world, recorder)
        if on_step is not None:
            on_step(cfg.dt_s)
    wall = time.perf_counter() - wall0
    complete = complete or tracker.progress() >= 1.0
    metrics = recorder.result(world.school, seed, wall, complete, world.static_objects)
    return RunResult(metrics, recorder, world)
