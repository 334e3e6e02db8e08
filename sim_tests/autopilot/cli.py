"""``fishaware sim-autopilot``: a simulated ArduSub on a socket, in real time, for any GCS.

Without ``--scenario`` the vehicle floats alone at 5 m depth. With one (a shipped name or a
YAML file, loaded by ``sim_tests.scenario.load_scenario``) the autopilot flies that scenario's
vehicle from its start pose in its world, whose fish and current advance in real time too.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from fishaware.config import ConfigError
from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.failsafe import Fault
from sim_tests.autopilot.server import read_signing_key, start_sim_autopilot

if TYPE_CHECKING:
    from sim_tests.world import World

BARE_START_M = (0.0, 0.0, 5.0)
"""Where the vehicle starts without a scenario (north, east, down), m."""
_FAILSAFES = (("failsafe_pilot", "pilot input"), ("failsafe_gcs", "GCS heartbeat"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Command-line options of ``fishaware sim-autopilot``."""
    parser.add_argument(
        "--url",
        default="udpin:127.0.0.1:14550",
        help="udpin:/udpout:/tcpin:/tcp: URL to serve (port 0 = any free; default: %(default)s)",
    )
    parser.add_argument(
        "--scenario",
        help="simulator scenario (a shipped name, e.g. net_inspection, or a YAML file): fly "
        "its vehicle in its pen, fish and current; default: a bare vehicle at 5 m depth",
    )
    parser.add_argument(
        "--seed", type=int, help="random seed of the scenario's world (default: the scenario's)"
    )
    parser.add_argument(
        "--position",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the vehicle has a position estimate (DVL/USBL: GUIDED, POSHOLD, "
        "LOCAL_POSITION_NED); --no-position: depth only (ALT_HOLD + MANUAL_CONTROL)",
    )
    parser.add_argument(
        "--udp-latest-only",
        action="store_true",
        help="udpin: reply only to the address heard last (as mavlink-router does)",
    )
    parser.add_argument(
        "--release",
        default="4.7",
        choices=("4.7", "4.5"),
        help="ArduSub release whose parameter names to use",
    )
    parser.add_argument("--signing-key", help="MAVLink 2 signing key file")
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        choices=[f.value for f in Fault],
        help="start with this hardware fault (repeatable): its ArduSub failsafe is raised, "
        "as a preflight should report",
    )
    parser.add_argument("--duration-s", type=float, default=0.0, help="stop after (0 = never)")
    parser.add_argument("--status-period-s", type=float, default=5.0, help="status line period")


def _world(args: argparse.Namespace) -> tuple[World, str]:
    from sim_tests.scenario import load_scenario
    from sim_tests.world import World

    cfg = load_scenario(args.scenario)
    seed = cfg.seed if args.seed is None else args.seed
    world = World(cfg, seed)
    return world, (
        f"scenario {cfg.name} (seed {seed}): {cfg.school.n_fish} fish, pen radius "
        f"{cfg.pen.radius_m:g} m"
    )


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted (or ``--duration-s``); prints a status line periodically."""
    key = read_signing_key(args.signing_key) if args.signing_key else None
    cfg = SimAutopilotConfig(release=args.release)
    world: World | None = None
    what = "bare vehicle"
    if args.scenario:
        try:
            world, what = _world(args)
        except ConfigError as exc:
            print(f"sim-autopilot: {exc}")
            return 2
    start = None if world is not None else np.array(BARE_START_M)
    server = start_sim_autopilot(
        args.position,
        args.url,
        cfg,
        start_position_m=start,
        signing_key=key,
        udp_latest_only=args.udp_latest_only,
        world=world,
    )
    for fault in args.fault:
        server.set_fault(fault)
    print(
        f"simulated ArduSub on {server.url} (GCS connects to {server.client_url}); {what}; "
        f"position estimate: {'yes' if args.position else 'no'}"
        + (f"; faults: {', '.join(args.fault)}" if args.fault else ""),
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
            print(_status_line(server.snapshot(), time.monotonic() - t0), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


def _status_line(s: dict[str, Any], t_s: float) -> str:
    p = np.asarray(s["position_m"])
    line = (
        f"t={t_s:6.1f} s mode {s['mode']:<9} armed {s['armed']!s:<5} "
        f"NED ({p[0]:+.2f}, {p[1]:+.2f}, {p[2]:+.2f}) m "
        f"yaw {math.degrees(float(s['yaw_rad'])):+.0f} deg"
    )
    raised = [name for key, name in _FAILSAFES if s.get(key)] + list(s.get("faults", []))
    if raised:
        line += f" failsafe: {', '.join(raised)}"
    if s.get("world_t_s") is not None:
        c = np.asarray(s["current_m_s"])
        line += (
            f" | world t={float(s['world_t_s']):.1f} s, nearest fish "
            f"{float(s['nearest_fish_m']):.2f} m, current "
            f"({c[0]:+.2f}, {c[1]:+.2f}) m/s"
        )
    return line
