"""The simulator inside ``fishaware ros launch --sim``: world, simulated ArduSub, fish, metrics.

The ``fishaware`` CLI dispatches ``ros launch --sim`` here (``run``): this module builds the
simulator's side of the graph and hands it to ``bridge.ros.launch.run`` as a ``Plant`` (settings
with the scenario's rig, body, mission and pen; a link factory; the ``sim_world`` node; what to
close), so ``bridge`` never imports ``sim_tests``. With a scenario, ``SimWorld`` owns the graph's
time: it steps, on its own thread, in fixed sim-time steps of ``physics_dt_s``, the same things
in the same order as the closed-loop simulation (``sim_tests/closed_loop.py``), and after each
step hands the new sim time to ``publish_clock`` (``SimFishNode`` puts it on ``/clock``; every
node of the graph runs with ``use_sim_time``):

- the ``SimAutopilot`` flying ``world.vehicle`` over MAVLink on a free loopback UDP port (the
  controller node's link connects to ``client_url``; its clock is ``SimWorld.now``);
- ``world.step_environment`` (fish and current) and ``MetricsRecorder.record`` every scenario
  ``dt_s``;
- at the rig's frame rate, the observation model's fast perception path:
  ``world.observe()`` -> ByteTrack on the left boxes -> ``observations_from_detections``, the
  result stamped with the frame's sim time and handed to ``publish`` (``SimFishNode`` puts it on
  the perception node's topic, ``/fishaware/observations``, as the perception node would);
- the ``Faults`` of ``--faults`` (the closed loop's, in sim time): camera blackout, telemetry
  loss (the autopilot's downlink dropped), garbage observations, a planner handed an invalid
  forecast, a pilot switching the autopilot to MANUAL.

Lockstep (as ``closed_loop.SimClock``): once the controller has ticked, the world does not step
past the controller's next tick until the current tick's status (``/fishaware/status``, which
the controller publishes every tick after the link has sent whatever the tick decided) has
arrived (``lead_ticks``: with 0 it stops at the next tick, with 1, the default, one step short of
the tick after). A slow tick (a long solve on a busy CPU) so stretches wall time, not sim time,
and the controller's timer, on ``/clock``, never skips a tick. If no tick comes for
``lockstep_timeout_s`` of wall time the world counts a lockstep overrun and runs on freely until
the next tick (a dead controller cannot freeze the simulation; the autopilot's watchdogs then
act in sim time). The world never runs faster than ``max_rate`` sim seconds per wall second.

``SimFishNode`` also counts the commands the controller reports on ``cmd_vel`` (what went out on
the link), and the metrics written at stop (``SimWorld.write_metrics``) say whether the graph
held its command rate, what the controller decided tick by tick, and what reached the autopilot.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from bridge.mavlink.link import VehicleLink
from bridge.ros import common, convert
from bridge.ros.controller_node import ControllerNode
from bridge.ros.graph import Plant, connect_link
from bridge.ros.messages import fill_message
from bridge.runtime import TickReport
from bridge.settings import Settings, load_settings
from fishaware.config import ConfigError, from_mapping, load_yaml
from fishaware.types import FishObservations
from perception.bytetrack import ByteTracker
from perception.calibration import StereoCalibration
from perception.depth import observations_from_detections
from perception.runner import PerceptionConfig
from planner.config import PlannerConfig
from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.endpoint import SimAutopilot
from sim_tests.autopilot.modes import SubMode
from sim_tests.autopilot.received import ReceivedCommand
from sim_tests.autopilot.server import bound_port, open_endpoint
from sim_tests.closed_loop import (
    Faults,
    FaultyPlanner,
    garbage_observations,
    in_window,
    scenario_planner_config,
)
from sim_tests.metrics import MetricsRecorder
from sim_tests.scenario import ScenarioConfig, load_scenario
from sim_tests.world import World


def _drop(buf: bytes) -> None:
    """A transmitter that sends nothing (the downlink of a telemetry-loss fault)."""


def _bl(value: float | None) -> str:
    """A clearance for a status line: two decimals in body lengths, or n/a (no fish)."""
    return "n/a" if value is None else f"{value:.2f} BL"


def load(name_or_path: str) -> ScenarioConfig:
    """The scenario (a shipped name or a YAML file); raises ``ConfigError`` naming the file."""
    return load_scenario(name_or_path)


def planner_config(cfg: ScenarioConfig, base: PlannerConfig) -> PlannerConfig:
    """The planner's pen and depth limits from the scenario (the closed loop's own rule)."""
    return scenario_planner_config(cfg, base)


class SimWorld:
    """A scenario's world and its simulated ArduSub, stepped on sim time on a thread.

    Args:
        cfg: the scenario.
        seed: random seed (None: the scenario's).
        fish: run the observation model and hand each frame's observations to ``publish``.
        physics_dt_s: autopilot / vehicle step, s (sim); ``tick_period_s`` must be a multiple.
        tick_period_s: the controller's tick period, s (sim): the lockstep gate's spacing.
        max_rate: at most this many sim seconds per wall second.
        lockstep_timeout_s: wall time the world waits at the gate for a command before it
            counts an overrun and runs on freely until the next command, s.
        lead_ticks: 1 (the default) lets the world step on towards the next tick while the
            controller computes this one (it stops one step short of the tick after, until the
            next tick's status has arrived), so a command lands within one tick of sim time (a
            real vehicle's latency) and world and graph overlap; 0 holds the world at each tick
            until its status has arrived (the SIL suite's ``SimClock``; slower in one shared
            process).
        faults: faults to inject, in sim time (None: none).
    """

    def __init__(
        self,
        cfg: ScenarioConfig,
        seed: int | None = None,
        fish: bool = True,
        physics_dt_s: float = 0.02,
        tick_period_s: float = 0.1,
        max_rate: float = 1.0,
        lockstep_timeout_s: float = 2.0,
        lead_ticks: int = 1,
        faults: Faults | None = None,
    ) -> None:
        if not physics_dt_s > 0:
            raise ValueError(f"SimWorld.physics_dt_s: expected > 0, found {physics_dt_s}")
        ratio = tick_period_s / physics_dt_s
        if not (ratio >= 1 and abs(ratio - round(ratio)) < 1e-6):
            raise ValueError(
                f"SimWorld.tick_period_s: expected a multiple of physics_dt_s ({physics_dt_s} s), "
                f"found {tick_period_s}"
            )
        if not max_rate > 0:
            raise ValueError(f"SimWorld.max_rate: expected > 0, found {max_rate}")
        if not lockstep_timeout_s > 0:
            raise ValueError(
                f"SimWorld.lockstep_timeout_s: expected > 0, found {lockstep_timeout_s}"
            )
        if lead_ticks not in (0, 1):
            raise ValueError(f"SimWorld.lead_ticks: expected 0 or 1, found {lead_ticks}")
        self.cfg = cfg
        self.seed = cfg.seed if seed is None else int(seed)
        self.world = World(cfg, self.seed)
        self.fish = fish
        self.physics_dt_s = physics_dt_s
        self.tick_period_s = tick_period_s
        self.max_rate = max_rate
        self.lockstep_timeout_s = lockstep_timeout_s
        # Sim time is a step count: /clock in whole nanoseconds, so the nodes' timers (rcl
        # compares integer nanoseconds) fire exactly on the steps that are planner ticks.
        self._dt_ns = round(physics_dt_s * 1e9)
        self._tick_steps = round(ratio)
        # The gate past a command: its tick (the planner's timer fires on multiples of the
        # period: it was created at sim time 0), then the next tick, plus with lead_ticks 1 all
        # but the last step before the tick after that: the world cannot pass a tick whose
        # command has not arrived, so the planner's clock never skips a tick.
        self._lead_steps = self._tick_steps + lead_ticks * (self._tick_steps - 1)
        self._steps = 0
        self._gate = math.inf  # the last step the world may reach; inf: run freely
        self._cv = threading.Condition()
        self.calib = StereoCalibration.from_rig(cfg.rig)
        self.pcfg = PerceptionConfig()
        self.bytetrack = ByteTracker(self.pcfg.tracker)
        self.recorder = MetricsRecorder(cfg)
        self.conn = open_endpoint("udpin:127.0.0.1:0")
        self.client_url = f"udpout:127.0.0.1:{bound_port(self.conn)}"
        self.autopilot = SimAutopilot(
            self.world.vehicle, True, SimAutopilotConfig(), self.conn, 0.0
        )
        self.faults = faults or Faults()
        self._rng = np.random.default_rng(self.seed + 7919)
        self._pilot_switched = False
        self._rebooted = False
        self._downlink = self.conn.write
        self.received = _received_log(self.autopilot)
        self.ticks: list[dict[str, Any]] = []
        self.controller_events: Callable[[], list[tuple[float, str, str]]] = list
        self.controller_counts: Callable[[], dict[str, Any]] = dict
        self.publish: Callable[[FishObservations], None] = lambda obs: None
        self.publish_clock: Callable[[int], None] = lambda ns: None
        self.progress: Callable[[], float] = lambda: 0.0
        self.complete: Callable[[], bool] = lambda: False
        self.command_wall_s: list[float] = []
        self.command_stamp_s: list[float] = []
        self.frames = 0
        self.lockstep_overruns = 0
        self.gate_wait_wall_s = 0.0
        self.error: BaseException | None = None
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._wall0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="sim-world", daemon=True)
        self._stopped = False
        self.metrics_out: Path | None = None

    def now(self) -> float:
        """Sim time, s (the graph's ``/clock`` and the MAVLink link's clock)."""
        return self._steps * self._dt_ns * 1e-9

    def start(self) -> SimWorld:
        """Start stepping."""
        self._wall0 = time.monotonic()
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # reported in the metrics and by stop()
            self.error = exc

    def _loop(self) -> None:
        dt = self.physics_dt_s
        env_dt = max(self.cfg.dt_s, dt)
        frame_dt = 1.0 / self.cfg.rig.fps
        step_wall = dt / self.max_rate
        next_env, last_env, next_frame = env_dt, 0.0, 0.0
        pace = time.monotonic()  # wall time the next step is due
        self.publish_clock(0)
        while not self._stop.is_set():
            if not self._wait_gate(self._steps + 1):
                return
            pace += step_wall
            spare = pace - time.monotonic()
            if spare > 0:
                time.sleep(spare)
            # A step let through late (the gate held it) may catch up at most one tick.
            pace = max(pace, time.monotonic() - self._tick_steps * step_wall)
            with self.lock:
                self._steps += 1
                t = self.now()
                self._faults(t)
                self.autopilot.step(t, dt)
                w = self.world
                if t + 1e-9 >= next_env:  # fish, current and metrics at the scenario's dt
                    w.step_environment(t - last_env)
                    self.recorder.record(
                        t, t - last_env, w.vehicle_shape(), w.vehicle.yaw_rad, w.school,
                        w.static_objects, self.progress(),
                    )  # fmt: skip
                    last_env = t
                    next_env += env_dt
                obs = None
                if self.fish and t + 1e-9 >= next_frame:
                    next_frame += frame_dt
                    obs = self._camera(t)
            self.publish_clock(self._steps * self._dt_ns)
            if obs is not None:
                self.frames += 1
                self.publish(obs)

    def _wait_gate(self, step: int) -> bool:
        """Wait until the world may reach ``step``; False when stopped.

        While it waits, ``/clock`` is published again every 0.1 s of wall time (a clock
        subscription is best-effort, depth 1). After ``lockstep_timeout_s`` the gate opens
        (one overrun) until the next command sets it again.
        """
        t0 = time.monotonic()
        republish = t0 + 0.1
        with self._cv:
            while step > self._gate and not self._stop.is_set():
                now = time.monotonic()
                if now - t0 > self.lockstep_timeout_s:
                    self.lockstep_overruns += 1
                    self._gate = math.inf
                    break
                if now >= republish:
                    republish = now + 0.1
                    self.publish_clock(self._steps * self._dt_ns)
                self._cv.wait(0.02)
            self.gate_wait_wall_s += time.monotonic() - t0
        return not self._stop.is_set()

    def _faults(self, t: float) -> None:
        """Apply the fault schedule at sim time ``t`` (with ``lock`` held, before the step)."""
        f = self.faults
        ap = self.autopilot
        reboot_s = f.autopilot_reboot_at_s
        rebooting = reboot_s is not None and reboot_s <= t < reboot_s + f.reboot_duration_s
        if rebooting and not self._rebooted:
            self._rebooted = True
            ap.reboot(t)
        # reboot: deaf (what arrives meanwhile is lost, not read later) and mute; telemetry
        # loss: the downlink only (commands still reach the autopilot)
        ap.connection = None if rebooting else self.conn
        if rebooting:
            while self.conn.recv_msg() is not None:
                pass
        mute = rebooting or in_window(f.telemetry_loss_s, t)
        self.conn.write = _drop if mute else self._downlink
        switch_s = f.pilot_mode_switch_at_s
        if switch_s is not None and t >= switch_s and not self._pilot_switched:
            self._pilot_switched = True
            ap.mode = SubMode.MANUAL
            ap.guided = None
            ap.events.append((t, "pilot switched to MANUAL"))

    def _camera(self, t: float) -> FishObservations | None:
        """One camera frame at sim time ``t`` (None in a blackout), garbage added if asked."""
        if in_window(self.faults.camera_blackout_s, t):
            return None
        obs = self._perceive(t)
        if in_window(self.faults.garbage_observations_s, t):
            obs = garbage_observations(obs, self._rng)
        return obs

    def _perceive(self, t: float) -> FishObservations:
        """One camera frame at sim time ``t`` through the fast perception path."""
        dets = self.world.observe()
        left = self.bytetrack.step(dets.left)
        obs = observations_from_detections(self.calib, left, dets.right, self.pcfg.depth)
        return dataclasses.replace(obs, stamp_s=t)

    def on_command(self, stamp_s: float) -> None:
        """The controller reported a command sent on the link, stamped ``stamp_s`` (sim)."""
        self.command_wall_s.append(time.monotonic())
        self.command_stamp_s.append(stamp_s)

    def record_tick(self, report: TickReport) -> None:
        """Keep one controller tick for the metrics' trace (the controller node's thread)."""
        d, sent = report.decision, report.sent
        speed = None if sent is None else float(np.linalg.norm(sent.velocity_m_s))
        self.ticks.append(
            {"t_s": d.now_s, "kind": d.kind.value, "mode": d.mode.value, "sent_speed_m_s": speed}
        )

    def on_tick(self, stamp_s: float) -> None:
        """The controller's status for its tick at ``stamp_s`` (sim) arrived: move the gate.

        The gate moves to the controller's next tick (``lead_ticks`` 0) or to one step before
        the tick after that (1).
        """
        step = round(stamp_s * 1e9 / self._dt_ns)
        tick_step = step - step % self._tick_steps  # the tick this status reports
        with self._cv:
            self._gate = max(tick_step + self._lead_steps, self._steps)
            self._cv.notify_all()

    def stop(self) -> None:
        """Stop stepping, write ``metrics_out`` (if set) and close the socket (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        try:
            if self.metrics_out is not None:
                m = self.write_metrics(self.metrics_out)
                print(
                    f"fishaware ros: metrics in {self.metrics_out}: progress "
                    f"{m['task_progress']:.3f}, min clearance "
                    f"{_bl(m['min_clearance_body_lengths'])}, commands {m['ros']['commands']} at "
                    f"{m['ros']['command_rate_hz']:.2f} Hz (sim), {m['ros']['sim_s']:.1f} s sim "
                    f"in {m['ros']['wall_s']:.1f} s wall, lockstep overruns "
                    f"{m['ros']['lockstep_overruns']}",
                    flush=True,
                )
        finally:
            self.conn.close()

    def metrics(self) -> dict[str, Any]:
        """The SIL metrics of the run so far, plus the graph's command figures (``ros``)."""
        with self.lock:
            wall = time.monotonic() - self._wall0
            m = self.recorder.result(
                self.world.school, self.seed, wall, self.complete(), self.world.static_objects
            )
            events = [list(e) for e in self.autopilot.events]
            end = (bool(self.autopilot.armed), self.autopilot.mode.name)
            sim_s = self.now()
            received = [dataclasses.asdict(r) for r in self.received()]
        m["controller"] = "ros_graph"
        # The commands' stamps (sim time: the controller's ticks that sent one), as the SIL
        # suite measures its rate; the wall-clock arrival times add DDS delivery, executor
        # scheduling and the lockstep's stretching of wall time (reported, not a bound).
        m["ros"] = command_figures(np.asarray(self.command_stamp_s))
        arrival = command_figures(np.asarray(self.command_wall_s))
        m["ros"]["wall_arrival_command_rate_hz"] = arrival["command_rate_hz"]
        m["ros"]["wall_arrival_max_command_gap_s"] = arrival["max_command_gap_s"]
        m["ros"].update(
            {
                "observation_frames": self.frames,
                "sim_s": sim_s,
                "wall_s": wall,
                "real_time_factor": sim_s / wall if wall > 0 else 0.0,
                "lockstep_overruns": self.lockstep_overruns,
                "gate_wait_wall_s": self.gate_wait_wall_s,
                "autopilot_events": events,
                "end_armed": end[0],
                "end_mode": end[1],
                "error": None if self.error is None else repr(self.error),
                "ticks": list(self.ticks),
                "controller_events": [list(e) for e in self.controller_events()],
                "controller_counts": self.controller_counts(),
                "received": received,
            }
        )
        return m

    def write_metrics(self, path: str | Path) -> dict[str, Any]:
        """Write ``metrics()`` as JSON to ``path``; returns it."""
        m = self.metrics()
        Path(path).write_text(json.dumps(m, indent=2, default=float) + "\n")
        return m


def command_figures(arrival_s: np.ndarray) -> dict[str, Any]:
    """Command count, rate over the first..last time (Hz) and the longest gap (s)."""
    n = len(arrival_s)
    span = float(arrival_s[-1] - arrival_s[0]) if n > 1 else 0.0
    gaps = np.diff(arrival_s)
    return {
        "commands": n,
        "command_rate_hz": (n - 1) / span if span > 0 else 0.0,
        "max_command_gap_s": float(gaps.max()) if len(gaps) else None,
        "command_gap_p99_s": float(np.percentile(gaps, 99)) if len(gaps) else None,
        "command_span_s": span,
    }


class SimFishNode(Node):
    """The simulator's ROS side: ``/clock`` and its fish observations; the controller's ticks.

    The observations go out on the perception node's topic with its message (a structured
    ``PointCloud2`` in ``camera_left_optical_frame``, ``convert.observation_cloud``). Each
    controller status (``/fishaware/status``) moves the lockstep gate; each ``cmd_vel`` (what
    the controller's link sent) is counted.
    """

    def __init__(self, sim: SimWorld, name: str = "sim_world") -> None:
        super().__init__(name)
        self.sim = sim
        self._pub = self.create_publisher(PointCloud2, common.OBSERVATIONS, common.STATE_QOS)
        self.create_subscription(DiagnosticArray, common.STATUS, self._on_status, 20)
        self.create_subscription(TwistStamped, common.CMD_VEL, self._on_command, 20)
        self._clock_pub = self.create_publisher(Clock, "/clock", common.COMMAND_QOS)
        sim.publish = self._publish
        sim.publish_clock = self._publish_clock

    def _on_status(self, msg: Any) -> None:
        self.sim.on_tick(convert.stamp_to_s(msg.header.stamp))

    def _on_command(self, msg: Any) -> None:
        self.sim.on_command(convert.stamp_to_s(msg.header.stamp))

    def _publish_clock(self, ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
        self._clock_pub.publish(msg)

    def _publish(self, obs: FishObservations) -> None:
        self._pub.publish(fill_message(PointCloud2(), convert.observation_cloud(obs)))


def _received_log(ap: SimAutopilot) -> Callable[[], list[ReceivedCommand]]:
    """What reached the autopilot, oldest first: its own command log (``SimAutopilot.received``)."""
    return lambda: list(ap.received())


def load_faults(path: str | None) -> Faults:
    """``--faults FILE``: a mapping of ``Faults`` keys (sim-time windows); ConfigError naming it."""
    if path is None:
        return Faults()
    return from_mapping(Faults, load_yaml(path), path)


def scenario_plant(
    settings: Settings,
    scenario: ScenarioConfig,
    seed: int | None = None,
    rate: float = 1.0,
    fish: bool = True,
    faults: Faults | None = None,
    metrics_out: str | Path | None = None,
) -> tuple[Plant, SimWorld]:
    """The graph's plant in ``scenario``'s world, on sim time (and the world, for its metrics).

    The scenario's rig, vehicle body, mission and pen (the planner's pen and depth limits, the
    closed loop's rule) replace the settings'. The world starts stepping when the launcher
    connects; the controller's ticks then drive the lockstep gate, and a planner-failure fault
    wraps the controller's planner (sim-time window, as in the closed loop).
    """
    settings = dataclasses.replace(
        settings,
        rig=scenario.rig,
        vehicle_body=scenario.vehicle.body,
        mission=scenario.mission,
        planner=planner_config(scenario, settings.planner),
    )
    faults = faults or Faults()
    sim = SimWorld(
        scenario, seed, fish=fish, tick_period_s=1.0 / settings.runtime.rate_hz, max_rate=rate,
        faults=faults,
    )  # fmt: skip
    sim.metrics_out = None if metrics_out is None else Path(metrics_out)

    def connect() -> VehicleLink:
        sim.start()
        return connect_link(sim.client_url, settings.mavlink, sim.now, position_wait_s=5.0)

    def nodes(controller: ControllerNode | None) -> list[Node]:
        if controller is not None:
            _watch(sim, controller, faults)
        return [SimFishNode(sim)]

    return Plant(settings, connect, nodes, sim.stop, use_sim_time=True), sim


def _watch(sim: SimWorld, node: ControllerNode, faults: Faults) -> None:
    """Let the world read the controller's progress and trace; inject the planner fault."""
    c = node.runtime.controller
    if faults.planner_failure_s is not None:
        c.planner = FaultyPlanner(c.planner, faults.planner_failure_s, True)  # type: ignore[assignment]

    def progress() -> float:
        r = node.last_report
        return 0.0 if r is None else float(r.progress)

    sim.progress = progress
    sim.complete = lambda: progress() >= 1.0
    sim.controller_events = lambda: list(c.supervisor.events)
    sim.controller_counts = lambda: {
        "planner_fallbacks": c.counters.planner_fallbacks,
        "observation_frames": c.counters.observation_frames,
        "frames_without_pose": c.counters.frames_without_pose,
        "kinds": dict(c.counters.kinds),
        "tracker_rejected": {k: int(v) for k, v in c.tracker.rejected.items() if v},
        "commands_sent": node.runtime.counters.commands_sent,
        "commands_withheld": node.runtime.counters.commands_withheld,
        "observation_messages_refused": node.refused_messages,
    }
    node.on_tick.append(sim.record_tick)


def bare_plant(settings: Settings) -> Plant:
    """``--scenario none``: a simulated ArduSub alone (a vehicle at 5 m depth), on wall clock."""
    from sim_tests.autopilot import start_sim_autopilot

    server = start_sim_autopilot()

    def connect() -> VehicleLink:
        return connect_link(server.client_url, settings.mavlink)

    return Plant(settings, connect, close=server.stop)


def run(args: Any) -> int:
    """``fishaware ros launch --sim``: build the simulator's side, hand it to the launcher."""
    from bridge.ros import launch

    try:
        if args.url is not None:
            raise ValueError("--sim: expected no --url (the simulator is the vehicle), found one")
        settings = load_settings(args.config)
        if str(args.scenario).lower() == "none":
            if args.metrics_out is not None or args.faults is not None:
                raise ValueError("--metrics-out/--faults: need --sim with a scenario, not none")
            plant = bare_plant(settings)
        else:
            plant, _sim = scenario_plant(
                settings, load(args.scenario), args.seed, args.rate, args.detector is None,
                load_faults(args.faults), args.metrics_out,
            )  # fmt: skip
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"fishaware ros: {exc}", file=sys.stderr)
        return 2
    return launch.run(args, plant)
