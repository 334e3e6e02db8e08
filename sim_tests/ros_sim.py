"""The simulator inside ``fishaware ros launch --sim``: world, simulated ArduSub, fish, metrics.

The launcher (``bridge/ros/launch.py``) loads this module by name only under ``--sim`` with a
scenario (``bridge`` never imports ``sim_tests``). ``SimWorld`` steps, on its own thread and in
real time (the ROS graph runs on the system clock), the same things in the same order as the
closed-loop simulation (``sim_tests/closed_loop.py``):

- the ``SimAutopilot`` flying ``world.vehicle`` over MAVLink on a free loopback UDP port (the
  graph's MAVLink bridge node connects to ``client_url``), every ``physics_dt_s``;
- ``world.step_environment`` (fish and current) and ``MetricsRecorder.record`` every scenario
  ``dt_s``;
- at the rig's frame rate, the observation model's fast perception path:
  ``world.observe()`` -> ByteTrack on the left boxes -> ``observations_from_detections``, the
  result stamped on the graph's ROS clock and handed to ``publish`` (``SimFishNode`` puts it on
  the perception node's topic, ``/fishaware/observations``, as the perception node would).

``SimFishNode`` also counts the ``TwistStamped`` commands on ``/fishaware/cmd_vel``, so the
metrics written at stop (``SimWorld.write_metrics``) say whether the graph held its command rate.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from bridge.ros import common, convert
from bridge.ros.messages import fill_message
from fishaware.types import FishObservations
from perception.bytetrack import ByteTracker
from perception.calibration import StereoCalibration
from perception.depth import observations_from_detections
from perception.runner import PerceptionConfig
from planner.config import PlannerConfig
from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.endpoint import SimAutopilot
from sim_tests.autopilot.server import bound_port, open_endpoint
from sim_tests.closed_loop import _planner_config
from sim_tests.metrics import MetricsRecorder
from sim_tests.scenario import ScenarioConfig, load_scenario
from sim_tests.world import World


def load(name_or_path: str) -> ScenarioConfig:
    """The scenario (a shipped name or a YAML file); raises ``ConfigError`` naming the file."""
    return load_scenario(name_or_path)


def planner_config(cfg: ScenarioConfig, base: PlannerConfig) -> PlannerConfig:
    """The planner's pen and depth limits from the scenario (the closed loop's own rule)."""
    return _planner_config(cfg, base)


class SimWorld:
    """A scenario's world and its simulated ArduSub, stepped in real time on a thread.

    Args:
        cfg: the scenario.
        seed: random seed (None: the scenario's).
        fish: run the observation model and hand each frame's observations to ``publish``.
        physics_dt_s: autopilot / vehicle step, s.
        clock: the graph's clock (the stamps of the published observations), s.
    """

    def __init__(
        self,
        cfg: ScenarioConfig,
        seed: int | None = None,
        fish: bool = True,
        physics_dt_s: float = 0.02,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not physics_dt_s > 0:
            raise ValueError(f"SimWorld.physics_dt_s: expected > 0, found {physics_dt_s}")
        self.cfg = cfg
        self.seed = cfg.seed if seed is None else int(seed)
        self.world = World(cfg, self.seed)
        self.fish = fish
        self.physics_dt_s = physics_dt_s
        self.clock = clock
        self.calib = StereoCalibration.from_rig(cfg.rig)
        self.pcfg = PerceptionConfig()
        self.bytetrack = ByteTracker(self.pcfg.tracker)
        self.recorder = MetricsRecorder(cfg)
        self.conn = open_endpoint("udpin:127.0.0.1:0")
        self.client_url = f"udpout:127.0.0.1:{bound_port(self.conn)}"
        self.autopilot = SimAutopilot(
            self.world.vehicle, True, SimAutopilotConfig(), self.conn, time.monotonic()
        )
        self.publish: Callable[[FishObservations], None] = lambda obs: None
        self.progress: Callable[[], float] = lambda: 0.0
        self.complete: Callable[[], bool] = lambda: False
        self.command_wall_s: list[float] = []
        self.command_stamp_s: list[float] = []
        self.frames = 0
        self.overruns = 0
        self.error: BaseException | None = None
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._wall0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="sim-world", daemon=True)
        self._stopped = False
        self.metrics_out: Path | None = None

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
        t = 0.0
        next_env, last_env, next_frame = env_dt, 0.0, 0.0
        t0 = time.monotonic()
        while not self._stop.is_set():
            with self.lock:
                t += dt
                self.autopilot.step(t0 + t, dt)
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
                    obs = self._perceive()
            if obs is not None:
                self.frames += 1
                self.publish(obs)
            spare = t0 + t - time.monotonic()
            if spare > 0:
                time.sleep(spare)
            else:
                self.overruns += 1

    def _perceive(self) -> FishObservations:
        """One camera frame through the fast perception path, stamped on the graph's clock."""
        dets = self.world.observe()
        left = self.bytetrack.step(dets.left)
        obs = observations_from_detections(self.calib, left, dets.right, self.pcfg.depth)
        return dataclasses.replace(obs, stamp_s=self.clock())

    def on_command(self, stamp_s: float) -> None:
        """One ``TwistStamped`` command arrived, stamped ``stamp_s`` by the planner's tick."""
        self.command_wall_s.append(time.monotonic())
        self.command_stamp_s.append(stamp_s)

    def stop(self) -> None:
        """Stop stepping, write ``metrics_out`` (if set) and close the socket (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        try:
            if self.metrics_out is not None:
                m = self.write_metrics(self.metrics_out)
                print(
                    f"fishaware ros: metrics in {self.metrics_out}: progress "
                    f"{m['task_progress']:.3f}, min clearance "
                    f"{m['min_clearance_body_lengths']} BL, commands {m['ros']['commands']} at "
                    f"{m['ros']['command_rate_hz']:.2f} Hz",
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
        m["controller"] = "ros_graph"
        # The planner's ticks (the commands' stamps), as the SIL suite measures its rate; the
        # arrival times add the DDS delivery and the executor's scheduling.
        m["ros"] = command_figures(np.asarray(self.command_stamp_s))
        arrival = command_figures(np.asarray(self.command_wall_s))
        m["ros"]["arrival_command_rate_hz"] = arrival["command_rate_hz"]
        m["ros"]["arrival_max_command_gap_s"] = arrival["max_command_gap_s"]
        m["ros"].update(
            {
                "observation_frames": self.frames,
                "world_overruns": self.overruns,
                "autopilot_events": events,
                "end_armed": end[0],
                "end_mode": end[1],
                "error": None if self.error is None else repr(self.error),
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
    """The simulator's ROS side: publishes its fish observations, counts the graph's commands.

    The observations go out on the perception node's topic with its message (a structured
    ``PointCloud2`` in ``camera_left_optical_frame``, ``convert.observation_cloud``).
    """

    def __init__(self, sim: SimWorld, name: str = "sim_world") -> None:
        super().__init__(name)
        self.sim = sim
        self._pub = self.create_publisher(PointCloud2, common.OBSERVATIONS, common.STATE_QOS)
        self.create_subscription(
            TwistStamped,
            common.CMD_VEL,
            self._on_command,
            common.COMMAND_QOS,
        )
        sim.publish = self._publish
        sim.clock = lambda: float(self.get_clock().now().nanoseconds) * 1e-9

    def _on_command(self, msg: Any) -> None:
        self.sim.on_command(convert.stamp_to_s(msg.header.stamp))

    def _publish(self, obs: FishObservations) -> None:
        self._pub.publish(fill_message(PointCloud2(), convert.observation_cloud(obs)))


def progress_of(planner_node: Any) -> tuple[Callable[[], float], Callable[[], bool]]:
    """Mission progress and completion as the planner node's mission tracker sees them."""

    def progress() -> float:
        m = planner_node.mission
        return 0.0 if m is None else float(m.progress())

    return progress, lambda: progress() >= 1.0
