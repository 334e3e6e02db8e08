"""Seeded random scenarios shared by the planner tests."""

from __future__ import annotations

import numpy as np

from fishaware.types import FishForecast, MissionReference, VehicleState
from planner.config import PlannerConfig
from planner.fish import standoff_m
from planner.synthetic import constant_velocity_forecast, vehicle_state


def straight_reference(
    times_s: np.ndarray, now_s: float, start_m: np.ndarray, heading_rad: float, speed_m_s: float
) -> MissionReference:
    """A reference moving from ``start_m`` along ``heading_rad`` at ``speed_m_s``."""
    d = np.array([np.cos(heading_rad), np.sin(heading_rad), 0.0])
    pos = start_m[None, :] + d[None, :] * speed_m_s * (times_s - now_s)[:, None]
    H = len(times_s)
    return MissionReference(
        now_s, times_s, pos, np.full(H, heading_rad), np.tile(d * speed_m_s, (H, 1)), 0.0, False
    )


def random_transit(
    seed: int, n_fish: int, cfg: PlannerConfig, times_s: np.ndarray, r_vehicle_m: float
) -> tuple[VehicleState, FishForecast, MissionReference]:
    """A vehicle transiting at 0.3 m/s with fish near its path, none within standoff at start."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi)
    d = np.array([np.cos(heading), np.sin(heading), 0.0])
    side = np.array([-d[1], d[0], 0.0])
    p0 = np.array([0.0, 0.0, 6.0])
    v0 = d * rng.uniform(0.0, 0.3)
    state = vehicle_state(p0, v0, heading, 0.0, 0.0)
    ref = straight_reference(times_s, 0.0, p0 + 0.3 * d, heading, 0.3)
    fish_p: list[np.ndarray] = []
    bl = rng.uniform(0.3, 0.5, n_fish)
    while len(fish_p) < n_fish:
        cand = p0 + d * rng.uniform(1.0, 6.0) + side * rng.uniform(-2.5, 2.5)
        cand[2] += rng.uniform(-1.0, 1.0)
        reach = cfg.standoff_body_lengths * bl[len(fish_p)] + r_vehicle_m + 0.3
        if np.linalg.norm(cand - p0) > reach:
            fish_p.append(cand)
    vel = rng.normal(0.0, 0.1, (n_fish, 3))
    fish = constant_velocity_forecast(np.array(fish_p), vel, bl, times_s, 0.0)
    _ = standoff_m(fish, cfg, r_vehicle_m)
    return state, fish, ref
