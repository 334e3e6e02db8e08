"""The world can be driven by an external controller exactly as by its own step."""

from __future__ import annotations

import dataclasses

import numpy as np

from sim_tests.metrics import MetricsRecorder
from sim_tests.runner import run_scenario
from sim_tests.scenario import load_scenario
from sim_tests.world import World


def test_external_driver_matches_world_step():
    cfg = load_scenario("transit")
    cfg = dataclasses.replace(cfg, school=dataclasses.replace(cfg.school, n_fish=80))
    a, b = World(cfg, 5), World(cfg, 5)
    rec = MetricsRecorder(cfg)
    cmd = np.array([0.5, 0.1, 0.0])
    for _ in range(100):
        a.step(0.1, cmd, 0.05)
        b.vehicle.step(0.1, cmd, 0.05)  # an autopilot moving the vehicle itself
        b.step_environment(0.1)
        rec.record(
            b.t_s, 0.1, b.vehicle_shape(), b.vehicle.yaw_rad, b.school, b.static_objects, 0.0
        )
    print(
        f"\nafter 10 s: vehicle {b.vehicle.position_m}, t {b.t_s:.1f} s, "
        f"min clearance {min(rec.min_clearance_bl):.2f} BL"
    )
    np.testing.assert_array_equal(a.vehicle.position_m, b.vehicle.position_m)
    np.testing.assert_array_equal(a.school.centre_m, b.school.centre_m)
    assert b.t_s == a.t_s
    # The vehicle moved ~0.85 * 0.5 m/s * 10 s through the water plus the current.
    assert 3.0 < np.linalg.norm(b.vehicle.position_m[:2] - cfg.vehicle.start_position_m[:2]) < 6
    assert len(rec.t_s) == 100


def test_school_swims_at_the_station_keeping_vehicle():
    m = run_scenario(load_scenario("school_at_vehicle"), duration_s=25.0).metrics
    print(
        f"\nschool_at_vehicle 25 s: below standoff {m['time_below_standoff_fraction']:.2f} of "
        f"the time, {m['fish_within_standoff_mean']:.1f} fish inside on average, min "
        f"clearance {m['min_clearance_body_lengths']:.2f} BL"
    )
    assert m["time_below_standoff_fraction"] > 0.3
    assert m["fish_within_standoff_mean"] > 1.0


def test_settle_lets_the_school_part_around_the_vehicle_before_t0():
    """Spawned uniformly, 1,000 fish start inside a station-keeping vehicle's hard minimum
    (1 BL, hull to body); after ``settle_s`` around the stationary vehicle none is, t is 0 and
    no startle is counted (the vehicle never moved)."""
    from sim_tests.objects import body_distance

    base = load_scenario("station_keeping")
    base = dataclasses.replace(base, school=dataclasses.replace(base.school, n_fish=1000))

    def closest_bl(settle_s: float) -> tuple[float, World]:
        w = World(dataclasses.replace(base, settle_s=settle_s), 0)
        s = w.school
        d, _ = body_distance(w.vehicle_shape(), s.centre_m, s.direction, s.body_length_m, 5.0)
        return float(np.min(d / s.body_length_m)), w

    raw, _ = closest_bl(0.0)
    settled, w = closest_bl(20.0)
    print(f"closest fish at t=0: {raw:.2f} BL spawned, {settled:.2f} BL after 20 s settling")
    assert raw < 1.0
    assert settled > 1.5
    assert w.t_s == 0.0 and w.school.startle_events == 0 and not w.school.event_log


def test_fish_come_inside_the_standoff_of_an_idle_vehicle():
    """The SIL's time-below-standoff floor: with the vehicle idle at the net-inspection start,
    the school itself brings fish inside 3.8 BL (their own mean preferred distance) for much
    more than the issue's 2 % of the time, so that figure measures the fish, not a controller
    (`python -m sim_tests.sil --idle` prints every case)."""
    from sim_tests.sil import idle_floor

    below = [idle_floor("net_inspection", s)["time_below_standoff_fraction"] for s in (1, 2)]
    print(f"idle vehicle, net_inspection seeds 1-2: below standoff {below}")
    assert min(below) > 0.1
