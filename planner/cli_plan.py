"""``fishaware plan-demo``: the planner flying a mission among a synthetic school, in its own model.

A quick way to see what a planner config does (standoff, slowdown, speed limits, solve time)
without the simulator: the vehicle follows the MPC's plan exactly, fish swim at constant
velocity, and a table of statuses, clearances and solve times is printed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fishaware.config import ConfigError, load
from fishaware.mission import MissionConfig, MissionTracker, mission_path
from fishaware.rig import VehicleBodyConfig
from fishaware.types import FishForecast
from planner.config import PlannerConfig
from planner.mpc import Planner
from planner.synthetic import closed_loop, constant_velocity_forecast

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "fishaware" / "config" / "default.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Command-line options of ``fishaware plan-demo``."""
    parser.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_CONFIG,
        help="YAML with planner, mission and vehicle_body sections",
    )
    parser.add_argument("--fish", type=int, default=20, help="number of synthetic fish")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the school")
    parser.add_argument("--duration-s", type=float, default=60.0, help="simulated time, s")


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns 0, or 2 on a config error."""
    try:
        cfg = load(PlannerConfig, args.config, "planner")
        mission_cfg = load(MissionConfig, args.config, "mission")
        body = load(VehicleBodyConfig, args.config, "vehicle_body")
    except ConfigError as exc:
        print(f"fishaware plan-demo: {exc}")
        return 2
    planner = Planner(cfg, body)
    path = mission_path(mission_cfg) if mission_cfg.kind != "hold" else None
    start = np.asarray(path[0] if path is not None else mission_cfg.station_m, dtype=float)
    mission = MissionTracker(mission_cfg, start, 0.0)
    rng = np.random.default_rng(args.seed)
    # fish scattered around the mission path, swimming slowly in random directions
    along = path if path is not None else start[None]
    anchor = along[rng.integers(0, len(along), args.fish)]
    pos = anchor + rng.normal(0.0, [2.5, 2.5, 1.0], (args.fish, 3))
    vel = rng.normal(0.0, 0.12, (args.fish, 3)) * np.array([1.0, 1.0, 0.3])
    bl = rng.uniform(0.35, 0.5, args.fish)

    def fish_at(times_s: np.ndarray, now_s: float) -> FishForecast:
        p_now = pos + vel * now_s
        return constant_velocity_forecast(p_now, vel, bl, times_s, now_s)

    steps = int(args.duration_s / cfg.dt_s)
    log = closed_loop(planner, mission, fish_at, start, 0.0, steps)
    solve_ms = np.array([r.solve_time_s for r in log.results]) * 1e3
    counts: dict[str, int] = {}
    for r in log.results:
        counts[r.status.value] = counts.get(r.status.value, 0) + 1
    clear_bl = (log.fish_distance_m - planner.r_vehicle_m) / bl[None, :] if args.fish else None
    print(
        f"mission {mission_cfg.kind}: progress {mission.progress():.3f} after "
        f"{steps * cfg.dt_s:.0f} s; {args.fish} fish (seed {args.seed})"
    )
    print(f"statuses: {counts}")
    print(
        f"solve time: median {np.median(solve_ms):.2f} ms, p99 {np.percentile(solve_ms, 99):.2f}"
        f" ms, max {solve_ms.max():.2f} ms"
    )
    if clear_bl is not None:
        under = np.mean(np.min(clear_bl, axis=1) < cfg.standoff_body_lengths)
        print(
            f"closest fish: {np.min(clear_bl):.2f} BL (hard minimum "
            f"{cfg.hard_min_body_lengths:.1f}, standoff {cfg.standoff_body_lengths:.1f}); "
            f"time under standoff {100 * under:.1f} %"
        )
    scale = np.array([r.speed_scale for r in log.results])
    print(f"speed scale: mean {scale.mean():.2f}, min {scale.min():.2f}")
    return 0
