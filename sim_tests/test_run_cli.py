"""``fishaware run`` as a user starts it, against ``fishaware sim-autopilot`` in another process.

The camera is a short rendered recording (384x240 per camera, 5 fps, looped), the detector the
recording's ground truth, the calibration the recording's ``calib.yaml``. What the vehicle did
is read back from the run's ``.tlog`` (what went over the wire) and the autopilot's own status
lines.

The recording's camera did not move while it was rendered, so its fish stay where they are in
the image whatever the vehicle does: to the tracker they swim along with the vehicle. The
mission is therefore a 2.5 m descent (the fish, 3-5 m ahead, keep their distance) rather than a
run at them. The config raises the planner's solve budget to 0.4 s: the test machine's two
cores are shared with the rest of the suite, and an over-budget plan is (rightly) discarded.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from fishaware.rig import StereoRigConfig
from perception.calibration import StereoCalibration
from sim_tests.render import WaterOptics
from sim_tests.render_recording import write_recording

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
from pymavlink import mavutil

pytestmark = [pytest.mark.sil, pytest.mark.slow]

START_DEPTH_M, TARGET_DEPTH_M = 5.0, 7.5
REPO = Path(__file__).resolve().parents[1]


class _Process:
    """A ``python -m fishaware.cli ...`` child whose output is collected line by line."""

    def __init__(self, *args: str) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "fishaware.cli", *args],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._q.put(line)

    def wait_for(self, text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None and self._q.empty():
                    break
                continue
            if text in line:
                return line
        raise AssertionError(f"no {text!r} within {timeout_s} s; output:\n" + self.output)

    def finish(self, timeout_s: float) -> int:
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"still running after {timeout_s} s:\n{self.output}") from None
        self._t.join(timeout=5)
        return rc

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    calib = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.2)
    out = tmp_path_factory.mktemp("recording")
    return write_recording(
        out, calib, 20, seed=3, water=WaterOptics.clear(), n_fish=4, fps=5.0,
        speed_m_s=0.1, range_m=(3.0, 5.0),
    )  # fmt: skip


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("inputs")
    mission = d / "mission.yaml"
    mission.write_text(
        "mission:\n  kind: waypoints\n  speed_m_s: 0.3\n"
        f"  waypoints_m: [[0.0, 0.0, {TARGET_DEPTH_M}]]\n"
    )
    config = d / "config.yaml"
    config.write_text("planner:\n  time_budget_s: 0.4\nrun:\n  preflight_window_s: 1.0\n")
    return {"mission": mission, "config": config}


@pytest.fixture
def autopilot() -> Iterator[tuple[_Process, str]]:
    ap = _Process("sim-autopilot", "--url", "udpin:127.0.0.1:0", "--status-period-s", "0.5")
    try:
        line = ap.wait_for("GCS connects to", 60.0)
        url = line.split("GCS connects to ")[1].split(")")[0]
        yield ap, url
    finally:
        ap.stop()


def _run_args(url: str, recording: Path, files: dict[str, Path], out: Path) -> list[str]:
    return [
        "run", "--mavlink", url, "--camera", str(recording), "--loop",
        "--calib", str(recording / "calib.yaml"),
        "--detector", f"ground-truth:{recording}",
        "--mission", str(files["mission"]), "--config", str(files["config"]),
        "--out", str(out), "--max-duration-s", "90",
    ]  # fmt: skip


def _tlog(out: Path) -> dict[str, Any]:
    """What the run's .tlog says: our last setpoint, the vehicle's last heartbeat and position."""
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    conn = mavutil.mavlink_connection(str(run_dir / "link.tlog"))
    last: dict[str, Any] = {"setpoints": 0, "run_dir": run_dir}
    while (msg := conn.recv_match()) is not None:
        kind, src = msg.get_type(), msg.get_srcSystem()
        if kind == "SET_POSITION_TARGET_LOCAL_NED" and src == 255:
            last["setpoint"] = msg
            last["setpoints"] += 1
        elif kind == "HEARTBEAT" and src == 1:
            last["heartbeat"] = msg
        elif kind == "LOCAL_POSITION_NED" and src == 1:
            last["position"] = msg
    conn.close()
    return last


def _assert_stopped_and_disarmed(t: dict[str, Any]) -> None:
    sp, hb = t["setpoint"], t["heartbeat"]
    v = (sp.vx, sp.vy, sp.vz, sp.yaw_rate)
    armed = bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    print(f"last setpoint of {t['setpoints']}: v = {v}; last heartbeat armed = {armed}")
    assert v == (0.0, 0.0, 0.0, 0.0)
    assert not armed


def test_run_flies_a_short_mission_and_stops_the_vehicle(autopilot, recording, files, tmp_path):
    ap, url = autopilot
    run = _Process(*_run_args(url, recording, files, tmp_path))
    rc = run.finish(150.0)
    print(run.output)
    assert rc == 0, run.output
    assert "run: preflight ok" in run.output and "mission complete" in run.output
    t = _tlog(tmp_path)
    _assert_stopped_and_disarmed(t)
    p = t["position"]
    print(f"final position NED ({p.x:+.2f}, {p.y:+.2f}, {p.z:+.2f}) m; target depth "
          f"{TARGET_DEPTH_M} m")  # fmt: skip
    assert p.z == pytest.approx(TARGET_DEPTH_M, abs=0.3)
    summary = json.loads((t["run_dir"] / "run.json").read_text())
    cam = summary["camera_stats"]
    print("run.json:", {k: summary[k] for k in ("result", "end", "command_rate_hz", "progress")})
    print("camera:", cam, "frame->tick latency median", summary["frame_to_tick_latency_s_median"])
    assert summary["result"] == "mission complete" and summary["progress"] == 1.0
    assert "disarmed" in summary["end"]
    assert cam["perceived"] > 10 and summary["counters"]["observation_frames"] > 10
    assert (t["run_dir"] / "run.mcap").stat().st_size > 10_000
    time.sleep(1.2)  # the autopilot's own view, from its status line
    status = [ln for ln in ap.lines if ln.startswith("t=")][-1]
    print("autopilot:", status)
    assert "armed False" in status


def test_preflight_failure_refuses_to_start(recording, files, tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing answers there
    url = f"udpout:127.0.0.1:{port}"
    run = _Process(*_run_args(url, recording, files, tmp_path), "--connect-timeout-s", "1.5")
    rc = run.finish(60.0)
    print(run.output)
    assert rc == 1
    refusal = [ln for ln in run.lines if "preflight FAIL" in ln]
    assert refusal and url in refusal[0] and "not starting" in refusal[0]
    (run_dir,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert not (run_dir / "run.mcap").exists()  # nothing ran
    assert json.loads((run_dir / "run.json").read_text())["result"].startswith("preflight failed")


def test_ctrl_c_mid_run_stops_the_vehicle_and_exits_cleanly(autopilot, recording, files, tmp_path):
    ap, url = autopilot
    run = _Process(*_run_args(url, recording, files, tmp_path))
    run.wait_for("run: engaged", 90.0)
    time.sleep(3.0)  # moving by now
    run.proc.send_signal(signal.SIGINT)
    rc = run.finish(30.0)
    print(run.output)
    assert rc == 130
    assert "interrupted (SIGINT)" in run.output and "Traceback" not in run.output
    t = _tlog(tmp_path)
    _assert_stopped_and_disarmed(t)
    moved = [ln for ln in ap.lines if ln.startswith("t=") and "armed True" in ln]
    print("autopilot while armed:", moved[-1] if moved else None)
    assert moved  # it was flying when interrupted
    assert t["position"].z < TARGET_DEPTH_M - 0.3  # the mission was cut short
