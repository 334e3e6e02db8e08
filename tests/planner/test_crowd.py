"""Yielding to a school at the vehicle (``PlannerConfig.crowd_fish``, ``planner.crowd``).

With many fish inside their standoff at once, every escape closes on another fish that is
already too close. The planner then yields: the command creeps toward the reference at no more
than ``crowd_speed_m_s`` and never toward a fish inside its standoff; the mission waits.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fishaware.mission import MissionConfig, MissionTracker
from planner.config import PlannerConfig
from planner.crowd import yield_velocity
from planner.fish import standoff_m
from planner.mpc import Planner, PlanStatus
from planner.synthetic import constant_velocity_forecast, school_around, vehicle_state

CFG = PlannerConfig(time_budget_s=0.0)
P0 = np.array([0.0, 0.0, 8.0])


def at(*offset_m: float) -> np.ndarray:
    """P0 plus an offset, m."""
    return P0 + np.array(offset_m)


def _closing(v: np.ndarray, p: np.ndarray, fish: np.ndarray) -> np.ndarray:
    """Speed of the vehicle toward each fish, m/s."""
    rel = fish - p[None]
    return (rel / np.linalg.norm(rel, axis=1, keepdims=True)) @ v


def test_creep_is_capped_and_heads_for_the_reference():
    v = yield_velocity(P0, at(1.0, 0.0, 0.0), np.zeros((0, 3)), [], [], CFG, 0.37)
    np.testing.assert_allclose(v, [CFG.crowd_speed_m_s, 0.0, 0.0], atol=1e-12)
    # near the reference it slows: the gap over the time constant
    v = yield_velocity(P0, at(0.02, 0.0, 0.0), np.zeros((0, 3)), [], [], CFG, 0.37)
    np.testing.assert_allclose(v, [0.02 / CFG.crowd_time_constant_s, 0, 0], atol=1e-12)


def test_creep_never_closes_on_a_fish_inside_its_standoff():
    # the reference is north-east; a close fish due north: the creep keeps only the east part
    fish = P0[None] + [[2.0, 0.0, 0.0]]
    v = yield_velocity(P0, at(1.0, 1.0, 0.0), fish, [2.5], [1.0], CFG, 0.37)
    assert v[0] == pytest.approx(0.0, abs=1e-12)
    assert v[1] == pytest.approx(CFG.crowd_speed_m_s / np.sqrt(2), rel=1e-9)
    # the same fish beyond its standoff does not stop the creep
    v = yield_velocity(P0, at(1.0, 1.0, 0.0), fish, [1.5], [1.0], CFG, 0.37)
    assert v[0] > 0.02


@pytest.mark.parametrize("seed", range(20))
def test_creep_in_a_random_school(seed):
    rng = np.random.default_rng(seed)
    fish, _, _ = school_around(rng, 30, P0, 1.5, 4.0)
    d_soft = rng.uniform(2.0, 3.5, 30)
    target = P0 + rng.normal(0.0, 1.0, 3)
    v = yield_velocity(P0, target, fish, d_soft, np.full(30, 1.0), CFG, 0.37)
    close = np.linalg.norm(fish - P0, axis=1) < d_soft
    assert np.linalg.norm(v) <= CFG.crowd_speed_m_s + 1e-12
    assert np.all(_closing(v, P0, fish[close]) <= 1e-9)


def test_boxed_in_the_creep_stops():
    ring = np.array([[2, 0, 0], [-2, 0, 0], [0, 2, 0], [0, -2, 0], [0, 0, 2], [0, 0, -2]], float)
    v = yield_velocity(P0, at(1.0, 0.5, 0.2), P0 + ring, np.full(6, 2.5), np.ones(6), CFG, 0.37)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)


def test_inside_a_hard_minimum_it_creeps_away_from_that_fish():
    fish = P0[None] + [[0.8, 0.0, 0.0], [0.0, 3.0, 0.0]]
    v = yield_velocity(P0, at(1.0, 0.0, 0.0), fish, [2.5, 2.5], [1.0, 1.0], CFG, 0.37)
    np.testing.assert_allclose(v, [-CFG.crowd_speed_m_s, 0.0, 0.0], atol=1e-12)


def _school_tick(planner: Planner, n_close: int, now: float, rng: np.random.Generator):
    """One tick of station keeping at P0 with ``n_close`` fish inside their standoff."""
    times = planner.horizon_times(now)
    # 0.5 m fish: standoff 4.75 BL + 0.37 m hull = 2.75 m, hard minimum 1.35 m
    a = rng.uniform(0, 2 * np.pi) + np.arange(n_close) * 2 * np.pi / max(n_close, 1)
    close = P0 + 2.0 * np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    far, _, _ = school_around(rng, 10, P0, 5.0, 6.0)
    fish = constant_velocity_forecast(
        np.concatenate([close, far]),
        np.zeros((n_close + 10, 3)),
        [0.5] * (n_close + 10),
        times,
        now,
    )
    mission = MissionTracker(
        MissionConfig(kind="station_keeping", station_m=tuple(at(0.6, 0.0, 0.0))), P0, now
    )
    state = vehicle_state(P0, np.zeros(3), 0.0, 0.0, now)
    scale = planner.speed_scale(state, fish, now)
    res = planner.solve(state, fish, mission.reference(P0, now, times, scale), now)
    return res, scale, fish


def test_planner_yields_to_a_school_and_resumes_with_hysteresis():
    planner = Planner(CFG)
    rng = np.random.default_rng(4)
    # the ring fish really are inside their standoff, the others not
    _, _, fish = _school_tick(Planner(CFG), CFG.crowd_fish, 0.0, rng)
    d_soft, _ = standoff_m(fish, CFG, planner.r_vehicle_m)
    inside = np.linalg.norm(fish.position_m[:, 0] - P0, axis=1) < d_soft[:, 0]
    assert int(inside.sum()) == CFG.crowd_fish
    reasons, scales = [], []
    for k, n in enumerate([CFG.crowd_fish - 1, CFG.crowd_fish, CFG.crowd_fish // 2, 3]):
        res, scale, _ = _school_tick(planner, n, 0.1 * k, rng)
        assert res.status is PlanStatus.OK
        reasons.append(res.command.reason)
        scales.append(scale)
        if res.command.reason == "yield":
            assert np.linalg.norm(res.command.velocity_m_s) <= CFG.crowd_speed_m_s + 1e-12
            assert res.min_hard_margin_m >= -CFG.verify_tolerance_m
    # 7 fish: plan; 8: yield; 4 (half): still yield; 3: plan again
    assert reasons == ["mpc", "yield", "yield", "mpc"]
    assert scales[1] == 0.0 and scales[2] == 0.0 and scales[0] > 0.0


def test_crowd_fish_zero_never_yields():
    planner = Planner(dataclasses.replace(CFG, crowd_fish=0))
    res, scale, _ = _school_tick(planner, 20, 0.0, np.random.default_rng(1))
    assert res.command.reason != "yield" and scale > 0.0
