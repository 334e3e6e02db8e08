"""The runtime that drives a vehicle: perception -> estimation -> planner -> vehicle link.

One loop, used unchanged live and in simulation. Each tick (default 10 Hz):

1. read the newest telemetry from the ``VehicleLink`` and add the pose to the pose history;
2. take every new ``FishObservations`` from the ``ObservationSource`` (the image path stays in
   the source's process) and give each to the tracker with the vehicle pose interpolated at the
   frame's own stamp;
3. forecast the tracks at the planner's stage times, build the mission reference (slowed by the
   fish-aware speed scale) and solve the MPC;
4. let the ``Supervisor`` decide what may be sent (watchdogs), and send it;
5. record inputs and decisions to MCAP.

Time is an argument: ``step(now_s)`` never reads a clock; ``run()`` paces ``step`` on the clock
it is given (wall clock live, sim clock in simulation).

Without a horizontal position estimate (no DVL/USBL; the ALT_HOLD + MANUAL_CONTROL path) the
runtime dead-reckons north/east from its own velocity commands (times the configured tracking
fraction). The tracker and the planner both use that same estimate, so fish positions relative to
the vehicle, which is what the standoff needs, stay right while the absolute drift grows; missions
are then best given relative to the start (station keeping, short transects).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from bridge.mavlink.link import CommandPath, VehicleLink
from bridge.recording import McapRecorder
from bridge.ros import convert
from bridge.watchdog import Decision, RuntimeMode, Supervisor, WatchdogConfig
from estimation import FishTracker, PoseHistory, predict
from fishaware.config import spec
from fishaware.frames import FloatArray, Frame
from fishaware.mission import MissionConfig, MissionTracker
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig
from fishaware.types import FishObservations, FishTracks, VehicleState, VelocityCommand
from planner.mpc import Planner, PlanResult


class ObservationSource(Protocol):
    """Where fish observations come from: a camera + perception pipeline, or the simulator."""

    def poll(self, now_s: float) -> list[FishObservations]:
        """Every observation frame completed since the last call, oldest first."""
        ...


@dataclass(frozen=True, slots=True)
class VelocityLoopConfig:
    """The autopilot's velocity loop as the runtime compensates for it (first order per axis).

    ArduSub does not reach a velocity setpoint at once: horizontally it settles at a fraction
    ``gain`` of the setpoint with time constant ``tau`` (SITL: ~65 % after 1 s, ~80 % after
    12 s). The MPC plans the vehicle's velocity; the runtime sends the setpoint that makes a
    first-order loop follow that plan: ``u = (v_measured + tau * a_planned) / gain``. Measure
    ``tau`` and ``gain`` on the vehicle with ``fishaware preflight URL --motion-test``.
    """

    enabled: bool = spec(True, doc="compensate the setpoint for the velocity loop's lag")
    tau_horizontal_s: float = spec(0.7, 0.0, 10.0, "horizontal velocity time constant, s")
    tau_vertical_s: float = spec(0.3, 0.0, 10.0, "vertical velocity time constant, s")
    tau_yaw_s: float = spec(0.25, 0.0, 10.0, "yaw rate time constant, s")
    gain_horizontal: float = spec(0.85, 0.2, 1.0, "achieved / commanded horizontal speed")
    gain_vertical: float = spec(1.0, 0.2, 1.0, "achieved / commanded vertical speed")
    max_setpoint_horizontal_m_s: float = spec(0.8, 0.01, 5.0, "largest setpoint sent, m/s")
    max_setpoint_vertical_m_s: float = spec(0.5, 0.01, 5.0, "largest vertical setpoint, m/s")
    drift_time_constant_s: float = spec(
        3.0,
        0.0,
        600.0,
        "time constant of the drift (water current) estimate, s: what the measured velocity "
        "over ground shows beyond ``gain * setpoint`` and the loop's lag; 0: no estimate",
    )
    max_drift_m_s: float = spec(0.3, 0.0, 2.0, "largest drift the estimate may reach, m/s")


def loop_tau_s(c: VelocityLoopConfig) -> FloatArray:
    """(3,) per-axis time constants of the velocity loop (north, east, down), s."""
    return np.array([c.tau_horizontal_s, c.tau_horizontal_s, c.tau_vertical_s])


def loop_gain(c: VelocityLoopConfig) -> FloatArray:
    """(3,) per-axis achieved / commanded velocity of the loop."""
    return np.array([c.gain_horizontal, c.gain_horizontal, c.gain_vertical])


def loop_setpoint(target_m_s: FloatArray, c: VelocityLoopConfig) -> FloatArray:
    """The world-frame setpoint whose steady response is ``target_m_s``, within the limits."""
    u = np.asarray(target_m_s, dtype=np.float64) / loop_gain(c)
    h = float(np.hypot(u[0], u[1]))
    if h > c.max_setpoint_horizontal_m_s:
        u[:2] *= c.max_setpoint_horizontal_m_s / h
    u[2] = float(np.clip(u[2], -c.max_setpoint_vertical_m_s, c.max_setpoint_vertical_m_s))
    return u


class DriftObserver:
    """Estimates the drift over ground (water current) the autopilot's velocity loop leaves.

    The loop model of ``VelocityLoopConfig``: ``v + tau * dv/dt = gain * u + d`` per axis, with
    ``v`` the measured velocity over ground, ``u`` the setpoint sent and ``d`` the drift. Each
    tick with a valid position (DVL) and a world-frame setpoint sent on the previous tick (or
    none while disarmed: ``u = 0``, so the estimate is primed before the runtime engages),
    ``d`` is low-passed toward ``v + tau * dv/dt - gain * u`` with ``drift_time_constant_s``
    and capped at ``max_drift_m_s``. Without a position, or armed with no setpoint of ours, the
    estimate is held.
    """

    def __init__(self, cfg: VelocityLoopConfig) -> None:
        self.cfg = cfg
        self.drift_m_s = np.zeros(3)
        self._last: tuple[float, FloatArray] | None = None
        self._tau = loop_tau_s(cfg)
        self._gain = loop_gain(cfg)

    def update(
        self, now_s: float, state: VehicleState | None, sent: VelocityCommand | None
    ) -> None:
        """Fold in this tick's measured velocity; ``sent`` is the setpoint in force since."""
        if state is None or not state.position_valid or not np.all(np.isfinite(state.velocity_m_s)):
            self._last = None
            return
        v = np.asarray(state.velocity_m_s, dtype=np.float64)
        last, self._last = self._last, (now_s, v)
        T = self.cfg.drift_time_constant_s
        if sent is None and not state.armed:
            u = np.zeros(3)  # disarmed, thrusters off: all the motion is drift
        elif sent is not None and sent.frame == Frame.WORLD_NED:
            u = np.asarray(sent.velocity_m_s, dtype=np.float64)
        else:
            return  # armed with no setpoint of ours (the autopilot's own hold): unknown input
        if last is None or T <= 0:
            return
        dt = now_s - last[0]
        if dt <= 0:
            return
        residual = v + self._tau * (v - last[1]) / dt - self._gain * u
        d = self.drift_m_s + min(1.0, dt / T) * (residual - self.drift_m_s)
        norm = float(np.linalg.norm(d))
        if norm > self.cfg.max_drift_m_s:
            d *= self.cfg.max_drift_m_s / norm
        self.drift_m_s = d

    def setpoint(self, cmd: VelocityCommand) -> VelocityCommand:
        """The setpoint that holds ``cmd``'s world-frame velocity over ground, drift cancelled."""
        if not self.cfg.enabled or cmd.frame != Frame.WORLD_NED:
            return cmd
        u = loop_setpoint(cmd.velocity_m_s - self.drift_m_s, self.cfg)
        return VelocityCommand(cmd.stamp_s, Frame.WORLD_NED, u, cmd.yaw_rate_rad_s, cmd.reason)


@dataclass(frozen=True, slots=True)
class RuntimeConfig:
    """Rates, watchdogs and dead reckoning of the runtime."""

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


@dataclass(frozen=True, slots=True)
class TickReport:
    """What one runtime tick saw and did (the closed-loop metrics are built from these)."""

    now_s: float
    mode: RuntimeMode
    sent: VelocityCommand | None
    plan: PlanResult | None
    n_tracks: int
    n_observation_frames: int
    perception_latency_s: float
    progress: float
    reason: str


@dataclass
class RuntimeCounters:
    """Counts a report or a status topic shows."""

    ticks: int = 0
    commands_sent: int = 0
    commands_withheld: int = 0
    observation_frames: int = 0
    frames_without_pose: int = 0
    planner_fallbacks: int = 0
    stops_sent: int = 0
    mode_changes: list[tuple[float, str, str]] = field(default_factory=list)


class Runtime:
    """The closed loop around one vehicle.

    Args:
        cfg: runtime settings.
        link: the vehicle (ArduSub over MAVLink, or the simulated autopilot).
        source: fish observations (perception pipeline or simulator).
        tracker: the 3D fish tracker.
        planner: the MPC.
        mission: the mission to fly.
        rig: camera mount (``T_body_cam``).
        recorder: where to record, or None.
    """

    def __init__(
        self,
        cfg: RuntimeConfig,
        link: VehicleLink,
        source: ObservationSource,
        tracker: FishTracker,
        planner: Planner,
        mission: MissionConfig,
        rig: StereoRigConfig,
        recorder: McapRecorder | None = None,
    ) -> None:
        self.cfg = cfg
        self.link = link
        self.source = source
        self.tracker = tracker
        self.planner = planner
        self.mission_cfg = mission
        self.T_body_cam: Pose = rig.T_body_cam()
        self.recorder = recorder
        self.supervisor = Supervisor(cfg.watchdog)
        self.poses = PoseHistory()
        self.counters = RuntimeCounters()
        self.mission: MissionTracker | None = None
        self.tracks: FishTracks = FishTracks.empty(0.0)
        self.last_observation_s: float | None = None
        self.command_path: CommandPath | None = None
        self._dr_north_east = np.zeros(2)
        self._dr_last_s: float | None = None
        self._last_sent: VelocityCommand | None = None
        self._last_fish_record_s = -np.inf
        self._pending: list[FishObservations] = []
        self.drift = DriftObserver(cfg.velocity_loop)

    # ----------------------------------------------------------------------- engage
    def engage(self, timeout_s: float = 10.0) -> CommandPath:
        """Switch the vehicle to the command path's mode and arm it; the runtime now commands."""
        path = self.link.engage(timeout_s)
        self.command_path = path
        mode = {CommandPath.GUIDED: "GUIDED", CommandPath.MANUAL_CONTROL: "ALT_HOLD"}.get(path)
        if mode is None:
            raise RuntimeError(f"link {self.link.url}: vehicle mode takes no commands after engage")
        self.supervisor.engage(mode)
        self.planner.reset()
        return path

    # ------------------------------------------------------------------------- tick
    def _estimate(self, state: VehicleState, now_s: float) -> VehicleState:
        """Telemetry, or telemetry with dead-reckoned north/east when there is no position."""
        if state.position_valid:
            self._dr_north_east = state.position_m[:2].copy()
            self._dr_last_s = now_s
            return state
        if self._dr_last_s is not None and self._last_sent is not None:
            dt = max(0.0, now_s - self._dr_last_s)
            v = self._last_sent
            if v.frame == Frame.BODY_FRD:
                c, s = np.cos(state.yaw_rad), np.sin(state.yaw_rad)
                b = v.velocity_m_s
                vn, ve = c * b[0] - s * b[1], s * b[0] + c * b[1]
            else:
                vn, ve = v.velocity_m_s[0], v.velocity_m_s[1]
            self._dr_north_east += self.cfg.dead_reckoning_gain * dt * np.array([vn, ve])
        self._dr_last_s = now_s
        pose = Pose(
            state.pose.rotation,
            np.array([*self._dr_north_east, state.depth_m]),
            Frame.WORLD_NED,
            Frame.BODY_FRD,
        )
        vel = np.array([*(self._dr_velocity()), state.velocity_m_s[2]])
        return VehicleState(
            state.stamp_s,
            pose,
            vel,
            state.yaw_rate_rad_s,
            state.armed,
            state.mode,
            False,
            state.attitude_stamp_s,
            state.position_stamp_s,
            state.depth_stamp_s,
            state.heartbeat_stamp_s,
        )

    def _planning_state(self, state: VehicleState) -> VehicleState:
        """The state the MPC starts from: measured pose, and the velocity it last commanded.

        The MPC plans velocity setpoints for the autopilot's own velocity loop. Starting each
        plan from the measured velocity would fight that loop's lag (ArduSub reaches ~65 % of
        a horizontal command after 1 s): every plan would restart from a lagging speed and the
        acceleration limit would cap the next setpoint just above it. Starting from the last
        setpoint keeps the setpoint trajectory smooth, while position feedback still closes
        the loop on the measured pose. Without a recent command the measured velocity is used.
        """
        if self.cfg.plan_from != "commanded" or self._last_sent is None:
            return state
        cmd = self._last_sent
        if cmd.frame == Frame.BODY_FRD:
            v = state.pose.rotation @ cmd.velocity_m_s
        else:
            v = cmd.velocity_m_s
        return dataclasses.replace(
            state, velocity_m_s=np.asarray(v, dtype=float), yaw_rate_rad_s=cmd.yaw_rate_rad_s
        )

    def _dr_velocity(self) -> FloatArray:
        if self._last_sent is None or self._last_sent.frame != Frame.WORLD_NED:
            return np.zeros(2)
        return self.cfg.dead_reckoning_gain * self._last_sent.velocity_m_s[:2]

    def _ready_frames(self) -> list[FishObservations]:
        """Frames the pose history now brackets; newer ones wait for the next telemetry.

        A frame is never paired with an extrapolated pose: it waits (at most
        ``cfg.max_frame_wait_s``) until telemetry at or after its stamp has arrived.
        """
        span = self.poses.span_s
        if span is None:
            if len(self._pending) and self._pending[-1].stamp_s - self._pending[0].stamp_s > 1.0:
                self._pending = self._pending[-1:]  # no telemetry yet: keep only the newest
            return []
        newest = span[1]
        ready = [f for f in self._pending if f.stamp_s <= newest]
        waiting = [f for f in self._pending if f.stamp_s > newest]
        if waiting and newest - waiting[0].stamp_s < -self.cfg.max_frame_wait_s:
            ready.extend(waiting)  # telemetry is late: let the pose history refuse and count
            waiting = []
        self._pending = waiting
        return ready

    def step(self, now_s: float) -> TickReport:
        """One tick of the loop at time ``now_s`` (see the module docstring)."""
        self.counters.ticks += 1
        raw = self.link.latest_state(max_age_s=float("inf"))
        state = None if raw is None else self._estimate(raw, now_s)
        self.drift.update(now_s, state, self._last_sent)
        if state is not None and np.isfinite(state.attitude_stamp_s):
            # the pose is the attitude's (position and depth stream at the same rate)
            self.poses.add(state.attitude_stamp_s, state.pose)
        self._pending.extend(self.source.poll(now_s))
        frames = self._ready_frames()
        latency = float("nan")
        for obs in frames:
            self.counters.observation_frames += 1
            if self.poses.T_world_cam(obs.stamp_s, self.T_body_cam) is None:
                self.counters.frames_without_pose += 1
                continue
            self.tracks = self.tracker.step(obs, self.poses, now_s)
            self.last_observation_s = obs.stamp_s
            latency = now_s - obs.stamp_s
            if self.recorder is not None:
                self.recorder.write(
                    "/fishaware/observations", convert.observation_cloud(obs), obs.stamp_s
                )
        self.tracks = self.tracker.tracks_at(now_s)
        plan: PlanResult | None = None
        progress = 0.0 if self.mission is None else self.mission.progress()
        complete = False
        if state is not None and self.supervisor.engaged_mode is not None:
            if self.mission is None:
                self.mission = MissionTracker(
                    self.mission_cfg, state.position_m, now_s, start_yaw_rad=state.yaw_rad
                )
            times = self.planner.horizon_times(now_s)
            forecast = predict(self.tracks, times)
            scale = self.planner.speed_scale(state, forecast, now_s)
            reference = self.mission.reference(state.position_m, now_s, times, scale)
            progress, complete = reference.progress, reference.complete
            plan = self.planner.solve(self._planning_state(state), forecast, reference, now_s)
            if not plan.ok:
                self.counters.planner_fallbacks += 1
        decision = self.supervisor.decide(
            now_s, state, self.last_observation_s, plan is None or plan.ok, complete
        )
        sent = self._act(decision, plan, now_s, state)
        self._record(now_s, state, plan, sent, decision)
        return TickReport(
            now_s,
            decision.mode,
            sent,
            plan,
            len(self.tracks),
            len(frames),
            latency,
            progress,
            decision.reason,
        )

    def _compensate(
        self, cmd: VelocityCommand, plan: PlanResult, state: VehicleState
    ) -> VelocityCommand:
        """The setpoint that makes the lagging velocity loop follow the plan (see config)."""
        c = self.cfg.velocity_loop
        if not c.enabled or cmd.frame != Frame.WORLD_NED:
            return cmd
        a = plan.controls[0]
        u = loop_setpoint(state.velocity_m_s + loop_tau_s(c) * a[:3], c)
        r = state.yaw_rate_rad_s + c.tau_yaw_s * float(a[3])
        return VelocityCommand(cmd.stamp_s, Frame.WORLD_NED, u, r, cmd.reason)

    def _act(
        self, d: Decision, plan: PlanResult | None, now_s: float, state: VehicleState | None
    ) -> VelocityCommand | None:
        if d.send_stop_once:
            if self.link.stop():
                self.counters.stops_sent += 1
            self._last_sent = None
        if not d.send or plan is None:
            self.counters.commands_withheld += int(plan is not None)
            if not d.send:
                self._last_sent = None
            return None
        cmd = plan.command
        if plan.ok and cmd.reason == "mpc" and state is not None:
            cmd = self._compensate(cmd, plan, state)
        elif plan.ok and cmd.reason == "yield":
            # the creep is a velocity over ground: the setpoint cancels the estimated drift (a
            # plain zero setpoint drifts with the current, toward fish as often as not)
            cmd = self.drift.setpoint(cmd)
        if d.command_scale < 1.0:
            cmd = VelocityCommand(
                now_s,
                cmd.frame,
                cmd.velocity_m_s * d.command_scale,
                cmd.yaw_rate_rad_s * d.command_scale,
                f"{cmd.reason}+{d.mode.value}",
            )
        if self.link.send_velocity(cmd):
            self.counters.commands_sent += 1
            self._last_sent = cmd
            return cmd
        self.counters.commands_withheld += 1
        self._last_sent = None
        return None

    def _record(
        self,
        now_s: float,
        state: VehicleState | None,
        plan: PlanResult | None,
        sent: VelocityCommand | None,
        d: Decision,
    ) -> None:
        rec = self.recorder
        if rec is None:
            return
        if state is not None:
            rec.write("/fishaware/odometry", convert.odometry(state), now_s)
            if sent is not None:
                rec.write("/fishaware/cmd_vel", convert.twist_stamped(sent, state.yaw_rad), now_s)
        if now_s - self._last_fish_record_s >= self.cfg.record_fish_every_s:
            self._last_fish_record_s = now_s
            rec.write("/fishaware/fish", convert.fish_cloud(self.tracks), now_s)
            rec.write(
                "/fishaware/fish_markers",
                convert.fish_markers(self.tracks, self.planner.cfg.standoff_body_lengths),
                now_s,
            )
        values = {"reason": d.reason, "tracks": str(len(self.tracks))}
        level = 0 if d.mode == RuntimeMode.ACTIVE else 1
        if plan is not None:
            values.update(
                {
                    "status": plan.status.value,
                    "solve_ms": f"{plan.solve_time_s * 1e3:.2f}",
                    "min_clearance_bl": f"{plan.min_clearance_bl:.3f}",
                    "speed_scale": f"{plan.speed_scale:.3f}",
                    "detail": plan.detail,
                }
            )
            rec.write(
                "/fishaware/plan", convert.path(now_s, plan.path[:, :3], plan.path[:, 3]), now_s
            )
            if not plan.ok:
                level = 1
        rec.write(
            "/fishaware/status",
            convert.diagnostic_array(now_s, [("runtime", level, d.mode.value, values)]),
            now_s,
        )

    # -------------------------------------------------------------------------- run
    def run(
        self,
        clock: Callable[[], float],
        sleep: Callable[[float], None] = time.sleep,
        until: Callable[[TickReport], bool] | None = None,
        stop_event: threading.Event | None = None,
        on_tick: Callable[[TickReport], None] | None = None,
    ) -> list[TickReport]:
        """Tick at ``cfg.rate_hz`` on ``clock`` until ``until(report)`` or ``stop_event``.

        The vehicle is stopped (zero velocity and yaw rate) when the loop ends, however it ends.
        """
        period = 1.0 / self.cfg.rate_hz
        reports: list[TickReport] = []
        next_t = clock()
        try:
            while stop_event is None or not stop_event.is_set():
                now = clock()
                report = self.step(now)
                reports.append(report)
                if on_tick is not None:
                    on_tick(report)
                if until is not None and until(report):
                    break
                next_t += period
                delay = next_t - clock()
                if delay > 0:
                    sleep(delay)
                else:
                    next_t = clock()  # overran: don't try to catch up with a burst
        finally:
            # Stop the vehicle however the loop ended, unless a pilot has taken over: then the
            # vehicle is theirs, and even a neutral stick message would interfere.
            if self.supervisor.mode != RuntimeMode.PILOT_OVERRIDE:
                self.link.stop()
        return reports
