"""Safety: fish swimming at the vehicle never get a plan through their hard minimum, and the
fallbacks (hold, back away) are exercised and safe."""

from __future__ import annotations

import numpy as np
import pytest

from fishaware.mission import MissionConfig, MissionTracker
from fishaware.types import FishForecast
from planner.config import PlannerConfig
from planner.fish import fish_positions_now, standoff_m
from planner.mpc import Planner, PlanStatus
from planner.synthetic import closed_loop, constant_velocity_forecast, vehicle_state

CFG = PlannerConfig(time_budget_s=0.0)
TOTALS: dict[str, int] = {}


def _attack(seed: int):
    """1-5 fish starting 1.5-6 m away, swimming at the vehicle's track at 0.3-1.5 m/s (up to
    3x the vehicle's top speed, so some cannot be escaped and the fallbacks must act)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    start = np.array([0.0, 0.0, 6.0])
    ang = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(1.5, 6.0, n)
    pos = start + np.stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(-0.5, 0.5, n)], 1)
    aim = start + np.array([0.3 * rng.uniform(0, 8), 0.0, 0.0])  # where the vehicle will be
    speed = rng.uniform(0.3, 1.5, n)
    vel = (aim - pos) / np.linalg.norm(aim - pos, axis=1, keepdims=True) * speed[:, None]
    bl = rng.uniform(0.35, 0.5, n)
    return start, pos, vel, bl


@pytest.mark.parametrize("seed", range(10))
def test_fish_swimming_at_vehicle_never_planned_through(seed):
    start, pos, vel, bl = _attack(seed)
    planner = Planner(CFG)
    mission = MissionTracker(
        MissionConfig(kind="waypoints", waypoints_m=((0, 0, 6), (15, 0, 6)), speed_m_s=0.3),
        start,
        0.0,
    )

    def fish_at(times, now):
        return constant_velocity_forecast(pos, vel, bl, times, 0.0, 0.03, 0.03)

    log = closed_loop(planner, mission, fish_at, start, 0.0, steps=60)
    _, d_hard = standoff_m(fish_at(np.array([0.0]), 0.0), CFG, planner.r_vehicle_m)
    counts: dict[str, int] = {}
    for k, res in enumerate(log.results):
        counts[res.status.value] = counts.get(res.status.value, 0) + 1
        TOTALS[res.status.value] = TOTALS.get(res.status.value, 0) + 1
        if res.ok:
            # the plan itself never crosses any fish's hard minimum (exact distances)
            assert res.min_hard_margin_m >= -CFG.verify_tolerance_m
            assert res.command.reason == "mpc"
            continue
        assert res.command.reason in ("hold", "back_away")
        TOTALS[res.command.reason] = TOTALS.get(res.command.reason, 0) + 1
        assert res.detail
        print(f"  tick {k}: {res.status.value} ({res.detail}) -> {res.command.reason}")
        fish_now = fish_at(res.times_s, res.times_s[0] - CFG.dt_s)
        f0 = fish_positions_now(fish_now, res.times_s[0] - CFG.dt_s)
        p = log.position_m[k - 1] if k else start
        dist = np.linalg.norm(f0 - p, axis=1)
        if res.command.reason == "back_away":
            i = int(np.argmin(np.where(dist < d_hard, dist / d_hard, np.inf)))
            away = (p - f0[i]) / dist[i]
            v = res.command.velocity_m_s
            # straight away from that fish, at back_away_speed unless that would rush another
            # fish in approach range faster than approach_speed (then slower)
            np.testing.assert_allclose(v / np.linalg.norm(v), away, atol=1e-9)
            assert np.linalg.norm(v) <= CFG.back_away_speed_m_s + 1e-9
            r_appr = (CFG.approach_range_body_lengths + CFG.fish_extent_body_lengths) * bl
            near = (dist < r_appr + planner.r_vehicle_m) & (np.arange(len(dist)) != i)
            closing = -((p - f0[near]) / dist[near, None]) @ v
            assert np.all(closing <= CFG.approach_speed_m_s + 1e-9)
            if not np.any(closing >= CFG.approach_speed_m_s - 1e-9):
                assert np.linalg.norm(v) > CFG.back_away_speed_m_s - 1e-9
        else:
            assert np.all(dist >= d_hard - 1e-9)
            np.testing.assert_array_equal(res.command.velocity_m_s, 0.0)
    min_bl = np.min((log.fish_distance_m - planner.r_vehicle_m) / bl[None, :])
    print(
        f"seed {seed}: {len(bl)} fish, statuses {counts}, closest in run {min_bl:.2f} BL, "
        f"running totals {TOTALS}"
    )


def test_fish_inside_the_hard_minimum_gets_the_fastest_escape_plan():
    """A fish 0.27 m from the vehicle's centre (well inside 1 BL + radius) swimming across it:
    no plan can keep the hard minimum, so the bound at each stage is what braking to a stop
    keeps (here: holding still), and the soft standoff's slack makes the MPC open the distance:
    the plan is farther from the fish than holding still by the second second (before, this QP was
    infeasible and the fallback backed away straight from the fish, into its path)."""
    cfg = CFG
    planner = Planner(cfg)
    now = 0.0
    times = planner.horizon_times(now)
    p = np.array([2.0, 1.0, 6.0])
    fish_p = p + np.array([0.25, 0.1, 0.0])
    fish_v = np.array([[-0.3, 0.0, 0.0]])
    fish = constant_velocity_forecast(fish_p[None], fish_v, [0.44], times, now)
    state = vehicle_state(p, np.zeros(3), 0.0, 0.0, now)
    ref = MissionTrackerRef.at(p, times, now)
    res = planner.solve(state, fish, ref, now)
    dist = np.linalg.norm(res.path[:, :3] - fish.position_m[0], axis=1)
    hold = np.linalg.norm(p[None] - fish.position_m[0], axis=1)
    _, d_hard = standoff_m(fish, cfg, planner.r_vehicle_m)
    print(
        f"fish 0.27 m away: status {res.status.value}, command {res.command.reason} "
        f"{np.round(res.command.velocity_m_s, 3)}, detail: {res.detail}; distance over the "
        f"plan {np.round(dist[::4], 2)} m vs {np.round(hold[::4], 2)} m holding "
        f"(hard {d_hard[0]:.2f} m)"
    )
    assert res.ok and res.command.reason == "mpc"
    assert "out of reach" in res.detail
    # the hard rows ask for what braking (here: holding) keeps, less 1 cm; the soft rows' slack
    # pays the plan to open the distance
    assert np.all(dist >= hold - 0.011) and dist[7] > hold[7] + 0.05


class MissionTrackerRef:
    @staticmethod
    def at(p, times, now):
        tracker = MissionTracker(MissionConfig(kind="hold"), p, now)
        return tracker.reference(p, now, times)


def _hold_case():
    planner = Planner(CFG)
    now = 5.0
    times = planner.horizon_times(now)
    p = np.array([0.0, 0.0, 6.0])
    return planner, now, times, p, vehicle_state(p, np.zeros(3), 0.3, 0.0, now)


def test_invalid_fish_data_holds():
    planner, now, times, p, state = _hold_case()
    good = constant_velocity_forecast([[3.0, 0.0, 6.0]], [[0.0, 0.0, 0.0]], [0.4], times, now)
    bad_pos = good.position_m.copy()
    bad_pos[0, 3, 1] = np.nan
    bad = FishForecast(
        now,
        times,
        good.track_id,
        bad_pos,
        good.cov_m2,
        good.velocity_m_s,
        good.body_length_m,
        good.status,
    )
    ref = MissionTrackerRef.at(p, times, now)
    res = planner.solve(state, bad, ref, now)
    print(f"NaN fish: {res.status.value}, {res.command.reason}: {res.detail}")
    assert res.status is PlanStatus.INVALID_INPUT
    assert res.command.reason == "hold"
    np.testing.assert_array_equal(res.command.velocity_m_s, 0.0)
    assert "FishForecast.position_m" in res.detail

    stale = constant_velocity_forecast(
        [[3.0, 0.0, 6.0]], [[0.0, 0.0, 0.0]], [0.4], times - 0.5, now - 0.5
    )
    res = planner.solve(state, stale, ref, now)
    print(f"stale forecast: {res.status.value}: {res.detail}")
    assert res.status is PlanStatus.INVALID_INPUT and "times_s" in res.detail


def test_invalid_state_and_reference_hold():
    planner, now, times, p, state = _hold_case()
    ref = MissionTrackerRef.at(p, times, now)
    no_pos = vehicle_state(p, np.zeros(3), 0.0, 0.0, now)
    object.__setattr__(no_pos, "position_valid", False)
    res = planner.solve(no_pos, FishForecast.empty(now, times), ref, now)
    assert res.status is PlanStatus.INVALID_INPUT and res.command.reason == "hold"
    short_ref = MissionTrackerRef.at(p, times[:5], now)
    res = planner.solve(state, FishForecast.empty(now, times), short_ref, now)
    print(f"short reference: {res.status.value}: {res.detail}")
    assert res.status is PlanStatus.INVALID_INPUT and "MissionReference" in res.detail


def test_over_budget_discards_the_plan():
    planner, now, times, p, state = _hold_case()
    planner.cfg = PlannerConfig(time_budget_s=1e-6)
    ref = MissionTrackerRef.at(p + np.array([1.0, 0, 0]), times, now)
    res = planner.solve(state, FishForecast.empty(now, times), ref, now)
    print(f"1 us budget: {res.status.value} after {res.solve_time_s * 1e3:.2f} ms: {res.detail}")
    assert res.status is PlanStatus.OVER_BUDGET
    assert res.command.reason == "hold"
    np.testing.assert_array_equal(res.command.velocity_m_s, 0.0)


def test_back_away_respects_depth_and_net():
    from planner.fallback import safe_command

    cfg = PlannerConfig(pen_radius_m=10.0, net_margin_m=0.5, min_depth_m=1.0)
    r_eff = 10.0 - 0.5 - 0.37
    p = np.array([r_eff + 0.01, 0.0, 1.0])  # at the net keep-out and the shallowest depth
    times = np.array([0.25, 0.5])
    fish = constant_velocity_forecast(
        [p + np.array([-0.2, 0.15, 0.2])], [[0, 0, 0]], [0.4], times, 0.0
    )
    cmd, i = safe_command(p, fish, np.array([0.4 + 0.37]), 0.0, cfg, 0.37)
    print(f"back away at net and surface limit: {np.round(cmd.velocity_m_s, 3)}")
    assert cmd.reason == "back_away" and i == 0
    assert cmd.velocity_m_s[0] <= 1e-12  # no outward radial motion through the net
    assert cmd.velocity_m_s[2] >= 0.0  # no motion above the shallowest depth
    assert cmd.velocity_m_s[1] < -0.1  # but it still backs away along the net


def test_sudden_slowdown_brakes_instead_of_failing():
    """A fish appearing close while the vehicle cruises at top speed: the cap drops to 20 %, the
    plan must brake within the acceleration limit rather than be infeasible."""
    planner = Planner(CFG)
    now = 0.0
    times = planner.horizon_times(now)
    p = np.array([0.0, 0.0, 6.0])
    v = np.array([0.5, 0.0, 0.0])
    fish = constant_velocity_forecast([[0.0, 2.2, 6.0]], [[0.0, 0.6, 0.0]], [0.44], times, now)
    state = vehicle_state(p, v, 0.0, 0.0, now)
    scale = planner.speed_scale(state, fish, now)
    tracker = MissionTracker(
        MissionConfig(kind="waypoints", waypoints_m=((20, 0, 6),), speed_m_s=0.5), p, now
    )
    res = planner.solve(state, fish, tracker.reference(p, now, times, scale), now)
    speed = np.linalg.norm(res.velocity_m_s[:, :2], axis=1)
    print(f"scale {scale:.2f}: status {res.status.value}, planned speed {np.round(speed[:8], 3)}")
    assert scale < 0.5
    assert res.ok, res.detail
    assert speed[-1] <= CFG.max_speed_horizontal_m_s * scale + 1e-3
    assert np.all(np.diff(speed) <= CFG.max_accel_horizontal_m_s2 * CFG.dt_s * np.sqrt(2) + 1e-6)
