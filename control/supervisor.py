"""The control core's supervisor: which state the controller is in, and what it may send.

Every tick the controller hands the supervisor what it knows (telemetry, link health, how fresh
the perception is, whether the planner succeeded) and gets back a ``Verdict``: the mode, whether
commands may go to the vehicle at all, and a scale for the planner's command (used to slow to a
stop when perception goes stale). The reactions:

- nothing heard for ``link_timeout_s``, or no heartbeat for ``heartbeat_timeout_s`` ->
  LINK_LOST: stop commanding, report; resume when heard again (if still armed in our mode).
- telemetry (attitude/depth, or position when the vehicle has one) older than the timeouts ->
  TELEMETRY_STALE: one explicit stop, then stop commanding.
- vehicle disarmed, or its mode changed, by someone else -> PILOT_OVERRIDE: stop commanding and
  report; never re-arm or fight the pilot; stays until an operator calls ``resume()``.
- no fresh perception for ``perception_timeout_s`` -> NO_PERCEPTION: ramp the command to zero
  over ``stop_ramp_s``, then hold.
- planner failed -> PLANNER_FALLBACK: send the planner's own safe command (hold / back away).
- mission complete -> COMPLETE: stop and hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from fishaware.config import spec
from fishaware.types import VehicleState


class RuntimeMode(Enum):
    """What the runtime is doing."""

    WAITING = "waiting"
    ACTIVE = "active"
    NO_PERCEPTION = "no_perception"
    PLANNER_FALLBACK = "planner_fallback"
    TELEMETRY_STALE = "telemetry_stale"
    LINK_LOST = "link_lost"
    PILOT_OVERRIDE = "pilot_override"
    COMPLETE = "complete"


@dataclass(frozen=True, slots=True)
class WatchdogConfig:
    """Timeouts of the runtime's watchdogs."""

    link_timeout_s: float = spec(
        1.0, 0.1, 30.0, "no message from the autopilot for this long: link lost, s"
    )
    heartbeat_timeout_s: float = spec(
        2.5, 0.5, 30.0, "no HEARTBEAT (sent at 1 Hz) for this long: link lost, s"
    )
    telemetry_timeout_s: float = spec(
        0.5, 0.05, 30.0, "attitude/depth older than this: telemetry stale, s"
    )
    position_timeout_s: float = spec(
        1.0, 0.05, 30.0, "position older than this (when the vehicle has one): stale, s"
    )
    perception_timeout_s: float = spec(
        1.0, 0.05, 60.0, "no fresh fish observations for this long: slow to a stop, s"
    )
    stop_ramp_s: float = spec(0.5, 0.0, 30.0, "time to ramp the command to zero, s")


@dataclass(frozen=True, slots=True)
class Verdict:
    """The supervisor's answer for one tick.

    Attributes:
        mode: the runtime mode.
        send: commands may be sent this tick.
        command_scale: multiply the planner's command by this (1 = as planned, 0 = stop).
        send_stop_once: send one explicit stop (zero velocity and yaw rate) this tick.
        reason: one line for the log and the status topic.
    """

    mode: RuntimeMode
    send: bool
    command_scale: float
    send_stop_once: bool
    reason: str


class Supervisor:
    """Tracks the runtime's mode from tick to tick (time is an argument, never read here)."""

    def __init__(self, cfg: WatchdogConfig) -> None:
        self.cfg = cfg
        self.mode = RuntimeMode.WAITING
        self.engaged_mode: str | None = None
        self._stale_since_s: float | None = None
        self._stop_sent = False
        self.events: list[tuple[float, str, str]] = []

    def engage(self, autopilot_mode: str) -> None:
        """The runtime armed the vehicle and set ``autopilot_mode``; from now on it is ours."""
        self.engaged_mode = autopilot_mode
        self.mode = RuntimeMode.ACTIVE

    def disengage(self, now_s: float, reason: str = "disengaged") -> None:
        """The operator (or the end of a run) handed the vehicle back: command nothing more."""
        if self.engaged_mode is not None:
            self.events.append((now_s, RuntimeMode.WAITING.value, reason))
        self.engaged_mode = None
        self.mode = RuntimeMode.WAITING
        self._stop_sent = False
        self._stale_since_s = None

    def resume(self) -> None:
        """An operator hands control back after a pilot override."""
        if self.mode == RuntimeMode.PILOT_OVERRIDE:
            self.mode = RuntimeMode.WAITING
            self.engaged_mode = None

    def _enter(self, now_s: float, mode: RuntimeMode, reason: str) -> None:
        if mode != self.mode:
            self.events.append((now_s, mode.value, reason))
            self.mode = mode

    def decide(
        self,
        now_s: float,
        state: VehicleState | None,
        last_observation_s: float | None,
        planner_ok: bool,
        mission_complete: bool,
    ) -> Verdict:
        """Decide this tick's mode and what may be sent (see the module table)."""
        cfg = self.cfg
        if self.mode == RuntimeMode.PILOT_OVERRIDE:
            return Verdict(self.mode, False, 0.0, False, "pilot has control")
        if (
            state is None
            or now_s - state.stamp_s > cfg.link_timeout_s
            or now_s - state.heartbeat_stamp_s > cfg.heartbeat_timeout_s
        ):
            self._enter(now_s, RuntimeMode.LINK_LOST, "autopilot not heard")
            self._stop_sent = False
            return Verdict(self.mode, False, 0.0, False, "link lost: not commanding")
        if self.engaged_mode is None:
            return Verdict(RuntimeMode.WAITING, False, 0.0, False, "not engaged")
        if not state.armed or state.mode != self.engaged_mode:
            why = "disarmed" if not state.armed else f"mode changed to {state.mode}"
            self._enter(now_s, RuntimeMode.PILOT_OVERRIDE, f"{why} by someone else")
            return Verdict(self.mode, False, 0.0, False, f"{why}: not commanding")
        ages = state.age_s(now_s)
        stale = min(ages["attitude"], ages["depth"]) > cfg.telemetry_timeout_s or (
            state.position_valid and ages["position"] > cfg.position_timeout_s
        )
        if stale:
            self._enter(now_s, RuntimeMode.TELEMETRY_STALE, "telemetry stale")
            once = not self._stop_sent
            self._stop_sent = True
            return Verdict(self.mode, False, 0.0, once, "telemetry stale: stopped")
        self._stop_sent = False
        if mission_complete:
            self._enter(now_s, RuntimeMode.COMPLETE, "mission complete")
            return Verdict(self.mode, True, 0.0, False, "mission complete: holding")
        fresh = last_observation_s is not None and (
            now_s - last_observation_s <= cfg.perception_timeout_s
        )
        if not fresh:
            if self._stale_since_s is None:
                self._stale_since_s = now_s
            self._enter(now_s, RuntimeMode.NO_PERCEPTION, "no fresh perception")
            ramp = cfg.stop_ramp_s
            scale = 0.0 if ramp <= 0 else max(0.0, 1.0 - (now_s - self._stale_since_s) / ramp)
            return Verdict(self.mode, True, scale, False, "no fresh perception: slowing to hold")
        self._stale_since_s = None
        if not planner_ok:
            self._enter(now_s, RuntimeMode.PLANNER_FALLBACK, "planner failed")
            return Verdict(self.mode, True, 1.0, False, "planner fallback command")
        self._enter(now_s, RuntimeMode.ACTIVE, "nominal")
        return Verdict(self.mode, True, 1.0, False, "nominal")
