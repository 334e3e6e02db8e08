"""The closed loop in simulation: the real runtime flying the simulated ArduSub over MAVLink.

``run_closed_loop(cfg, seed)`` builds the world of a scenario, serves a ``SimAutopilot`` on a
free loopback UDP port, connects the bridge's ``ArduSubLink`` to it exactly as to a vehicle, and
runs ``bridge.runtime.Runtime`` until the mission completes or the scenario's time is up.

Time: everything reads one ``SimClock``, a wall clock scaled by ``rate`` (sim seconds per wall
second), so the link's timeouts, the autopilot's failsafes and the runtime's watchdogs all count
sim seconds while a run finishes ``rate`` times faster than real time. The world (vehicle, fish,
camera) is stepped on its own thread in fixed sim-time steps; the runtime ticks at its rate on the
same clock; MAVLink runs between them over real sockets.

Perception: by default the observation model's boxes (left and right images) go through the
real perception code minus the detector (ByteTrack on the left boxes, epipolar association,
triangulation with covariance): ``perception="observation_model"``. ``perception="render"``
renders both images and runs the full image pipeline (SegmentDepth with the ground-truth
detector standing in for a trained model) on every frame: much slower, for short scenarios.

Faults (``Faults``) are injected on the simulator's side: camera blackouts, telemetry loss
(the autopilot stops talking), an autopilot reboot, garbage observations, a pilot mode switch;
the planner can be forced to fail from the runtime side.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from bridge.mavlink.ardusub import ArduSubLink
from bridge.mavlink.config import MavlinkConfig
from bridge.recording import McapRecorder
from bridge.runtime import Runtime, RuntimeConfig, TickReport
from estimation import FishTracker
from estimation.config import TrackerConfig
from fishaware.config import spec
from fishaware.frames import Frame
from fishaware.types import FishForecast, FishObservations, VehicleState
from perception.bytetrack import ByteTracker
from perception.calibration import StereoCalibration
from perception.depth import observations_from_detections
from perception.routes import RoutesConfig
from perception.runner import PerceptionConfig
from planner.config import PlannerConfig
from planner.mpc import Planner
from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.endpoint import SimAutopilot
from sim_tests.autopilot.modes import SubMode
from sim_tests.autopilot.server import bound_port, open_endpoint
from sim_tests.fish_geometry import caudal_fin_centre
from sim_tests.metrics import MetricsRecorder
from sim_tests.scenario import ScenarioConfig
from sim_tests.tracking_metrics import TrackingMetricsAccumulator
from sim_tests.world import World


class SimClock:
    """Sim time advanced by the world thread, in lockstep with the runtime's ticks.

    The world thread calls ``advance(dt)`` after each physics step; it may step only while
    ``can_advance(dt)``: no faster than ``max_rate`` sim seconds per wall second, and never past
    the gate the runtime opened with its last ``sleep``. So a slow tick (a long solve on a busy
    CPU) stretches wall time, not sim time: the runtime ticks at exactly its rate in sim time and
    runs are comparable across machines. Before the runtime's loop starts the gate is open.
    Everything else (link stamps and timeouts, autopilot failsafes) reads ``now()``.
    """

    def __init__(self, max_rate: float) -> None:
        if not max_rate > 0:
            raise ValueError(f"SimClock.max_rate: expected > 0, found {max_rate}")
        self.rate = max_rate
        self._t = 0.0
        self._gate = math.inf
        self._wall0 = time.monotonic()
        self._cv = threading.Condition()
        self.closed = False

    def now(self) -> float:
        """Sim time, s."""
        return self._t

    def can_advance(self, dt_s: float) -> bool:
        """Whether the world may step ``dt_s`` now (gate and pacing)."""
        t = self._t + dt_s
        return t <= self._gate + 1e-9 and t <= (time.monotonic() - self._wall0) * self.rate

    def advance(self, dt_s: float) -> None:
        """The world stepped ``dt_s``."""
        with self._cv:
            self._t += dt_s
            self._cv.notify_all()

    def sleep(self, sim_s: float) -> None:
        """Let the world run ``sim_s`` sim seconds, and wait until it has."""
        with self._cv:
            target = self._t + max(sim_s, 0.0)
            self._gate = target
            while self._t < target - 1e-9 and not self.closed:
                self._cv.wait(0.05)

    def open_gate(self) -> None:
        """Let the world run freely (outside the runtime's loop)."""
        with self._cv:
            self._gate = math.inf
            self._cv.notify_all()

    def close(self) -> None:
        """Release any sleeper (shutdown)."""
        with self._cv:
            self.closed = True
            self._gate = math.inf
            self._cv.notify_all()


@dataclass(frozen=True, slots=True)
class Faults:
    """Faults to inject, each as a sim-time window ``(start_s, end_s)`` or a time (None: off)."""

    camera_blackout_s: tuple[float, float] | None = spec(None, doc="no camera frames in window")
    telemetry_loss_s: tuple[float, float] | None = spec(
        None, doc="the autopilot sends nothing in this window (commands still reach it)"
    )
    autopilot_reboot_at_s: float | None = spec(
        None, doc="the autopilot reboots: disarmed, MANUAL, link silent for reboot_duration_s"
    )
    reboot_duration_s: float = spec(2.0, 0.0, 60.0, "how long a reboot keeps the link silent, s")
    garbage_observations_s: tuple[float, float] | None = spec(
        None, doc="observations in this window get NaN rows and far outliers added"
    )
    planner_failure_s: tuple[float, float] | None = spec(
        None, doc="the planner is handed an invalid forecast in this window"
    )
    pilot_mode_switch_at_s: float | None = spec(
        None, doc="a pilot switches the autopilot to MANUAL at this time"
    )


def _drop(buf: bytes) -> None:
    """A transmitter that sends nothing (the downlink of a telemetry-loss fault)."""


def _in(window: tuple[float, float] | None, t: float) -> bool:
    return window is not None and window[0] <= t < window[1]


@dataclass(frozen=True, slots=True)
class ClosedLoopConfig:
    """How the simulated closed loop runs."""

    rate: float = spec(3.0, 0.1, 50.0, "sim seconds per wall second")
    perception: Literal["observation_model", "render"] = spec(
        "observation_model", doc="boxes from the observation model, or rendered images"
    )
    position_estimate: bool = spec(True, doc="the vehicle has DVL/USBL: GUIDED velocity path")
    fish_aware: bool = spec(True, doc="false: the same loop with no fish given to the planner")
    physics_dt_s: float = spec(0.02, 0.002, 0.2, "world / autopilot step, s")
    end_on_complete_s: float = spec(3.0, 0.0, 60.0, "keep running this long after completion, s")
    faults: Faults = field(default_factory=Faults)


class SimObservationSource:
    """Observations produced on the world thread, handed to the runtime when their time comes."""

    def __init__(self) -> None:
        self._q: deque[FishObservations] = deque()
        self._lock = threading.Lock()

    def push(self, obs: FishObservations) -> None:
        """Queue one frame's observations."""
        with self._lock:
            self._q.append(obs)

    def poll(self, now_s: float) -> list[FishObservations]:
        """Every queued frame stamped at or before ``now_s``."""
        out: list[FishObservations] = []
        with self._lock:
            while self._q and self._q[0].stamp_s <= now_s:
                out.append(self._q.popleft())
        return out


def _garbage(obs: FishObservations, rng: np.random.Generator) -> FishObservations:
    """The frame's rows plus a NaN row and two far outliers (what a broken stage might emit)."""
    extra_p = np.array([[np.nan, 0.0, 1.0], [40.0, -30.0, 80.0], [0.0, 0.0, -5.0]])
    extra_c = np.stack([np.eye(3) * 1e-3, np.eye(3) * 1e-3, -np.eye(3)])
    k = len(extra_p)
    return FishObservations(
        obs.stamp_s,
        Frame.CAM_LEFT_OPTICAL,
        np.concatenate([obs.position_m, extra_p]),
        np.concatenate([obs.cov_m2, extra_c]),
        np.concatenate([obs.track_id, rng.integers(10_000, 20_000, k)]),
        np.concatenate([obs.body_length_m, np.full(k, 0.44)]),
        np.concatenate([obs.body_length_sigma_m, np.full(k, 0.05)]),
        None if obs.gt_fish_id is None else np.concatenate([obs.gt_fish_id, np.full(k, -1)]),
    )


class _FaultyPlanner:
    """The real planner, handed a corrupt forecast inside the planner-failure window."""

    def __init__(self, planner: Planner, window: tuple[float, float] | None, aware: bool):
        self._p = planner
        self._window = window
        self._aware = aware
        self.cfg = planner.cfg

    def __getattr__(self, name: str) -> Any:
        return getattr(self._p, name)

    def _fish(self, fish: FishForecast, now_s: float) -> FishForecast:
        if not self._aware:
            fish = FishForecast.empty(fish.stamp_s, fish.times_s)
        if _in(self._window, now_s):
            bad = fish.position_m.copy()
            if bad.size == 0:
                bad = np.full((1, len(fish.times_s), 3), np.nan)
                return FishForecast(
                    fish.stamp_s, fish.times_s, [999], bad,
                    np.tile(np.eye(3), (1, len(fish.times_s), 1, 1)), np.zeros((1, 3)), [0.44], [1],
                )  # fmt: skip
            bad[:] = np.nan
            return dataclasses.replace(fish, position_m=bad)
        return fish

    def speed_scale(self, state: VehicleState, fish: FishForecast, now_s: float) -> float:
        return float(self._p.speed_scale(state, self._fish(fish, now_s), now_s))

    def solve(self, state: VehicleState, fish: FishForecast, reference: Any, now_s: float) -> Any:
        return self._p.solve(state, self._fish(fish, now_s), reference, now_s)


@dataclass
class ClosedLoopResult:
    """What a closed-loop run leaves: metrics, per-step recorder, runtime ticks, events."""

    metrics: dict[str, Any]
    recorder: MetricsRecorder
    world: World
    ticks: list[TickReport]
    autopilot_events: list[tuple[float, str]]
    runtime_events: list[tuple[float, str, str]]
    truth: list[tuple[float, np.ndarray, np.ndarray]]


#: The world runs at most this far (sim s) ahead of the last message the link took in.
RECEIVER_LAG_S = 0.25
#: ... waiting at most this long (wall s) per step for it.
RECEIVER_WAIT_S = 0.5


class _WorldThread:
    """Steps autopilot + world in fixed sim steps, keeping up with the sim clock."""

    def __init__(
        self,
        world: World,
        autopilot: SimAutopilot,
        clock: SimClock,
        source: SimObservationSource,
        recorder: MetricsRecorder,
        cfg: ClosedLoopConfig,
        perceive: Any,
        progress: Any,
    ) -> None:
        self.world, self.ap, self.clock, self.source = world, autopilot, clock, source
        self.recorder, self.cfg, self.perceive, self.progress = recorder, cfg, perceive, progress
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.error: BaseException | None = None
        self.t_s = 0.0
        self.frames = 0
        self.truth: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._rng = np.random.default_rng(world.seed + 7919)
        self._next_frame_s = 0.0
        self.recording = True
        self.env_dt = max(world.cfg.dt_s, cfg.physics_dt_s)
        self._next_env_s = self.env_dt
        self._last_env_s = 0.0
        self._reboot_done = False
        self._pilot_done = False
        self._conn = autopilot.connection
        self._write = self._conn.write
        #: the bridge's link, once connected: the world waits for its receiver (see _loop)
        self.link: ArduSubLink | None = None
        self.receiver_waits = 0
        self._wait_wall = 0.0
        self.thread = threading.Thread(target=self._run, name="sim-world", daemon=True)

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # surfaced by run_closed_loop
            self.error = exc

    def _loop(self) -> None:
        dt = self.cfg.physics_dt_s
        faults = self.cfg.faults
        frame_dt = 1.0 / self.world.cfg.rig.fps
        while not self.stop.is_set():
            if not self.clock.can_advance(dt):
                time.sleep(0.0005)
                continue
            t = self.t_s + dt
            rebooting = (
                faults.autopilot_reboot_at_s is not None
                and faults.autopilot_reboot_at_s
                <= t
                < faults.autopilot_reboot_at_s + faults.reboot_duration_s
            )
            mute = _in(faults.telemetry_loss_s, t)
            if not (mute or rebooting) and self._receiver_behind():
                continue
            with self.lock:
                self._faults(t)
                # reboot: deaf and mute; telemetry loss: the downlink only (commands still land)
                self.ap.connection = None if rebooting else self._conn
                self._conn.write = _drop if mute else self._write
                self.ap.step(t, dt)
                self.t_s = t
                if t + 1e-9 >= self._next_env_s:  # fish, current and metrics at the scenario's dt
                    env_dt = t - self._last_env_s
                    self._last_env_s = t
                    self._next_env_s += self.env_dt
                    w = self.world
                    w.step_environment(env_dt)
                    if self.recording:  # the run's metrics end when the runtime's loop ends
                        self.recorder.record(
                            t, env_dt, w.vehicle_shape(), w.vehicle.yaw_rad, w.school,
                            w.static_objects, self.progress(),
                        )  # fmt: skip
                if t + 1e-9 >= self._next_frame_s:
                    self._next_frame_s += frame_dt
                    self._camera(t)
            self.clock.advance(dt)

    def _receiver_behind(self) -> bool:
        """Whether to wait (wall time) for the link's receiver thread before stepping.

        Sim time runs up to ``rate`` times faster than wall time, so the link's 0.8 s
        link-lost timeout is 0.1 s of wall time at rate 8: a receiver thread starved of the
        GIL on a busy host would see the autopilot go quiet that a real one hears. While the
        autopilot is talking, the world does not step more than ``RECEIVER_LAG_S`` of sim time
        past the last message the link has taken in (waiting at most ``RECEIVER_WAIT_S`` of
        wall time per step, so a dead receiver cannot freeze the sim).
        """
        link = self.link
        if link is None or not math.isfinite(link.last_heard_s):
            return False
        if self.clock.now() - link.last_heard_s <= RECEIVER_LAG_S:
            self._wait_wall = 0.0
            return False
        if self._wait_wall >= RECEIVER_WAIT_S:
            return False
        self.receiver_waits += 1
        time.sleep(0.001)
        self._wait_wall += 0.001
        return True

    def _faults(self, t: float) -> None:
        f = self.cfg.faults
        if (
            f.autopilot_reboot_at_s is not None
            and not self._reboot_done
            and t >= f.autopilot_reboot_at_s
        ):
            self._reboot_done = True
            ap = self.ap
            ap.armed = False
            ap.mode = SubMode.MANUAL
            ap.guided = None
            ap.events.append((t, "reboot"))
        if (
            f.pilot_mode_switch_at_s is not None
            and not self._pilot_done
            and t >= f.pilot_mode_switch_at_s
        ):
            self._pilot_done = True
            self.ap.mode = SubMode.MANUAL
            self.ap.events.append((t, "pilot switched to MANUAL"))

    def _camera(self, t: float) -> None:
        if _in(self.cfg.faults.camera_blackout_s, t):
            return
        obs = self.perceive(t)
        if obs is None:
            return
        if _in(self.cfg.faults.garbage_observations_s, t):
            obs = _garbage(obs, self._rng)
        s = self.world.school
        self.truth.append((t, s.fish_id.copy(), s.centre_m.copy()))
        self.frames += 1
        self.source.push(obs)


def _fins_in_view(world: World) -> tuple[np.ndarray, np.ndarray]:
    """Ids and fin positions (world NED) of fish inside the left image and the camera's range."""
    s = world.school
    fin = caudal_fin_centre(s.centre_m, s.direction, s.body_length_m)
    rig = world.cfg.rig
    T_cam_world = (world.vehicle.pose() @ rig.T_body_cam()).inverse()
    p = T_cam_world.apply(fin)
    z = p[:, 2]
    ok = (z > world.cfg.observation.min_range_m) & (
        np.linalg.norm(p, axis=1) < min(world.cfg.observation.max_range_m, 8.0)
    )
    uv = p[:, :2] / np.maximum(z, 1e-6)[:, None] * rig.focal_px
    ok &= (np.abs(uv[:, 0]) < rig.image_width_px / 2) & (np.abs(uv[:, 1]) < rig.image_height_px / 2)
    return s.fish_id[ok], fin[ok]


def _planner_config(cfg: ScenarioConfig, base: PlannerConfig) -> PlannerConfig:
    """The planner's pen and depth limits from the scenario (one source of truth)."""
    return dataclasses.replace(
        base,
        pen_centre_m=tuple(cfg.pen.centre_m),
        pen_radius_m=cfg.pen.radius_m,
        max_depth_m=min(base.max_depth_m, cfg.pen.depth_m - 0.5),
    )


def run_closed_loop(
    cfg: ScenarioConfig,
    seed: int | None = None,
    duration_s: float | None = None,
    loop: ClosedLoopConfig | None = None,
    planner_cfg: PlannerConfig | None = None,
    tracker_cfg: TrackerConfig | None = None,
    runtime_cfg: RuntimeConfig | None = None,
    out_dir: Path | None = None,
    on_tick: Any = None,
    perception_cfg: PerceptionConfig | None = None,
    routes: RoutesConfig | None = None,
) -> ClosedLoopResult:
    """Fly ``cfg``'s mission with the real runtime against the simulated autopilot.

    Args:
        cfg: the scenario.
        seed: random seed (default: the scenario's).
        duration_s: sim time budget, s (default: the scenario's).
        loop: clock rate, perception route, faults, fish awareness.
        planner_cfg: planner settings (default if None; the pen comes from the scenario).
        tracker_cfg: fish tracker settings (default if None).
        runtime_cfg: runtime settings (default if None).
        out_dir: where to write the MCAP recording and the link's .tlog (None: no recording).
        on_tick: called with each ``TickReport`` (progress bars).
        perception_cfg: ``render`` mode: the perception section (its ``route`` picks the depth
            route; default settings if None).
        routes: ``render`` mode: the perception_routes section (route models; default if None).
    """
    loop = loop or ClosedLoopConfig()
    seed = cfg.seed if seed is None else int(seed)
    duration = cfg.duration_s if duration_s is None else float(duration_s)
    world = World(cfg, seed)
    rig = cfg.rig
    calib = StereoCalibration.from_rig(rig)
    pcfg = PerceptionConfig()
    bytetrack = ByteTracker(pcfg.tracker)
    planner = Planner(_planner_config(cfg, planner_cfg or PlannerConfig()), cfg.vehicle.body)
    tracker = FishTracker(tracker_cfg or TrackerConfig(), T_body_cam=rig.T_body_cam())
    recorder = MetricsRecorder(cfg)
    source = SimObservationSource()

    render_pipeline = None
    if loop.perception == "render":
        from sim_tests.render_loop import RenderedPerception

        render_pipeline = RenderedPerception(world, calib, perception_cfg or pcfg, routes=routes)

    def perceive(t: float) -> FishObservations | None:
        if render_pipeline is not None:
            return render_pipeline.observe(t)
        dets = world.observe()
        left = bytetrack.step(dets.left)
        obs = observations_from_detections(calib, left, dets.right, pcfg.depth)
        return dataclasses.replace(obs, stamp_s=t)

    clock = SimClock(loop.rate)
    conn = open_endpoint("udpin:127.0.0.1:0")
    port = bound_port(conn)
    ap = SimAutopilot(world.vehicle, loop.position_estimate, SimAutopilotConfig(), conn, 0.0)
    runtime_holder: dict[str, Runtime] = {}

    def progress() -> float:
        rt = runtime_holder.get("rt")
        return 0.0 if rt is None or rt.mission is None else rt.mission.progress()

    wt = _WorldThread(world, ap, clock, source, recorder, loop, perceive, progress)
    wt.thread.start()
    link_cfg = MavlinkConfig(path="auto" if loop.position_estimate else "manual")
    tlog = None if out_dir is None else out_dir / "link.tlog"
    link = ArduSubLink(f"udpout:127.0.0.1:{port}", link_cfg, tlog_path=tlog, clock=clock.now)
    rec = None
    if out_dir is not None:
        rec = McapRecorder(out_dir / "run.mcap", {"scenario": cfg.name, "seed": str(seed)})
    ticks: list[TickReport] = []
    scorer = TrackingMetricsAccumulator()
    wall0 = time.perf_counter()
    try:
        try:
            link.connect(timeout_s=60.0 if render_pipeline is not None else 30.0)
        except Exception:
            if wt.error is not None:
                raise RuntimeError(
                    f"closed loop: the world thread failed: {wt.error!r}"
                ) from wt.error
            raise
        wt.link = link
        runtime = Runtime(
            runtime_cfg or RuntimeConfig(),
            link,
            source,
            tracker,
            _FaultyPlanner(planner, loop.faults.planner_failure_s, loop.fish_aware),  # type: ignore[arg-type]
            cfg.mission,
            rig,
            rec,
        )
        runtime_holder["rt"] = runtime
        # wait for telemetry at the requested rates before engaging
        t_wait = clock.now() + 1.0
        while clock.now() < t_wait or link.latest_state(1.0) is None:
            clock.sleep(0.1)
            if clock.now() > t_wait + 20.0:
                raise RuntimeError("closed loop: no telemetry from the simulated autopilot")
        clock.open_gate()  # the world runs freely while the link arms and sets the mode
        runtime.engage(timeout_s=15.0)
        done_at: list[float] = []

        def until(r: TickReport) -> bool:
            if wt.error is not None:
                return True
            if r.progress >= 1.0 and not done_at:
                done_at.append(r.now_s)
            if done_at and r.now_s - done_at[0] >= loop.end_on_complete_s:
                return True
            return r.now_s >= duration

        def tick(r: TickReport) -> None:
            ticks.append(r)
            # lockstep: the world waits at the gate while the runtime ticks, so this is the
            # world at r.now_s (fish the camera could see: in the left image, within range)
            fid, fin = _fins_in_view(world)
            scorer.add(runtime.tracks, fid, fin)
            if on_tick is not None:
                on_tick(r)

        runtime.run(clock.now, clock.sleep, until=until, on_tick=tick)
        wt.recording = False
        clock.open_gate()
        link.stop()
        clock.sleep(0.3)
        with wt.lock:
            end_state = (ap.armed, ap.mode.name)
        with contextlib.suppress(Exception):  # best effort; end_armed in the metrics tells
            link.disarm(timeout_s=3.0)
    finally:
        clock.close()
        wt.stop.set()
        wt.thread.join(timeout=5.0)
        link.close()
        conn.close()
        if rec is not None:
            rec.close()
    if wt.error is not None:
        raise RuntimeError(f"closed loop: the world thread failed: {wt.error!r}") from wt.error
    wall = time.perf_counter() - wall0
    complete = runtime.mission is not None and runtime.mission.progress() >= 1.0
    metrics = recorder.result(world.school, seed, wall, complete, world.static_objects)
    metrics["controller"] = "closed_loop" if loop.fish_aware else "closed_loop_fish_unaware"
    metrics.update(scorer.result().as_dict())
    metrics["closed_loop"] = _loop_metrics(runtime, ticks, loop, wt, end_state)
    metrics["closed_loop"]["perception"] = (  # the report names the route the run really used
        "observation_model"
        if render_pipeline is None
        else f"render/{render_pipeline.perception.cfg.route}"
    )
    return ClosedLoopResult(
        metrics, recorder, world, ticks, list(ap.events), list(runtime.supervisor.events), wt.truth
    )


def _loop_metrics(
    rt: Runtime,
    ticks: list[TickReport],
    loop: ClosedLoopConfig,
    wt: _WorldThread,
    end: tuple[bool, str],
) -> dict[str, Any]:
    """The loop's own figures: command rate, planner timing and fallbacks, modes, latency."""
    stamps = np.array([r.now_s for r in ticks])
    sent = np.array([r.now_s for r in ticks if r.sent is not None])
    solve = np.array([r.plan.solve_time_s for r in ticks if r.plan is not None]) * 1e3
    lat = np.array([r.perception_latency_s for r in ticks if math.isfinite(r.perception_latency_s)])
    active = [r for r in ticks if r.mode.value == "active"]
    gaps = np.diff(sent) if len(sent) > 1 else np.zeros(0)
    span = float(stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    modes: dict[str, float] = {}
    for r in ticks:
        modes[r.mode.value] = modes.get(r.mode.value, 0.0) + 1.0
    return {
        "rate_target_hz": rt.cfg.rate_hz,
        "tick_rate_hz": (len(ticks) - 1) / span if span > 0 else 0.0,
        "command_rate_hz": len(sent) / span if span > 0 else 0.0,
        "active_command_rate_hz": (len(active) / span) if span > 0 else 0.0,
        "max_command_gap_s": float(gaps.max()) if len(gaps) else None,
        "solve_ms_median": float(np.median(solve)) if len(solve) else None,
        "solve_ms_p99": float(np.percentile(solve, 99)) if len(solve) else None,
        "planner_fallbacks": rt.counters.planner_fallbacks,
        "perception_latency_s_median": float(np.median(lat)) if len(lat) else None,
        "observation_frames": rt.counters.observation_frames,
        "frames_without_pose": rt.counters.frames_without_pose,
        "tracker_rejected": dict(rt.tracker.rejected),
        "mode_fraction": {k: v / max(1, len(ticks)) for k, v in modes.items()},
        "events": [list(e) for e in rt.supervisor.events],
        "command_path": None if rt.command_path is None else rt.command_path.value,
        "fish_aware": loop.fish_aware,
        "clock_rate": loop.rate,
        "receiver_waits": wt.receiver_waits,
        "end_armed": end[0],
        "end_mode": end[1],
    }
