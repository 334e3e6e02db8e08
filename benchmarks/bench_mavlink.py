"""MAVLink link against the simulated ArduSub: command-to-motion lag, speed tracking, link loss.

Everything runs over real loopback UDP: ``ArduSubLink`` (the bridge) <-> ``SimAutopilot``
(served in real time at 50 Hz by ``start_sim_autopilot``), as the runtime flies it.

- Step responses on both command paths: GUIDED + SET_POSITION_TARGET_LOCAL_NED (vehicle with a
  position estimate) and ALT_HOLD + MANUAL_CONTROL (without one; the default stick mapping).
  For each axis a body-frame step is streamed at 10 Hz for ``--step-s`` seconds, then stopped.
  Measured on the simulator's ground truth (sampled at 100 Hz), from the first command sent:
  lag to 10 % / 50 % / 90 % of the command, achieved / commanded speed over the last second,
  and stop lag (stop sent -> below 10 %). "telemetry" is the achieved speed the bridge itself
  sees in ``VehicleState`` (horizontal speed only with a position estimate).
- Link loss: the autopilot stops answering (paused); time to ``status().up`` False and to the
  ``on_link(False)`` report, and the recovery time after it resumes. The same for a reboot
  (a new autopilot process on the same UDP port) and for a TCP server restart.

Run: ``.venv/bin/python benchmarks/bench_mavlink.py [--step-s 3] [--trials 5]`` (about a
minute; the machine's cores are shared, so spread across trials matters more than the mean).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from bridge.mavlink.ardusub import ArduSubLink
from bridge.mavlink.config import MavlinkConfig
from bridge.mavlink.link import CommandPath
from fishaware.frames import Frame
from fishaware.types import VelocityCommand
from sim_tests.autopilot import start_sim_autopilot
from sim_tests.autopilot.server import AutopilotServer

AXES = {"surge": 0.3, "sway": 0.2, "heave": 0.2, "yaw": 0.3}
"""Step size per axis: m/s (surge, sway, heave down) or rad/s (yaw)."""


@dataclass(frozen=True, slots=True)
class Step:
    """One step response, measured on the simulator's truth."""

    path: str
    axis: str
    commanded: float
    lag_10_s: float
    lag_50_s: float
    lag_90_s: float
    achieved: float
    telemetry: float
    stop_lag_s: float


def _truth_speed(snap: dict, axis: str) -> float:
    if axis == "yaw":
        return float(snap["yaw_rate_rad_s"])
    if axis == "heave":
        return float(snap["world_velocity_m_s"][2])
    return float(snap["body_velocity_m_s"][0 if axis == "surge" else 1])


def _telemetry_speed(link: ArduSubLink, axis: str) -> float:
    st = link.latest_state(0.5)
    if st is None:
        return math.nan
    if axis == "yaw":
        return st.yaw_rate_rad_s
    v = st.velocity_m_s
    if axis == "heave":
        return float(v[2])
    if not st.position_valid:
        return math.nan  # no horizontal velocity without a position estimate
    c, s = math.cos(st.yaw_rad), math.sin(st.yaw_rad)
    return float(c * v[0] + s * v[1]) if axis == "surge" else float(-s * v[0] + c * v[1])


class _Sampler:
    """Ground truth of one axis at ``rate_hz`` on a thread: (monotonic time, speed) pairs."""

    def __init__(self, srv: AutopilotServer, axis: str, rate_hz: float = 100.0) -> None:
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, args=(srv, axis, 1.0 / rate_hz), daemon=True)
        self._t.start()

    def _run(self, srv: AutopilotServer, axis: str, period: float) -> None:
        while not self._stop.is_set():
            self.samples.append((time.monotonic(), _truth_speed(srv.snapshot(), axis)))
            time.sleep(period)

    def stop(self) -> np.ndarray:
        self._stop.set()
        self._t.join()
        return np.array(self.samples)


def _first_after(arr: np.ndarray, t0: float, pred: np.ndarray) -> float:
    idx = np.flatnonzero((arr[:, 0] >= t0) & pred)
    return float(arr[idx[0], 0] - t0) if len(idx) else math.nan


def step(link: ArduSubLink, srv: AutopilotServer, path: str, axis: str, step_s: float) -> Step:
    """Stream one body-frame step on ``axis`` for ``step_s``, stop, and measure."""
    speed = AXES[axis]
    vel = np.zeros(3)
    if axis != "yaw":
        vel[{"surge": 0, "sway": 1, "heave": 2}[axis]] = speed
    cmd = VelocityCommand(0.0, Frame.BODY_FRD, vel, speed if axis == "yaw" else 0.0, "bench")
    sampler = _Sampler(srv, axis)
    tele: list[tuple[float, float]] = []
    t0 = time.monotonic()
    while (t := time.monotonic()) - t0 < step_s:
        if not link.send_velocity(cmd):
            raise RuntimeError(f"{link.url}: command withheld during the {path} {axis} step")
        tele.append((t, _telemetry_speed(link, axis)))
        time.sleep(0.1)
    t_stop = time.monotonic()
    link.stop()
    time.sleep(2.5)
    truth = sampler.stop()
    v = truth[:, 1] / speed  # fraction of the command
    on = truth[:, 0] < t_stop
    tail = (truth[:, 0] >= t_stop - 1.0) & on
    tele_arr = np.array(tele)
    tele_tail = tele_arr[tele_arr[:, 0] >= t_stop - 1.0, 1]
    return Step(
        path,
        axis,
        speed,
        _first_after(truth, t0, (v >= 0.1) & on),
        _first_after(truth, t0, (v >= 0.5) & on),
        _first_after(truth, t0, (v >= 0.9) & on),
        float(np.mean(truth[tail, 1])),
        float(np.mean(tele_tail)) if np.isfinite(tele_tail).all() else math.nan,
        _first_after(truth, t_stop, np.abs(v) < 0.1),
    )


def steps(position: bool, step_s: float) -> list[Step]:
    """All axes on the path a vehicle with / without a position estimate gets."""
    srv = start_sim_autopilot(position)
    cfg = MavlinkConfig(path="auto")
    link = ArduSubLink(srv.client_url, cfg)
    try:
        link.connect(5.0)
        time.sleep(0.5)  # telemetry at the requested 10 Hz
        path = link.engage()
        name = "GUIDED" if path == CommandPath.GUIDED else "ALT_HOLD+MC"
        out = [step(link, srv, name, axis, step_s) for axis in AXES]
        link.disarm()
        return out
    finally:
        link.close()
        srv.stop()


def _wait(pred, timeout_s: float) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if pred():
            return time.monotonic() - t0
        time.sleep(0.005)
    return math.nan


def _pause_trial() -> tuple[float, float, float]:
    """(silent -> status down, silent -> on_link(False), resume -> fresh state), s."""
    events: list[tuple[float, bool]] = []
    srv = start_sim_autopilot(True)
    link = ArduSubLink(srv.client_url, on_link=lambda up: events.append((time.monotonic(), up)))
    try:
        link.connect(5.0)
        time.sleep(0.5)
        t0 = time.monotonic()
        srv.pause()
        detect = _wait(lambda: not link.status().up, 3.0)
        srv.resume()
        back = _wait(lambda: link.latest_state(0.3) is not None, 3.0)
        down = [t for t, up in events if not up]
        return detect, down[0] - t0 if down else math.nan, back
    finally:
        link.close()
        srv.stop()


def _restart_trial(scheme: str) -> float:
    """A new autopilot on the same port 0.5 s after the loss: its start -> link up + state, s."""
    srv = start_sim_autopilot(True, f"{scheme}:127.0.0.1:0")
    link = ArduSubLink(srv.client_url)
    srv2 = None
    try:
        link.connect(5.0)
        time.sleep(0.3)
        srv.stop()
        _wait(lambda: not link.status().up, 3.0)
        time.sleep(0.5)
        srv2 = start_sim_autopilot(True, srv.url)
        return _wait(lambda: link.status().up and link.latest_state(0.3) is not None, 6.0)
    finally:
        link.close()
        if srv2 is not None:
            srv2.stop()


def loss_trials(trials: int) -> dict[str, list[float]]:
    """Pause / reboot / TCP-restart trials: detection, report and recovery times, s."""
    res: dict[str, list[float]] = {k: [] for k in ("detect", "report", "back", "reboot", "tcp")}
    for _ in range(trials):
        detect, report, back = _pause_trial()
        res["detect"].append(detect)
        res["report"].append(report)
        res["back"].append(back)
    for _ in range(max(1, trials // 2)):
        res["reboot"].append(_restart_trial("udpin"))
        res["tcp"].append(_restart_trial("tcpin"))
    return res


def _f(x: float, unit: str = "") -> str:
    return "   -  " if not math.isfinite(x) else f"{x:6.2f}{unit}"


def main() -> int:
    """Run the benchmark and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step-s", type=float, default=3.0, help="length of each step, s")
    ap.add_argument("--trials", type=int, default=5, help="link-loss trials")
    args = ap.parse_args()
    t_all = time.monotonic()
    rows = steps(True, args.step_s) + steps(False, args.step_s)
    print(f"\nStep responses (body frame, {args.step_s:g} s at 10 Hz; truth sampled at 100 Hz)")
    print(
        "path         axis   command   lag10 s  lag50 s  lag90 s  achieved  ratio  "
        "telemetry  stop lag s"
    )
    for r in rows:
        unit = "rad/s" if r.axis == "yaw" else "m/s  "
        print(
            f"{r.path:<12} {r.axis:<6} {r.commanded:4.2f} {unit} {_f(r.lag_10_s)}   "
            f"{_f(r.lag_50_s)}   {_f(r.lag_90_s)}   {r.achieved:6.3f}  "
            f"{r.achieved / r.commanded:5.2f}   {_f(r.telemetry)}     {_f(r.stop_lag_s)}"
        )
    res = loss_trials(args.trials)
    print(f"\nLink loss and recovery (link_timeout_s {MavlinkConfig().link_timeout_s:g} s)")
    print("event                                         n   mean s   min s   max s")
    labels = {
        "detect": "autopilot silent -> status().up False",
        "report": "autopilot silent -> on_link(False)",
        "back": "autopilot resumes -> fresh state",
        "reboot": "UDP reboot on same port -> link up + state",
        "tcp": "TCP server restart -> link up + state",
    }
    for key, label in labels.items():
        a = np.array(res[key])
        ok = a[np.isfinite(a)]
        fails = len(a) - len(ok)
        stats = f"{ok.mean():7.2f} {ok.min():7.2f} {ok.max():7.2f}" if len(ok) else "   never"
        print(f"{label:<44} {len(a):2d} {stats}" + (f"  ({fails} never)" if fails else ""))
    print(f"\n(total {time.monotonic() - t_all:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
