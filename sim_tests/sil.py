"""The software-in-the-loop matrix: scenarios x seeds through the real runtime over MAVLink.

Each case is a shipped scenario shortened to a mission that fits a CI budget (a few metres of
transect, or tens of seconds of station keeping), flown twice on the same seed: fish-aware, and
fish-unaware through the same loop (the baseline). ``python -m sim_tests.sil`` runs the whole
matrix and prints the table the SIL tests assert on.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from fishaware.mission import MissionConfig
from planner.config import PlannerConfig
from sim_tests.autopilot.received import MOTION_KINDS
from sim_tests.closed_loop import ClosedLoopConfig, Faults, run_closed_loop
from sim_tests.scenario import ScenarioConfig, load_scenario


@dataclass(frozen=True)
class SilCase:
    """One row of the matrix: a scenario, how to shorten it, and its time budget."""

    name: str
    scenario: str
    budget_s: float
    mission: dict[str, Any]
    overrides: dict[str, Any]
    planner: dict[str, Any] = dataclasses.field(default_factory=dict)


#: Budget of the 18 s station holds: the hold, the ~4 s from start to the first command
#: (connect, arm, GUIDED, first telemetry), and 3 s to spare.
STATION_BUDGET_S = 25.0

CASES: dict[str, SilCase] = {
    "net_inspection": SilCase("net_inspection", "net_inspection", 45.0, {"end_deg": -10.0}, {}),
    "station_keeping_dense": SilCase(
        "station_keeping_dense",
        "station_keeping",
        STATION_BUDGET_S,
        {"duration_s": 18.0},
        {"school": {"n_fish": 1000}},
    ),
    "transit": SilCase(
        "transit",
        "transit",
        45.0,
        {"waypoints_m": ((0.0, -21.0, 6.0), (0.0, -15.0, 6.0))},
        {},
    ),
    "school_at_vehicle": SilCase(
        "school_at_vehicle", "school_at_vehicle", STATION_BUDGET_S, {"duration_s": 18.0}, {}
    ),
    "turbid": SilCase("turbid", "turbid", 45.0, {"end_deg": -10.0}, {}),
    # An operator in a hurry: the transit at 0.8 m/s (planner limit 1 m/s, both loops), fast
    # enough that a fish-unaware vehicle closes on fish faster than the 0.35 m/s that startles
    # them; the startle comparison the issue asks for is only measurable here (the other cases'
    # missions run at 0.3-0.35 m/s and the baseline startles 0-1 fish per run).
    "fast_transit": SilCase(
        "fast_transit",
        "transit",
        45.0,
        {"waypoints_m": ((0.0, -21.0, 6.0), (0.0, -15.0, 6.0)), "speed_m_s": 0.8},
        {},
        {"max_speed_horizontal_m_s": 1.0},
    ),
}


def case_scenario(case: SilCase) -> ScenarioConfig:
    """The shipped scenario with the case's shorter mission and overrides."""
    cfg = load_scenario(case.scenario)
    mission: MissionConfig = dataclasses.replace(cfg.mission, **case.mission)
    changes: dict[str, Any] = {"mission": mission, "duration_s": case.budget_s}
    for section, values in case.overrides.items():
        changes[section] = dataclasses.replace(getattr(cfg, section), **values)
    return dataclasses.replace(cfg, **changes)


def run_case(
    name: str,
    seed: int,
    fish_aware: bool = True,
    faults: Faults | None = None,
    rate: float = 0.0,
    keep_trace: bool = False,
    **loop: Any,
) -> dict[str, Any]:
    """Metrics of one SIL run (closed loop over MAVLink), with the case name and seed.

    ``keep_trace`` adds ``trace``: the recorded path (``t_s``, ``path_m``), the stamps and
    speeds of the commands sent (``sent_s``, ``sent_speed_m_s``) and every tick's command
    reason (``reasons``).
    """
    case = CASES[name]
    cfg = case_scenario(case)
    lc = ClosedLoopConfig(rate=rate, fish_aware=fish_aware, faults=faults or Faults(), **loop)
    res = run_closed_loop(cfg, seed, case.budget_s, lc, planner_cfg=PlannerConfig(**case.planner))
    m = res.metrics
    m["case"] = name
    m["events_autopilot"] = res.autopilot_events
    if keep_trace:
        m["trace"] = {
            "t_s": list(res.recorder.t_s),
            "path_m": [p.tolist() for p in res.recorder.path_m],
            "sent_s": [r.now_s for r in res.ticks if r.sent is not None],
            "sent_speed_m_s": [
                float(np.linalg.norm(r.sent.velocity_m_s)) for r in res.ticks if r.sent is not None
            ],
            "reasons": [(r.now_s, r.plan.command.reason) for r in res.ticks if r.plan is not None],
            "kinds": [(r.now_s, r.decision.kind.value) for r in res.ticks],
            # what reached the vehicle: stamps of every stick / setpoint message it received
            "motion_received_s": [c.stamp_s for c in res.autopilot_commands.received(MOTION_KINDS)],
        }
    return m


ROW = "{:<22} {:>4} {:>9} {:>9} {:>7} {:>8} {:>9} {:>8} {:>9} {:>8} {:>7} {:>7} {:>6}"


def header() -> str:
    """Column titles of the SIL table."""
    return ROW.format(
        "case", "seed", "clear_BL", "below_%", "intr_%", "prog_%", "startle", "base_st",
        "base_clr", "base_bl%", "base_in%", "cmd_Hz", "fb_%",
    )  # fmt: skip


def row(aware: dict[str, Any], base: dict[str, Any] | None) -> str:
    """One line of the SIL table."""
    return ROW.format(
        aware["case"],
        aware["seed"],
        f"{aware['min_clearance_body_lengths']:.2f}",
        f"{100 * aware['time_below_standoff_fraction']:.1f}",
        f"{100 * aware['time_intruding_fraction']:.1f}",
        f"{100 * aware['task_progress']:.0f}",
        aware["startle_events"],
        "-" if base is None else base["startle_events"],
        "-" if base is None else f"{base['min_clearance_body_lengths']:.2f}",
        "-" if base is None else f"{100 * base['time_below_standoff_fraction']:.1f}",
        "-" if base is None else f"{100 * base['time_intruding_fraction']:.1f}",
        f"{aware['closed_loop']['command_rate_hz']:.2f}",
        f"{100 * aware['closed_loop']['mode_fraction'].get('planner_fallback', 0.0):.1f}",
    )


def idle_floor(name: str, seed: int) -> dict[str, Any]:
    """Metrics of the case's world with the vehicle idle at its start (no controller, no link).

    The time below the standoff a vehicle that does nothing gets: what the fish themselves do.
    """
    from sim_tests.runner import run_scenario

    case = CASES[name]
    cfg = dataclasses.replace(case_scenario(case), controller="idle")
    return run_scenario(cfg, seed, case.budget_s).metrics


def main(argv: list[str] | None = None) -> int:
    """Run the matrix (all cases, seeds 0-4 unless given) and print the table.

    ``--idle``: instead, the time below standoff of an idle vehicle at each case's start.
    ``--json=FILE``: also write every run's metrics (without the wall-clock timings) to FILE,
    to compare two runs of the matrix (they are identical: seeded runs reproduce).
    """
    args = sys.argv[1:] if argv is None else argv
    names = [a for a in args if a in CASES] or list(CASES)
    seeds = [int(a) for a in args if a.isdigit()] or list(range(5))
    if "--idle" in args:
        for name in names:
            below = [idle_floor(name, s)["time_below_standoff_fraction"] for s in seeds]
            per_seed = ", ".join(f"{100 * b:.1f}" for b in below)
            print(
                f"{name:<22} idle vehicle: below standoff {100 * sum(below) / len(below):.1f} % "
                f"(seeds {seeds}: {per_seed})",
                flush=True,
            )
        return 0
    json_out = next((a.split("=", 1)[1] for a in args if a.startswith("--json=")), None)
    print(header(), flush=True)
    runs: list[dict[str, Any]] = []
    for name in names:
        for seed in seeds:
            aware = run_case(name, seed)
            base = run_case(name, seed, fish_aware=False)
            runs += [aware, base]
            print(row(aware, base), flush=True)
    if json_out is not None:
        from sim_tests.metrics import reproducible_part

        with open(json_out, "w", encoding="utf-8") as f:
            json.dump([reproducible_part(m) for m in runs], f, sort_keys=True, indent=1)
        print(f"metrics of {len(runs)} runs (wall-clock timings left out) written to {json_out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
