"""``fishaware preflight URL [--motion-test]``: is this vehicle ready to be commanded?

Prints identity, firmware, mode, armed state, the failsafe parameters, whether a position
estimate exists (and so the command path), the telemetry rates and each failsafe the vehicle
reports, by name (``bridge.mavlink.failsafes``); exit code 0 only when ready. A disarmed vehicle
whose only failsafe is pilot input (ArduSub without an RC receiver, before anyone sent sticks)
gets neutral sticks for a moment and is judged again. ``--motion-test`` also arms, drives a
short bounded step on the available path, checks the reported motion goes the commanded way,
always stops and disarms (try/finally), and says which config keys the measurements belong in.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path

from bridge.mavlink.ardusub import TELEMETRY_IDS, ArduSubLink
from bridge.mavlink.config import MavlinkConfig
from bridge.mavlink.convert import decode_flight_sw_version
from bridge.mavlink.failsafes import (
    MAV_STATE_NAMES,
    Failsafe,
    failsafes_seen,
    unhealthy_sensors,
    waits_for_sticks,
)
from bridge.mavlink.link import CommandPath, LinkError
from bridge.mavlink.motion import Axis, MotionResult, step_response, velocity_loop_fit
from fishaware.config import ConfigError, load

FAILSAFE_PARAMS = ("FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "FS_PILOT_INPUT", "FS_PILOT_TIMEOUT")
GCS_SYSID_NAMES = ("MAV_GCS_SYSID", "SYSID_MYGCS")  # ArduSub 4.7, 4.5
MAX_SPEED_M_S = 0.3
STICKS_HZ = 10.0
STICKS_MIN_S = 1.0
"""Neutral sticks are fed at least this long before the vehicle is judged again, s."""
STICKS_MAX_S = 3.0
"""... and at most this long, waiting for a heartbeat sent after they arrived, s."""
HEARTBEAT_AFTER_S = 0.3
"""A heartbeat counts as 'after the sticks' when it arrived this long after the first one, s."""
PILOT_INPUT_CLEARED = (
    "pilot-input failsafe cleared by neutral sticks: the vehicle has no RC receiver; the "
    "controller keeps feeding sticks while engaged"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Command-line options of ``fishaware preflight``."""
    parser.add_argument("url", help="pymavlink URL, e.g. udpin:0.0.0.0:14550 or tcp:host:5760")
    parser.add_argument("--motion-test", action="store_true", help="arm and drive a short step")
    parser.add_argument("--timeout-s", type=float, default=5.0, help="heartbeat wait, s")
    parser.add_argument("--rate-window-s", type=float, default=2.0, help="rate window, s")
    parser.add_argument("--speed-m-s", type=float, default=0.2, help="motion-test speed, m/s")
    parser.add_argument("--duration-s", type=float, default=3.0, help="motion-test length, s")
    parser.add_argument("--config", type=Path, help="YAML with a 'mavlink' section")
    parser.add_argument("--signing-key", type=Path, help="MAVLink 2 signing key file")
    parser.add_argument("--tlog", type=Path, help="record the session here (default runs/)")


def _check(ok: bool, text: str, lines: list[str]) -> bool:
    lines.append(f"  [{'ok' if ok else 'FAIL'}] {text}")
    return ok


def run(args: argparse.Namespace) -> int:
    """Run the preflight; returns 0 when the vehicle is ready (and the motion test passed)."""
    if not 0.0 < args.speed_m_s <= MAX_SPEED_M_S or not 0.5 <= args.duration_s <= 5.0:
        print(
            f"preflight: --speed-m-s must be in (0, {MAX_SPEED_M_S}] and --duration-s in [0.5, 5]"
        )
        return 2
    try:
        cfg = load(MavlinkConfig, args.config, "mavlink") if args.config else MavlinkConfig()
    except ConfigError as exc:
        print(f"preflight: {exc}")
        return 2
    if args.signing_key:
        cfg = replace(cfg, signing_key_file=str(args.signing_key))
    tlog = args.tlog or Path("runs") / f"preflight-{time.strftime('%Y%m%d-%H%M%S')}.tlog"
    link = ArduSubLink(args.url, cfg, tlog_path=tlog)
    try:
        link.connect(args.timeout_s)
    except LinkError as exc:
        print(f"preflight: FAIL: {exc}")
        return 1
    try:
        ready, lines = readiness(link, cfg, args.rate_window_s)
        print("\n".join(lines))
        if args.motion_test and ready:
            ready = _motion_test(link, args.speed_m_s, args.duration_s)
        elif args.motion_test:
            print("motion test: skipped (vehicle not ready)")
        print(f"preflight: {'READY' if ready else 'NOT READY'} (tlog: {tlog})")
        return 0 if ready else 1
    except LinkError as exc:
        print(f"preflight: FAIL: {exc}")
        return 1
    finally:
        link.close()


#: The newest heartbeat (1 Hz) may be at most this old at the end of the preflight, s.
HEARTBEAT_MAX_AGE_S = 2.0


def readiness(link: ArduSubLink, cfg: MavlinkConfig, window_s: float) -> tuple[bool, list[str]]:
    """The preflight checks on a connected link: (ready, report lines with [ok]/[FAIL] marks).

    Used by ``fishaware preflight`` and by ``fishaware run`` before it engages.
    """
    tel = link.telemetry
    hb = tel.heartbeat
    lines = [f"autopilot at {link.url}"]
    ok = _check(
        hb.mav_type == 12 and hb.autopilot == 3,
        f"identity: type {hb.mav_type} (12 = submarine), autopilot {hb.autopilot} (3 = ArduPilot)",
        lines,
    )
    ver = link.request_autopilot_version()
    if ver is not None:
        major, minor, patch, kind = decode_flight_sw_version(ver.flight_sw_version)
        lines.append(f"  firmware: ArduSub {major}.{minor}.{patch} (type {kind})")
    else:
        lines.append("  firmware: not reported (no AUTOPILOT_VERSION)")
    lines.append(
        f"  mode: {tel.mode}, armed: {tel.armed}, system_status: {hb.system_status} "
        f"({MAV_STATE_NAMES.get(hb.system_status, 'unknown')})"
    )
    values = {name: link.get_param(name) for name in FAILSAFE_PARAMS}
    for name, value in values.items():
        lines.append(f"  {name} = {'missing' if value is None else f'{value:g}'}")
    gcs_name, gcs_id = next(
        ((n, v) for n in GCS_SYSID_NAMES if (v := link.get_param(n)) is not None), ("", None)
    )
    ok &= _check(
        gcs_id is not None and int(gcs_id) == cfg.gcs_sysid,
        f"GCS sysid {gcs_name or '(MAV_GCS_SYSID/SYSID_MYGCS missing)'} = {gcs_id} "
        f"matches ours ({cfg.gcs_sysid})",
        lines,
    )
    if values["FS_GCS_ENABLE"] == 0:
        lines.append("  [warn] FS_GCS_ENABLE = 0: the vehicle keeps going if this link dies")
    before = dict(tel.counts)
    time.sleep(window_s)
    rates = {
        k: (tel.counts.get(k, 0) - before.get(k, 0)) / window_s
        for k in ("HEARTBEAT", *TELEMETRY_IDS)
    }
    lines.append("  telemetry rates: " + ", ".join(f"{k} {v:.1f} Hz" for k, v in rates.items()))
    # ArduSub's heartbeat is 1 Hz: a rate over a window shorter than 2 s may count none, so the
    # check is its age (a window of 0.6 s saw 0.0 Hz from a healthy vehicle about once in three)
    hb_age_s = link.now() - tel.heartbeat_s
    ok &= _check(
        hb_age_s <= HEARTBEAT_MAX_AGE_S,
        f"heartbeat fresh (last {hb_age_s:.1f} s ago, <= {HEARTBEAT_MAX_AGE_S:g} s)",
        lines,
    )
    ok &= _check(
        rates["ATTITUDE"] >= 2.0 and rates["GLOBAL_POSITION_INT"] >= 2.0,
        "attitude and depth streamed (>= 2 Hz each)",
        lines,
    )
    has_pos = tel.position_valid(link.now())
    path = CommandPath.GUIDED if has_pos and cfg.path != "manual" else CommandPath.MANUAL_CONTROL
    how = (
        "GUIDED + SET_POSITION_TARGET_LOCAL_NED"
        if path == CommandPath.GUIDED
        else "ALT_HOLD + MANUAL_CONTROL"
    )
    lines.append(f"  position estimate: {'yes' if has_pos else 'no'} -> command path {how}")
    ok &= _failsafe_checks(link, lines)
    return bool(ok), lines


def _failsafe_checks(link: ArduSubLink, lines: list[str]) -> bool:
    """Name every failsafe the vehicle reports; feed neutral sticks to one that waits for them.

    Judged last, after the rate window, so SYS_STATUS and STATUSTEXTs have arrived.
    """
    tel = link.telemetry
    found = failsafes_seen(tel, -math.inf)
    cleared_by_sticks = False
    if found and not tel.armed and waits_for_sticks(found):
        found = _judge_with_neutral_sticks(link)
        cleared_by_sticks = not found
    for name in unhealthy_sensors(tel):
        lines.append(f"  [warn] SYS_STATUS: {name} present and enabled but unhealthy")
    if cleared_by_sticks:
        return _check(True, PILOT_INPUT_CLEARED, lines)
    if not found:
        return _check(True, "no failsafe (system_status, SYS_STATUS health, STATUSTEXT)", lines)
    for f in found:
        _check(False, f"failsafe raised: {f.describe()}", lines)
    return False


def _judge_with_neutral_sticks(link: ArduSubLink) -> tuple[Failsafe, ...]:
    """Feed neutral MANUAL_CONTROL at 10 Hz, then return the failsafes seen.

    For at least ``STICKS_MIN_S`` and until a heartbeat that left the vehicle after the first
    sticks arrived (at most ``STICKS_MAX_S``); the sticks still flow while it is judged, so
    the pilot-input failsafe cannot re-raise meanwhile.
    """
    t0 = link.now()
    while True:
        link.send_neutral_sticks()
        now = link.now()
        fresh = link.telemetry.heartbeat_s >= t0 + HEARTBEAT_AFTER_S
        if (now - t0 >= STICKS_MIN_S and fresh) or now - t0 >= STICKS_MAX_S:
            break
        time.sleep(1.0 / STICKS_HZ)
    return failsafes_seen(link.telemetry, -math.inf)


def _motion_test(link: ArduSubLink, speed_m_s: float, duration_s: float) -> bool:
    results: list[MotionResult] = []
    start_mode = link.telemetry.mode
    failed = ""
    try:
        path = link.engage()
        axes: tuple[Axis, ...] = ("surge", "heave") if path == CommandPath.GUIDED else ("heave",)
        for axis in axes:
            results.append(step_response(link, axis, speed_m_s, duration_s))
            time.sleep(0.5)
    except LinkError as exc:
        failed = f"motion test: FAIL: {exc}"
    finally:
        safe = _make_safe(link, start_mode)
    for r in results:
        print(
            f"motion test {r.axis}: commanded {r.commanded:.2f} m/s, achieved {r.achieved:.3f} "
            f"m/s ({100 * r.ratio:.0f} %), onset lag {r.onset_lag_s:.2f} s, 50 % lag "
            f"{r.lag_50_s:.2f} s, travel {r.displacement:+.3f} m, direction "
            f"{'ok' if r.direction_ok else 'WRONG'}"
        )
    if failed:
        print(failed)
    print("\n".join(safe))
    keys = velocity_loop_keys(results)
    if keys:
        print(
            "motion test: put these in your config under runtime.velocity_loop (first-order "
            "fit of the step: gain = achieved / commanded, tau from the 50 % lag):"
        )
        print("\n".join(f"  {k}: {v:.2f}" for k, v in keys.items()))
    return (
        not failed
        and bool(results)
        and all(r.direction_ok and math.isfinite(r.ratio) for r in results)
    )


VELOCITY_LOOP_KEYS: dict[Axis, tuple[str, str]] = {
    "surge": ("tau_horizontal_s", "gain_horizontal"),
    "sway": ("tau_horizontal_s", "gain_horizontal"),
    "heave": ("tau_vertical_s", "gain_vertical"),
}
"""The ``runtime.velocity_loop`` keys (time constant, gain) each measured axis gives."""
MAX_LOOP_GAIN = 1.0


def velocity_loop_keys(results: list[MotionResult]) -> dict[str, float]:
    """``runtime.velocity_loop`` values from step responses (first axis per key wins).

    A gain measured above 1 (noise on a loop that tracks) is given as 1.0, the config's limit.
    """
    keys: dict[str, float] = {}
    for r in results:
        names = VELOCITY_LOOP_KEYS.get(r.axis)
        fit = velocity_loop_fit(r)
        if names is None or fit is None or not r.direction_ok:
            continue
        tau_key, gain_key = names
        keys.setdefault(tau_key, fit[0])
        keys.setdefault(gain_key, min(fit[1], MAX_LOOP_GAIN))
    return keys


def _make_safe(link: ArduSubLink, start_mode: str) -> list[str]:
    """Stop, disarm (forcing if refused) and return to the starting mode; never raises.

    Returns the report lines, the last one saying how the vehicle was left.
    """
    out: list[str] = []
    for attempt in range(3):
        try:
            link.stop()
            if link.telemetry.armed:
                link.disarm(force=attempt > 0)
            break
        except LinkError as exc:
            out.append(f"motion test: disarm attempt {attempt + 1} failed: {exc}")
    try:
        if link.telemetry.mode != start_mode:
            link.set_mode(start_mode)
    except (LinkError, ValueError) as exc:
        out.append(f"motion test: could not restore mode {start_mode}: {exc}")
    out.append(
        f"motion test: vehicle left {'ARMED' if link.telemetry.armed else 'disarmed'}, "
        f"mode {link.telemetry.mode}"
    )
    return out
