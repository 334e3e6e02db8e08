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
