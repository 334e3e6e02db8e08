"""``fishaware ros launch [--sim]``: the whole node graph in one process.

All nodes share one ``MultiThreadedExecutor`` (each node's callbacks stay serialised, nodes run
in parallel). SIGINT/SIGTERM shut the executor down, stop the vehicle through the link and
close it. Without ``--sim`` the graph reads a recording (``--source``) or subscribes to camera
topics published by someone else, and talks to the autopilot at ``--url``; with ``--sim`` it
starts the simulated ArduSub on a free loopback port and flies it.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from typing import Any

from fishaware.config import ConfigError, from_mapping, load_yaml

_DEFAULT_CONFIG = "fishaware/config/default.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``fishaware ros launch`` options."""
    sub = parser.add_subparsers(dest="ros_command", metavar="ROS_COMMAND", required=True)
    p = sub.add_parser("launch", help="start the whole node graph (Ctrl-C stops it)")
    p.add_argument("--sim", action="store_true", help="fly the simulated ArduSub")
    p.add_argument("--config", default=None, help="config YAML (default: the shipped one)")
    p.add_argument("--source", default=None, help="video / side-by-side video / image folder")
    p.add_argument("--right", default=None, help="right video when --source is the left one")
    p.add_argument("--fps", type=float, default=25.0, help="recording frame rate, Hz")
    p.add_argument(
        "--detector",
        default=None,
        help="fin detector: an ONNX file, or module:factory returning a perception Detector",
    )
    p.add_argument("--url", default=None, help="autopilot link URL (pymavlink syntax)")
    p.add_argument("--no-vehicle", action="store_true", help="start without a vehicle link")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")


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
    from bridge.ros.source import StereoSource
    from estimation.config import EstimationConfig
    from fishaware.mission import MissionConfig
    from fishaware.rig import StereoRigConfig, VehicleBodyConfig
    from perception.calibration import StereoCalibration
    from perception.depth import DepthConfig
    from planner.config import PlannerConfig

    src = args.config or "default config"
    data = _config(args.config)
    rig = _section(data, "rig", StereoRigConfig, src)
    body = _section(data, "vehicle_body", VehicleBodyConfig, src)
    planner_cfg = _section(data, "planner", PlannerConfig, src)
    graph: list[Any] = [
        nodes.FishTrackerNode(
            _section(data, "estimation", EstimationConfig, src),
            rig,
            planner_cfg.standoff_body_lengths,
        ),
        nodes.PlannerNode(planner_cfg, body, _section(data, "mission", MissionConfig, src)),
        nodes.AnnotatedImageNode(),
    ]
    calib = StereoCalibration.from_rig(rig)
    detector = _detector(args.detector)
    if detector is not None:
        depth = _section(data.get("perception", {}) or {}, "depth", DepthConfig, src)
        graph.append(nodes.PerceptionNode(detector, calib, depth))
    if args.source is not None:
        frames = iter(StereoSource(args.source, args.right, args.fps))
        graph.append(nodes.StereoSourceNode(frames, calib, args.fps))
    closers: list[Any] = []
    link = None
    if args.sim:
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


def _connect(url: str) -> Any:
    import time

    from bridge.mavlink.ardusub import ArduSubLink

    # Stamps on the ROS clock's timeline (system time), so odometry and images compare.
    link = ArduSubLink(url, clock=time.time)
    link.connect()
    link.engage()
    return link


def run(args: argparse.Namespace) -> int:
    """Start the graph and spin until Ctrl-C/SIGTERM (or ``--duration``)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    rclpy.init(args=None, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = threading.Event()

    def _signal(signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _signal)
    signal.signal(signal.SIGTERM, _signal)
    graph: list[Any] = []
    closers: list[Any] = []
    try:
        graph, closers = build_nodes(args)
        executor = MultiThreadedExecutor(num_threads=max(2, len(graph)))
        for node in graph:
            executor.add_node(node)
        spin = threading.Thread(target=executor.spin, daemon=True)
        spin.start()
        names = ", ".join(n.get_name() for n in graph)
        print(f"fishaware ros: running {names}; Ctrl-C stops", flush=True)
        stop.wait(args.duration)
        executor.shutdown(timeout_sec=2.0)
    except (ConfigError, ValueError, RuntimeError, FileNotFoundError) as exc:
        print(f"fishaware ros: {exc}", file=sys.stderr)
        return 2
    except ExternalShutdownException:
        pass
    finally:
        for c in closers:
            for method in ("stop", "close"):
                fn = getattr(c, method, None)
                if fn is not None:
                    try:
                        fn()
                    except Exception as exc:
                        print(f"fishaware ros: closing {c!r}: {exc}", file=sys.stderr)
        for node in graph:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    print("fishaware ros: stopped", flush=True)
    return 0
