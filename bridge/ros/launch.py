"""``fishaware ros launch [--sim]``: the whole node graph in one process.

All nodes share one ``MultiThreadedExecutor`` (each node's callbacks stay serialised, nodes run
in parallel). One SIGINT/SIGTERM shuts the executor down, stops the vehicle through the link
and closes it (the signals are taken synchronously by the main thread, see ``wait_for_stop``).
Without ``--sim`` the graph reads a recording (``--source``: the perception node reads it
directly when there is a ``--detector``, unless ``--image-topics`` puts it on the camera topics
through a stereo_source node) or subscribes to camera topics published by someone else, and
talks to the autopilot at ``--url``; with ``--sim`` it
starts the simulated ArduSub on a free loopback port and flies it: in a scenario's world
(``--scenario``, default net_inspection; ``sim_tests/ros_sim.py``), whose fish reach the graph
from the observation model on the perception node's topic and whose metrics go to
``--metrics-out`` at stop, or (``--scenario none``) as a bare vehicle at 5 m depth.
With a scenario the graph runs on sim time: every node has ``use_sim_time`` (one global
parameter override at ``rclpy.init``), the world publishes ``/clock`` and holds it at each of
the planner's ticks until the tick's command has arrived (lockstep, at most ``--rate`` sim
seconds per wall second), and the MAVLink link's stamps and timeouts read the same sim time.
``--duration`` is wall time.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from typing import Any

from fishaware.config import ConfigError, from_mapping, load_yaml

_DEFAULT_CONFIG = "fishaware/config/default.yaml"
#: The planner node's tick rate, Hz (the simulator's lockstep gate follows it).
PLANNER_RATE_HZ = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``fishaware ros launch`` options."""
    sub = parser.add_subparsers(dest="ros_command", metavar="ROS_COMMAND", required=True)
    p = sub.add_parser("launch", help="start the whole node graph (Ctrl-C stops it)")
    p.add_argument("--sim", action="store_true", help="fly the simulated ArduSub")
    p.add_argument("--config", default=None, help="config YAML (default: the shipped one)")
    p.add_argument("--source", default=None, help="video / side-by-side video / image folder")
    p.add_argument("--right", default=None, help="right video when --source is the left one")
    p.add_argument("--fps", type=float, default=25.0, help="recording frame rate, Hz")
    p.add_argument("--loop", action="store_true", help="restart the recording at its end")
    p.add_argument(
        "--image-topics",
        action="store_true",
        help="with --source and --detector: publish the recording on the image topics (a "
        "stereo_source node) for the perception node to subscribe to, instead of the "
        "perception node reading it directly (no images over DDS)",
    )
    p.add_argument(
        "--detector",
        default=None,
        help="fin detector: an ONNX file, or module:factory returning a perception Detector",
    )
    p.add_argument("--url", default=None, help="autopilot link URL (pymavlink syntax)")
    p.add_argument("--no-vehicle", action="store_true", help="start without a vehicle link")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument(
        "--scenario",
        default="net_inspection",
        help="--sim: the simulator scenario whose world the simulated ArduSub flies (a shipped "
        "name or a YAML file; its rig, vehicle, mission and pen replace the config's), with "
        "fish observations from its observation model unless --detector is given; 'none': a "
        "bare vehicle at 5 m depth and no fish source",
    )
    p.add_argument("--seed", type=int, default=None, help="--sim: the world's random seed")
    p.add_argument(
        "--rate",
        type=float,
        default=1.0,
        help="--sim with a scenario: at most this many sim seconds per wall second (the graph "
        "runs on sim time in lockstep with the planner's ticks, so a slow host runs slower)",
    )
    p.add_argument(
        "--metrics-out",
        default=None,
        help="--sim with a scenario: write the run's metrics (sim_tests/metrics.py) here at stop",
    )


def _config(path: str | None) -> dict[str, Any]:
    if path is None:
        from importlib.resources import files

        text = files("fishaware").joinpath("config/default.yaml")
        import yaml

        return dict(yaml.safe_load(text.read_text()) or {})
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(path, "", "a mapping of sections", data)
    return data


def _section(data: dict[str, Any], name: str, cls: type[Any], source: str) -> Any:
    return from_mapping(cls, data.get(name, {}), source, name)


def _detector(spec: str | None) -> Any:
    if spec is None:
        return None
    if spec.endswith(".onnx"):
        from perception.onnx_detector import OnnxDetector

        return OnnxDetector(spec)
    module, _, attr = spec.partition(":")
    if not attr:
        raise ValueError(f"--detector: expected FILE.onnx or module:factory, found {spec!r}")
    return getattr(importlib.import_module(module), attr)()


def build_nodes(args: argparse.Namespace) -> tuple[list[Any], list[Any]]:
    """The graph's nodes and the resources to close after it (links, servers)."""
    from bridge.ros import nodes
    from bridge.ros.perception_node import PerceptionNode
    from bridge.ros.source import StereoSource
    from estimation.config import EstimationConfig
    from fishaware.mission import MissionConfig
    from fishaware.rig import StereoRigConfig, VehicleBodyConfig
    from perception.calibration import StereoCalibration
    from perception.routes import RoutesConfig
    from perception.runner import PerceptionConfig
    from planner.config import PlannerConfig

    src = args.config or "default config"
    data = _config(args.config)
    rig = _section(data, "rig", StereoRigConfig, src)
    body = _section(data, "vehicle_body", VehicleBodyConfig, src)
    planner_cfg = _section(data, "planner", PlannerConfig, src)
    mission = _section(data, "mission", MissionConfig, src)
    detector = _detector(args.detector)
    sim, glue = None, None
    if uses_sim_time(args):
        # Loaded by name: bridge never imports sim_tests (import-linter), the CLI loads it.
        glue = importlib.import_module("sim_tests.ros_sim")
        scenario = glue.load(args.scenario)
        rig, body, mission = scenario.rig, scenario.vehicle.body, scenario.mission
        planner_cfg = glue.planner_config(scenario, planner_cfg)
        sim = glue.SimWorld(
            scenario, args.seed, fish=detector is None, tick_period_s=1.0 / PLANNER_RATE_HZ,
            max_rate=args.rate,
        )  # fmt: skip
        if args.metrics_out is not None:
            sim.metrics_out = args.metrics_out
    elif args.metrics_out is not None:
        raise ValueError("--metrics-out: needs --sim with a scenario")
    planner = nodes.PlannerNode(planner_cfg, body, mission, PLANNER_RATE_HZ)
    graph: list[Any] = [
        nodes.FishTrackerNode(
            _section(data, "estimation", EstimationConfig, src),
            rig,
            planner_cfg.standoff_body_lengths,
        ),
        planner,
        nodes.AnnotatedImageNode(),
    ]
    calib = StereoCalibration.from_rig(rig)
    direct = detector is not None and args.source is not None and not args.image_topics
    if detector is not None:
        # The runtime's perception stage: perception.route picks the depth route.
        graph.append(
            PerceptionNode(
                detector, calib, _section(data, "perception", PerceptionConfig, src),
                _section(data, "perception_routes", RoutesConfig, src),
                source=args.source if direct else "", source_right=args.right or "",
                source_fps=args.fps, source_loop=args.loop, config_source=src,
            )
        )  # fmt: skip
    if args.source is not None and not direct:
        recording = StereoSource(args.source, args.right, args.fps)
        frames = _looped(recording, args.fps) if args.loop else iter(recording)
        # On sim time the world publishes /clock; the source stamps frames with it.
        graph.append(nodes.StereoSourceNode(frames, calib, args.fps, publish_clock=sim is None))
    closers: list[Any] = []
    link = None
    if sim is not None and glue is not None:
        graph.append(glue.SimFishNode(sim))
        sim.progress, sim.complete = glue.progress_of(planner)
        closers.append(sim.start())  # stopped after the link: it writes the metrics
        link = _connect(sim.client_url, sim.now, position_wait_s=5.0)
    elif args.sim:
        ap = importlib.import_module("sim_tests.autopilot")
        server = ap.start_sim_autopilot()
        closers.append(server)
        link = _connect(server.client_url)
    elif args.url is not None:
        link = _connect(args.url)
    if link is not None:
        closers.insert(0, link)
        graph.append(nodes.MavlinkBridgeNode(link))
    return graph, closers


def _looped(recording: Any, fps: float) -> Any:
    """The recording's frames over and over, each pass stamped on after the last (``--loop``)."""
    import dataclasses

    offset_s = 0.0
    while True:
        n = 0
        for frame in recording:
            yield dataclasses.replace(frame, stamp_s=frame.stamp_s + offset_s)
            n += 1
        if n == 0:
            return
        offset_s += n / fps


def uses_sim_time(args: argparse.Namespace) -> bool:
    """Whether the graph runs on the simulator's ``/clock`` (``--sim`` with a scenario)."""
    return bool(args.sim) and str(args.scenario).lower() != "none"


def _connect(url: str, clock: Any = time.time, position_wait_s: float = 1.0) -> Any:
    """Connect, wait up to ``position_wait_s`` (wall) for a position estimate, engage.

    ``engage`` picks GUIDED only when LOCAL_POSITION_NED has arrived, and the streams are only
    requested once the first heartbeat is in: engaging at once would race them and fly
    ALT_HOLD + MANUAL_CONTROL on a vehicle that has a position estimate.
    """
    from bridge.mavlink.ardusub import ArduSubLink

    # Stamps on the ROS clock's timeline (system time, or sim time under --sim with a
    # scenario), so odometry and images compare; the link's timeouts count on it too.
    link = ArduSubLink(url, clock=clock)
    link.connect()
    deadline = time.monotonic() + position_wait_s
    while not link.telemetry.position_valid(link.now()) and time.monotonic() < deadline:
        time.sleep(0.05)
    link.engage()
    return link


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def wait_for_stop(duration_s: float | None, alive: Any, poll_s: float = 0.2) -> str:
    """Wait for SIGINT/SIGTERM, the end of ``duration_s`` or ``alive()`` turning false.

    The signals must be blocked in every thread (``pthread_sigmask`` before any thread starts);
    they are then taken here synchronously with ``sigtimedwait``, so no signal handler runs and
    nothing else can take them. A Python ``signal.signal`` handler is not enough: OSQP installs
    its own SIGINT handler for the duration of each solve, and a Ctrl-C landing in a solve
    would only interrupt that solve ("Solver interrupted").

    Returns:
        What ended the wait: the signal's name, ``"duration"`` or ``"executor died"``.
    """
    deadline = None if duration_s is None else time.monotonic() + duration_s
    while True:
        timeout_s = poll_s
        if deadline is not None:
            timeout_s = min(poll_s, deadline - time.monotonic())
            if timeout_s <= 0:
                return "duration"
        info = signal.sigtimedwait(_STOP_SIGNALS, timeout_s)
        if info is not None:
            return signal.Signals(info.si_signo).name
        if not alive():
            return "executor died"


def drain(executor: Any, timeout_s: float = 5.0) -> list[BaseException]:
    """Wait until a stopped executor's callbacks have finished; returns the errors they raised.

    rclpy Jazzy's ``Executor.shutdown`` does not wait for outstanding callbacks (it tests
    ``_is_shutdown`` right after setting it) and destroys its guard condition while the spin
    loop may still be using it; a ``MultiThreadedExecutor`` may also hold handlers queued in
    its thread pool. Shutting down or destroying nodes under them makes each fail with "cannot
    use Destroyable because destruction was requested". So the launcher ends its own spin loop,
    then waits here for the pool (``wait=True``), fetching each handler's exception, and only
    then shuts the executor down and destroys the nodes.
    """
    pool = getattr(executor, "_executor", None)
    if pool is not None:
        done = threading.Event()

        def _wait() -> None:
            pool.shutdown(wait=True)
            done.set()

        waiter = threading.Thread(target=_wait)
        waiter.start()
        done.wait(timeout_s)
    errors: list[BaseException] = []
    for task in list(getattr(executor, "_futures", [])):
        if task.done():
            exc = task.exception()
            if exc is not None:
                errors.append(exc)
    return errors


def run(args: argparse.Namespace) -> int:
    """Start the graph and spin until one Ctrl-C/SIGTERM (or ``--duration``).

    Returns 0 on a requested stop, 1 when the executor died (a callback raised), 2 on bad
    configuration or start-up failure.
    """
    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    # Block the stop signals before rclpy, DDS, the executor or the simulator start threads:
    # every thread inherits the mask, and only ``wait_for_stop`` takes them.
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    # Under --sim with a scenario every node of the graph runs on the world's /clock.
    ros_args = ["--ros-args", "-p", "use_sim_time:=true"] if uses_sim_time(args) else None
    rclpy.init(args=ros_args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    graph: list[Any] = []
    closers: list[Any] = []
    code = 0
    try:
        graph, closers = build_nodes(args)
        executor = MultiThreadedExecutor(num_threads=max(2, len(graph)))
        for node in graph:
            executor.add_node(node)
        stop = threading.Event()

        def _spin() -> None:  # executor.spin(), but ended by ``stop`` (see ``drain``)
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.1)

        spin = threading.Thread(target=_spin, name="ros-executor", daemon=True)
        spin.start()
        names = ", ".join(n.get_name() for n in graph)
        print(f"fishaware ros: running {names}; Ctrl-C stops", flush=True)
        why = wait_for_stop(args.duration, spin.is_alive)
        print(f"fishaware ros: stopping ({why})", flush=True)
        if why == "executor died":
            code = 1
        stop.set()
        spin.join(timeout=5.0)
        for exc in drain(executor):
            print(f"fishaware ros: a callback failed: {exc!r}", file=sys.stderr)
            code = 1
        executor.shutdown(timeout_sec=5.0)
    except (ConfigError, ValueError, RuntimeError, FileNotFoundError) as exc:
        print(f"fishaware ros: {exc}", file=sys.stderr)
        code = 2
    finally:
        for c in closers:  # the link first: it stops the vehicle, then closes
            for method in ("stop", "close"):
                fn = getattr(c, method, None)
                if fn is not None:
                    try:
                        fn()
                    except Exception as exc:
                        print(f"fishaware ros: closing {c!r}: {exc}", file=sys.stderr)
        for node in graph:
            node.destroy_node()
        if rclpy.ok():  # type: ignore[attr-defined]
            rclpy.shutdown()
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    if code == 0:
        print("fishaware ros: stopped", flush=True)
    return code
