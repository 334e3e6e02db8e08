"""The control core: the whole decision of one tick, with no I/O.

``Controller.step(inputs) -> Decision`` is the one verb every entry point calls (``fishaware
run``, ``fishaware sim`` and the SIL, the ROS controller node). Each tick it:

1. turns the telemetry snapshot into the state estimate (dead-reckoned north/east when the
   vehicle has no position: the ALT_HOLD + MANUAL_CONTROL path), adds the pose to the pose
   history and updates the drift (water current) estimate;
2. gives every new observation frame to the tracker with the vehicle pose interpolated at the
   frame's own stamp (a frame newer than the newest telemetry waits for the telemetry that
   brackets it, at most ``max_frame_wait_s``);
3. while engaged: forecasts the tracks at the planner's stage times, builds the mission
   reference (slowed by the fish-aware speed scale) and solves the MPC (or yields to a school);
4. lets the ``Supervisor`` decide what may be sent (stale perception, stale telemetry, lost
   link, pilot override, planner failure, mission complete);
5. returns the command to send, already compensated for the autopilot's velocity-loop lag (a
   plan) or with the drift cancelled (a yield), or an explicit "send nothing".

It imports no rclpy, pymavlink, sockets, threads or clock: time is ``inputs.now_s``, so a seeded
simulation reproduces exactly and a test can drive it tick by tick. Whoever sends the command
tells the next tick whether it reached the vehicle (``ControlInputs.delivered``): the dead
reckoning, the drift estimate and the MPC's initial velocity use only commands that went out.

Without a horizontal position estimate the controller dead-reckons north/east from its own
velocity commands (times ``dead_reckoning_gain``). The tracker and the planner both use that
same estimate, so fish positions relative to the vehicle, which is what the standoff needs, stay
right while the absolute drift grows; missions are then best given relative to the start.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from control.config import RuntimeConfig
from control.excursion import excursion_m, outward_reason
from control.progress import FallbackRate, Stall, StallMonitor
from control.supervisor import RuntimeMode, Supervisor, Verdict
from control.velocity_loop import DriftObserver, compensate
from estimation import FishTracker, PoseHistory, predict
from fishaware.frames import FloatArray, Frame
from fishaware.mission import MissionConfig, MissionTracker
from fishaware.pose import Pose
from fishaware.types import (
    CommandKind,
    FishObservations,
    FishTracks,
    MissionReference,
    VehicleState,
    VelocityCommand,
)
from planner.mpc import Planner, PlanResult


@dataclass(frozen=True, slots=True)
class ControlInputs:
    """What the controller is given each tick.

    Attributes:
        now_s: the tick's time on the loop's clock (sim time in simulation), s.
        telemetry: the newest telemetry snapshot (None: nothing heard yet).
        frames: observation frames completed since the last tick, oldest first.
        delivered: whether the previous tick's command reached the vehicle link (False: the
            link refused it, e.g. the autopilot was not heard).
    """

    now_s: float
    telemetry: VehicleState | None
    frames: Sequence[FishObservations] = ()
    delivered: bool = True


@dataclass(frozen=True, slots=True)
class Decision:
    """What one tick decided.

    Attributes:
        now_s: the tick's time, s.
        kind: what ``command`` is (NONE: send nothing; STOP: one explicit stop).
        command: the setpoint to send (world NED, compensated), or None for ``NONE``.
        mode: the controller's mode after this tick.
        reason: one line for the log and the status topic.
        plan: the planner's result this tick (None when not engaged or no telemetry).
        state: the state estimate the tick used: the telemetry, with dead-reckoned north/east
            when the autopilot has no position (None: no telemetry).
        n_tracks: fish tracks after this tick.
        n_observation_frames: observation frames folded in this tick.
        perception_latency_s: ``now_s`` minus the newest frame's stamp (NaN: no frame).
        progress: mission progress, 0..1.
        complete: the mission is complete.
        excursion_m: distance from the vehicle to where the mission has it now (the path point
            at its progress, or the station), m (NaN: not flying a mission this tick).
        stalled: the mission's stall, while one is in force (``runtime.stall_timeout_s``).
        fallback_fraction: planning ticks that fell back in the last
            ``runtime.fallback_window_s``, 0..1 (NaN: no planning yet).
        warning: one line while the fallback fraction is over ``runtime.fallback_warn_fraction``
            ("" otherwise).
    """

    now_s: float
    kind: CommandKind
    command: VelocityCommand | None
    mode: RuntimeMode
    reason: str
    plan: PlanResult | None
    state: VehicleState | None
    n_tracks: int
    n_observation_frames: int
    perception_latency_s: float
    progress: float
    complete: bool
    excursion_m: float = float("nan")
    stalled: Stall | None = None
    fallback_fraction: float = float("nan")
    warning: str = ""

    @property
    def send(self) -> bool:
        """Whether there is anything to send this tick."""
        return self.command is not None


@dataclass
class ControlCounters:
    """What the controller counted (a report or a status topic shows them)."""

    ticks: int = 0
    observation_frames: int = 0
    frames_without_pose: int = 0
    planner_fallbacks: int = 0
    kinds: dict[str, int] = field(default_factory=dict)


#: Modes in which the controller flies the mission (the stall and fallback clocks run).
_FLYING = (RuntimeMode.ACTIVE, RuntimeMode.PLANNER_FALLBACK)
#: Command kinds that may move the vehicle off its mission (bounded by max_excursion_m).
_BOUNDED = (CommandKind.PLAN, CommandKind.YIELD, CommandKind.BACK_AWAY)


class Controller:
    """The fish-aware controller of one vehicle, stepped once per tick.

    Args:
        cfg: loop settings (watchdogs, dead reckoning, velocity loop).
        tracker: the 3D fish tracker.
        planner: the MPC.
        mission: the mission to fly (started at the first engaged tick, from where the
            vehicle is).
        T_body_cam: camera mount (``StereoRigConfig.T_body_cam()``).
        poses: the pose history (default settings if None).
    """

    def __init__(
        self,
        cfg: RuntimeConfig,
        tracker: FishTracker,
        planner: Planner,
        mission: MissionConfig,
        T_body_cam: Pose,
        poses: PoseHistory | None = None,
    ) -> None:
        self.cfg = cfg
        self.tracker = tracker
        self.planner = planner
        self.mission_cfg = mission
        self.T_body_cam = T_body_cam
        self.supervisor = Supervisor(cfg.watchdog)
        self.poses = poses if poses is not None else PoseHistory()
        self.drift = DriftObserver(cfg.velocity_loop)
        self.counters = ControlCounters()
        self.stall_monitor = StallMonitor(cfg.stall_timeout_s, cfg.stall_min_progress)
        self.fallback_rate = FallbackRate(cfg.fallback_warn_fraction, cfg.fallback_window_s)
        self.max_excursion_seen_m = 0.0
        self.mission: MissionTracker | None = None
        self.tracks: FishTracks = FishTracks.empty(0.0)
        self.last_observation_s: float | None = None
        self._dr_north_east = np.zeros(2)
        self._dr_last_s: float | None = None
        self._in_force: VelocityCommand | None = None  # the last command that went out
        self._proposed: VelocityCommand | None = None  # this tick's, until told it went out
        self._pending: list[FishObservations] = []

    # ------------------------------------------------------------------------- engagement
    @property
    def engaged(self) -> bool:
        """Whether the controller commands the vehicle (engaged and not overridden)."""
        return self.supervisor.engaged_mode is not None and self.mode != RuntimeMode.PILOT_OVERRIDE

    @property
    def mode(self) -> RuntimeMode:
        """The controller's current mode."""
        return self.supervisor.mode

    def engage(self, autopilot_mode: str) -> None:
        """The vehicle was armed and set to ``autopilot_mode`` for us: from now on it is ours."""
        self.supervisor.engage(autopilot_mode)
        self.planner.reset()
        self._in_force = self._proposed = None

    def disengage(self, now_s: float, reason: str = "disengaged") -> None:
        """The vehicle is handed back: from now on every decision is NONE."""
        self.supervisor.disengage(now_s, reason)
        self._in_force = self._proposed = None

    # ------------------------------------------------------------------------------- tick
    def step(self, inputs: ControlInputs) -> Decision:
        """One tick (see the module docstring)."""
        now_s = inputs.now_s
        self._in_force = self._proposed if inputs.delivered else None
        self._proposed = None
        self.counters.ticks += 1
        raw = inputs.telemetry
        state = None if raw is None else self._estimate(raw, now_s)
        self.drift.update(now_s, raw, self._in_force)
        if state is not None and np.isfinite(state.attitude_stamp_s):
            # the pose is the attitude's (position and depth stream at the same rate)
            self.poses.add(state.attitude_stamp_s, state.pose)
        self._pending.extend(inputs.frames)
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
        self.tracks = self.tracker.tracks_at(now_s)
        plan: PlanResult | None = None
        reference: MissionReference | None = None
        progress = 0.0 if self.mission is None else self.mission.progress()
        complete = False
        if state is not None and self.engaged:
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
        verdict = self.supervisor.decide(
            now_s, raw, self.last_observation_s, plan is None or plan.ok, complete
        )
        excursion = float("nan")
        anchor = None
        if state is not None and reference is not None and self.mission is not None:
            # where the mission has the vehicle now: the path at its progress (not the
            # reference, which may lead it by max_lead_m), or the station
            anchor = self.mission.point_at(np.array([self.mission.progress_s_m]))[0][0]
            excursion = excursion_m(state.position_m, anchor)
            self.max_excursion_seen_m = max(self.max_excursion_seen_m, excursion)
        kind, cmd, reason = self._command(verdict, plan, now_s, state, anchor)
        self._proposed = cmd if kind != CommandKind.STOP else None
        self.counters.kinds[kind.value] = self.counters.kinds.get(kind.value, 0) + 1
        # flying the mission: engaged, planning, not complete, not paused for a pilot or fault
        flying = plan is not None and not complete and verdict.mode in _FLYING
        stall = self.stall_monitor.update(now_s, progress, flying, kind, excursion)
        fraction = float("nan")
        if flying and plan is not None:
            fraction = self.fallback_rate.update(now_s, None if plan.ok else plan.status.value)
        else:
            self.fallback_rate.reset()
        return Decision(
            now_s,
            kind,
            cmd,
            verdict.mode,
            reason,
            plan,
            state,
            len(self.tracks),
            len(frames),
            latency,
            progress,
            complete,
            excursion,
            stall,
            fraction,
            self.fallback_rate.describe(),
        )

    def _command(
        self,
        v: Verdict,
        plan: PlanResult | None,
        now_s: float,
        state: VehicleState | None,
        anchor_m: FloatArray | None,
    ) -> tuple[CommandKind, VelocityCommand | None, str]:
        """The kind, setpoint and reason of this tick from the supervisor's verdict and the plan.

        Before the setpoint is shaped: a stall with ``on_stall: hold`` holds, and a command that
        would take the vehicle past ``max_excursion_m`` from the reference or past the net
        keep-out holds instead (``control.excursion``; ``anchor_m``: the path point at the
        vehicle's progress, or the station); both holds cancel the drift.
        """
        if v.send_stop_once:
            return CommandKind.STOP, VelocityCommand.stop(now_s, "stop"), v.reason
        if not v.send or plan is None or state is None:
            return CommandKind.NONE, None, v.reason
        kind, cmd, reason = plan.kind, plan.command, v.reason
        why = None
        stall = self.stall_monitor.stall
        if stall is not None and self.cfg.on_stall == "hold":
            why = (
                "holding for the pilot: the mission stalled (less than "
                f"{100 * self.cfg.stall_min_progress:g} % in {self.cfg.stall_timeout_s:g} s)"
            )
        elif anchor_m is not None and kind in _BOUNDED:
            out = outward_reason(
                state.position_m,
                cmd.velocity_m_s,
                anchor_m,
                self.cfg.max_excursion_m,
                self.planner.cfg,
                self.planner.r_vehicle_m,
            )
            why = None if out is None else f"{kind.value} refused, holding: {out}"
        if why is not None:
            kind, reason = CommandKind.HOLD, why
            cmd = self.drift.setpoint(VelocityCommand.stop(now_s, "hold"))
        elif kind == CommandKind.PLAN:
            cmd = compensate(cmd, plan.controls[0], state, self.cfg.velocity_loop)
        elif kind == CommandKind.YIELD:
            # the creep is a velocity over ground: the setpoint cancels the estimated drift (a
            # plain zero setpoint drifts with the current, toward fish as often as not)
            cmd = self.drift.setpoint(cmd)
        if v.command_scale < 1.0:
            cmd = VelocityCommand(
                now_s,
                cmd.frame,
                cmd.velocity_m_s * v.command_scale,
                cmd.yaw_rate_rad_s * v.command_scale,
                f"{cmd.reason}+{v.mode.value}",
            )
            if v.command_scale <= 0.0:
                kind = CommandKind.HOLD
        return kind, cmd, reason

    # -------------------------------------------------------------------------- estimate
    def _estimate(self, state: VehicleState, now_s: float) -> VehicleState:
        """Telemetry, or telemetry with dead-reckoned north/east when there is no position.

        The dead-reckoned estimate is a position estimate for the tracker and the planner
        (``position_valid`` True); the supervisor and the drift observer judge the telemetry
        itself (the autopilot's own position, its stamps).
        """
        if state.position_valid:
            self._dr_north_east = state.position_m[:2].copy()
            self._dr_last_s = now_s
            return state
        if self._dr_last_s is not None and self._in_force is not None:
            dt = max(0.0, now_s - self._dr_last_s)
            v = self._in_force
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
        return dataclasses.replace(state, pose=pose, velocity_m_s=vel, position_valid=True)

    def _dr_velocity(self) -> FloatArray:
        v = self._in_force
        if v is None or v.frame != Frame.WORLD_NED:
            return np.zeros(2)
        return self.cfg.dead_reckoning_gain * v.velocity_m_s[:2]

    def _planning_state(self, state: VehicleState) -> VehicleState:
        """The state the MPC starts from: measured pose, and the velocity it last commanded.

        The MPC plans velocity setpoints for the autopilot's own velocity loop. With
        ``plan_from: commanded`` each plan starts from the last setpoint sent, which keeps the
        setpoint trajectory smooth while position feedback still closes the loop on the
        measured pose; with ``measured`` (the default, with the loop's lag compensated in the
        setpoint) from the measured velocity. Without a recent command: the measured velocity.
        """
        if self.cfg.plan_from != "commanded" or self._in_force is None:
            return state
        cmd = self._in_force
        if cmd.frame == Frame.BODY_FRD:
            v = state.pose.rotation @ cmd.velocity_m_s
        else:
            v = cmd.velocity_m_s
        return dataclasses.replace(
            state, velocity_m_s=np.asarray(v, dtype=float), yaw_rate_rad_s=cmd.yaw_rate_rad_s
        )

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
