"""Scenario files, config errors, determinism, the run folder and the sim CLI."""

from __future__ import annotations

import dataclasses
import json
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from fishaware.config import ConfigError
from sim_tests.cli_sim import new_run_dir
from sim_tests.runner import run_scenario
from sim_tests.scenario import load_scenario, scenario_names

REQUIRED = {
    "net_inspection",
    "station_keeping",
    "transit",
    "object_avoidance",
    "dense_school",
    "school_at_vehicle",
    "turbid",
}


def test_all_shipped_scenarios_load():
    names = set(scenario_names())
    print(f"\nscenarios: {sorted(names)}")
    assert names >= REQUIRED
    for name in names:
        cfg = load_scenario(name)
        assert cfg.name == name
    assert load_scenario("dense_school").school.n_fish == 2000
    assert load_scenario("turbid").observation.visibility_m < 3.0


@pytest.mark.parametrize(
    ("text", "key", "expected", "found"),
    [
        ("school: {n_fish: 0}\n", "school.n_fish", "a value in [1, 20000]", "0"),
        ("school: {n_fishes: 10}\n", "school.n_fishes", "unknown key; did you mean 'n_fish'?", ""),
        (
            "vehicle: {dynamics: {tau_surge_s: fast}}\n",
            "vehicle.dynamics.tau_surge_s",
            "a number",
            "'fast'",
        ),
        (
            "objects: [{shape: sphere}]\n",
            "objects[0].shape",
            "one of 'cylinder', 'box'",
            "'sphere'",
        ),
        ("pen: {radius_m: [1, 2]}\n", "pen.radius_m", "a number", "[1, 2]"),
        (
            "school: {depth_min_m: 9.0, depth_max_m: 5.0}\n",
            "school",
            "consistent values",
            "depth_max_m (5.0) must exceed depth_min_m (9.0)",
        ),
    ],
)
def test_config_errors_name_file_key_expected_and_found(
    tmp_path: Path, text: str, key: str, expected: str, found: str
):
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\n" + text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(f)
    msg = str(exc.value)
    print(f"\n{msg}")
    assert exc.value.source == str(f) and exc.value.key_path == key
    assert msg.startswith(f"{f}: {key}: expected {expected}") or msg == f"{f}: {key}: {expected}"
    assert found in msg


def test_unknown_scenario_name_is_a_config_error():
    with pytest.raises(ConfigError, match=r"expected a scenario name .*net_inspection"):
        load_scenario("no_such_scenario")


def _short(name: str, seed: int, duration_s: float = 12.0) -> dict:
    cfg = load_scenario(name)
    cfg = dataclasses.replace(cfg, school=dataclasses.replace(cfg.school, n_fish=120))
    return run_scenario(cfg, seed=seed, duration_s=duration_s).metrics


def test_same_seed_same_metrics_other_seed_other_fish():
    a, b, c = _short("net_inspection", 3), _short("net_inspection", 3), _short("net_inspection", 4)
    drop = {"wall_time_s", "sim_real_time_factor"}
    same_a = {k: v for k, v in a.items() if k not in drop}
    same_b = {k: v for k, v in b.items() if k not in drop}
    print(
        f"\nseed 3: min clearance {a['min_clearance_body_lengths']:.6f} BL, "
        f"seed 4: {c['min_clearance_body_lengths']:.6f} BL"
    )
    assert same_a == same_b
    assert a["min_clearance_body_lengths"] != c["min_clearance_body_lengths"]


def test_open_loop_flies_the_missions():
    ni = _short("net_inspection", 1, 75.0)
    sk = _short("station_keeping", 1, 40.0)
    print(
        f"\nnet_inspection progress {ni['task_progress']:.3f}, path {ni['path_length_m']:.1f} m; "
        f"station_keeping progress {sk['task_progress']:.3f} after 40 of 90 s"
    )
    assert ni["task_progress"] == pytest.approx(1.0) and ni["mission_complete"]
    # The 40 deg arc 23 m from the centre is 16.1 m long.
    assert ni["path_length_m"] == pytest.approx(np.deg2rad(40) * 23.0, rel=0.08)
    assert sk["task_progress"] == pytest.approx(40.0 / 90.0, abs=0.03)


def test_school_circles_at_cruise_speed_and_stays_in_the_pen():
    cfg = load_scenario("net_inspection")
    res = run_scenario(dataclasses.replace(cfg, controller="idle"), seed=2, duration_s=30.0)
    s = res.world.school
    speed_bl_s = np.linalg.norm(s.velocity_m_s, axis=1) / s.body_length_m
    r = np.hypot(s.centre_m[:, 0], s.centre_m[:, 1])
    tangential = s.velocity_m_s[:, 1] * s.centre_m[:, 0] - s.velocity_m_s[:, 0] * s.centre_m[:, 1]
    clockwise = float(np.mean(tangential > 0))
    print(
        f"\nmedian speed {np.median(speed_bl_s):.2f} BL/s, max radius {r.max():.2f} m "
        f"(net {cfg.pen.radius_m} m), depth {s.centre_m[:, 2].min():.1f}-"
        f"{s.centre_m[:, 2].max():.1f} m, circling clockwise {100 * clockwise:.0f} %"
    )
    assert 0.5 <= np.median(speed_bl_s) <= 1.0
    assert r.max() < cfg.pen.radius_m
    assert clockwise > 0.9


def test_run_folders_are_never_reused(tmp_path: Path):
    now = datetime(2026, 1, 2, 3, 4, 5)
    a = new_run_dir(tmp_path, "transit", 1, now)
    b = new_run_dir(tmp_path, "transit", 1, now)
    assert a != b and a.name == "20260102-030405_transit_s1" and b.name.endswith("_2")


def test_sim_cli_writes_metrics_report_and_plots(tmp_path: Path):
    from fishaware.cli import main

    rc = main(
        [
            "sim",
            "--scenario",
            "transit",
            "--seed",
            "2",
            "--duration",
            "8",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert rc == 0
    (run,) = list(tmp_path.iterdir())
    files = sorted(p.name for p in run.iterdir())
    m = json.loads((run / "metrics.json").read_text())
    print(f"\n{run.name}: {files}; duration {m['duration_s']:.1f} s")
    # closed loop by default: the runtime flew the simulated ArduSub and recorded both sides
    assert files == [
        "clearance.png",
        "command.json",
        "distance_histogram.png",
        "link.tlog",
        "metrics.json",
        "report.md",
        "run.mcap",
        "top_view.png",
    ]
    assert m["controller"] == "closed_loop" and m["closed_loop"]["command_path"] == "guided"
    assert m["duration_s"] == pytest.approx(8.0, abs=0.3) and m["seed"] == 2
    for key in (
        "min_clearance_body_lengths",
        "time_below_standoff_fraction",
        "startle_events",
        "task_progress",
        "duration_s",
        "sim_real_time_factor",
    ):
        assert key in m
    assert main(["sim", "--scenario", "nope", "--out", str(tmp_path), "--quiet"]) == 2
