"""Settings of the control core (the ``runtime`` section of the config file)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from control.supervisor import WatchdogConfig
from control.velocity_loop import VelocityLoopConfig
from fishaware.config import spec


@dataclass(frozen=True, slots=True)
class RuntimeConfig:
    """Rates, watchdogs, dead reckoning and setpoint compensation of the control loop."""

    rate_hz: float = spec(10.0, 1.0, 50.0, "planner / command rate, Hz")
    watchdog: WatchdogConfig = spec(WatchdogConfig(), doc="watchdog timeouts")
    dead_reckoning_gain: float = spec(
        0.85, 0.1, 1.0, "fraction of commanded horizontal velocity assumed achieved (no DVL)"
    )
    record_fish_every_s: float = spec(0.2, 0.0, 10.0, "period of fish/markers in the MCAP, s")
    plan_from: Literal["commanded", "measured"] = spec(
        "measured", doc="MPC initial velocity: the measured one, or the last setpoint sent"
    )
    velocity_loop: VelocityLoopConfig = spec(VelocityLoopConfig(), doc="setpoint compensation")
    max_frame_wait_s: float = spec(
        0.5, 0.0, 5.0, "longest a frame waits for telemetry that brackets its stamp, s"
    )
    max_excursion_m: float = spec(
        5.0,
        0.0,
        1000.0,
        "farthest a plan, a yield or a back-away may take the vehicle from where its mission has "
        "it (the path at its progress, or the station): past it, a command farther out becomes "
        "a hold over ground, m (0: no bound; the net keep-out of the planner's pen always applies)",
    )
    stall_timeout_s: float = spec(
        60.0,
        0.0,
        3600.0,
        "a mission flown this long without advancing stall_min_progress has stalled, s "
        "(0: never); pauses for a pilot or a fault restart the window",
    )
    stall_min_progress: float = spec(
        0.01, 0.0, 1.0, "the least advance, as a fraction of the mission, that is progress"
    )
    on_stall: Literal["warn", "hold", "end"] = spec(
        "hold",
        doc="what a stall does: warn (say so, keep flying), hold (hold over ground, armed, "
        "until a pilot takes over or the run is ended) or end (fishaware run ends, exit 1)",
    )
    fallback_warn_fraction: float = spec(
        0.2, 0.0, 1.0, "warn when more than this fraction of planning ticks fall back"
    )
    fallback_window_s: float = spec(10.0, 0.5, 3600.0, "window of the fallback fraction, s")
