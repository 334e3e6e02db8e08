"""``fishaware sim-autopilot``: a simulated ArduSub on a socket, in real time, for any GCS."""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.server import read_signing_key, start_sim_autopilot

# Built-in starting conditions (the simulator's scenario files are not wired here yet).
PRESETS: dict[str, tuple[bool, tuple[float, float, float]]] = {
    "default": (True, (0.0, 0.0, 5.0)),
    "dvl": (True, (0.0, 0.0, 5.0)),
    "no_position": (False, (0.0, 0.0, 5.0)),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Command-line options of ``fishaware sim-autopilot``."""
    parser.add_argument(
        "--url",
        default="udpin:127.0.0.1:14550",
        help="udpin:/udpout:/tcpin:/tcp: URL to serve (port 0 = any free)",
    )
    parser.add_argument(
        "--scenario",
        default="default",
        choices=sorted(PRESETS),
        help="starting condition: with a position estimate (DVL) or without",
    )
    parser.add_argument(
        "--release",
        default="4.7",
        choices=("4.7", "4.5"),
        help="ArduSub release whose parameter names to use",
    )
    parser.add_argument("--signing-key", help="MAVLink 2 signing key file")
    parser.add_argument("--duration-s", type=float, default=0.0, help="stop after (0 = never)")
    parser.add_argument("--status-period-s", type=float, default=5.0, help="status line period")


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted (or ``--duration-s``); prints a status line periodically."""
    position, start = PRESETS[args.scenario]
    key = read_signing_key(args.signing_key) if args.signing_key else None
    cfg = SimAutopilotConfig(release=args.release)
    server = start_sim_autopilot(
        position, args.url, cfg, start_position_m=np.array(start), signing_key=key
    )
    print(
        f"simulated ArduSub on {server.url} (GCS connects to {server.client_url}); "
        f"position estimate: {'yes' if position else 'no'}",
        flush=True,
    )
    t0 = time.monotonic()
    next_status = t0 + args.status_period_s
    try:
        while args.duration_s <= 0 or time.monotonic() - t0 < args.duration_s:
            time.sleep(0.1)
            if time.monotonic() < next_status:
                continue
            next_status += args.status_period_s
            s = server.snapshot()
            p = s["position_m"]
            print(
                f"t={time.monotonic() - t0:6.1f} s mode {s['mode']:<9} armed {s['armed']!s:<5} "
                f"NED ({p[0]:+.2f}, {p[1]:+.2f}, {p[2]:+.2f}) m "
                f"yaw {np.degrees(s['yaw_rad']):+.0f} deg",
                flush=True,
            )
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0
