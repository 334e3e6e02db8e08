"""The ``fishaware`` command: a thin dispatcher that imports only the subcommand it runs.

Each subcommand lives in its own package and exposes ``add_arguments(parser)`` and
``run(args) -> int``. Importing them lazily keeps ``fishaware --help`` fast and keeps heavy
dependencies (OpenCV, OSQP, rclpy) out of commands that do not need them.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

# name -> (module, one-line help). Add a line here when a package gains a subcommand.
COMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("sim_tests.cli_sim", "run a simulated scenario and write metrics, report and plots"),
    "plan-demo": ("planner.cli_plan", "the MPC flying a mission among synthetic fish"),
    "perceive": ("perception.cli_perceive", "3D fish positions from a stereo recording"),
    "evaluate": (
        "perception.evaluate_cli",
        "run several perception pipelines on recordings: the paper's tables and plots",
    ),
    "calib": ("perception.cli_calib", "check a stereo calibration: `fishaware calib check FILE`"),
    "ros": ("bridge.ros.launch", "ROS 2 Jazzy node graph: `fishaware ros launch [--sim]`"),
    "sim-autopilot": (
        "sim_tests.autopilot.cli",
        "serve a simulated ArduSub over MAVLink for any GCS",
    ),
    "preflight": ("bridge.mavlink.preflight", "check an ArduSub vehicle is ready to be commanded"),
    "run": ("bridge.run_cli", "drive a vehicle: camera -> perception -> tracker -> MPC -> MAVLink"),
    "tune": ("sim_tests.tune", "sweep standoff parameters over scenarios and seeds: Pareto table"),
}


def _env_defaults() -> None:
    # pymavlink reads these at import time; ardupilotmega over MAVLink 2 is what ArduSub speaks.
    os.environ.setdefault("MAVLINK20", "1")
    os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fishaware",
        description="Fish-aware ROV controller: perception, tracking, MPC, MAVLink, simulator.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    _env_defaults()
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help") or args[0] not in COMMANDS:
        parser = _top_parser()
        if args and args[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"fishaware: unknown command {args[0]!r}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0
    name = args[0]
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"fishaware {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    ns = parser.parse_args(args[1:])
    if name == "ros" and getattr(ns, "sim", False):
        # `ros launch --sim`: the simulator builds its side of the graph and hands it to the
        # launcher (bridge never imports sim_tests). Its imports start threads (BLAS, rclpy),
        # so the launcher's stop signals are blocked first: every thread inherits the mask.
        module.block_stop_signals()
        module = importlib.import_module("sim_tests.ros_sim")
    try:
        return int(module.run(ns))
    except KeyboardInterrupt:
        print("fishaware: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
