"""``fishaware run`` on a recording with fish at the vehicle, against ``fishaware sim-autopilot``.

A recording is not a world: its fish keep their image positions whatever the vehicle does, so to
the tracker they follow it, and backing away from them never ends (issue 19 item 1: 21 m of
drift in 280 s). Here the recording's fish are 0.5-1.5 m ahead, the planner is starved of solver
work (every MPC solve falls back), and the run's config asks for a 1 m excursion bound, a 10 s
stall timeout and ``on_stall: end``. The run must keep the vehicle within the bound (read from the
autopilot's own positions in the ``.tlog``), warn about the fallbacks, declare the stall with
when and why, and end on it, disarmed.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fishaware.rig import StereoRigConfig
from perception.calibration import StereoCalibration
from sim_tests.render import WaterOptics
from sim_tests.render_recording import write_recording
from sim_tests.test_run_cli import _Process

pytestmark = [pytest.mark.sil, pytest.mark.slow]

MAX_EXCURSION_M, STALL_S = 1.0, 10.0


def _positions(run_dir: Path) -> np.ndarray:
    """(n, 3) every LOCAL_POSITION_NED the autopilot sent, from the run's .tlog, m."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(run_dir / "link.tlog"))
    out = []
    while (msg := conn.recv_match(type="LOCAL_POSITION_NED")) is not None:
        if msg.get_srcSystem() == 1:
            out.append((msg.x, msg.y, msg.z))
    conn.close()
    return np.array(out)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    calib = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.2)
    out = tmp_path_factory.mktemp("recording")
    return write_recording(
        out, calib, 20, seed=5, water=WaterOptics.clear(), n_fish=4, fps=5.0,
        speed_m_s=0.05, range_m=(0.5, 1.5),
    )  # fmt: skip


@pytest.fixture
def autopilot() -> Iterator[str]:
    ap = _Process("sim-autopilot", "--url", "udpin:127.0.0.1:0", "--status-period-s", "1")
    try:
        line = ap.wait_for("GCS connects to", 60.0)
        yield line.split("GCS connects to ")[1].split(")")[0]
    finally:
        ap.stop()


def test_run_among_following_fish_stays_bounded_warns_and_ends_on_the_stall(
    autopilot, recording, tmp_path
):
    mission = tmp_path / "mission.yaml"
    mission.write_text(
        "mission:\n  kind: waypoints\n  speed_m_s: 0.3\n  waypoints_m: [[0.0, 0.0, 7.5]]\n"
    )
    config = tmp_path / "config.yaml"
    config.write_text(
        "planner:\n  max_admm_iterations_per_tick: 1\n"
        f"runtime:\n  max_excursion_m: {MAX_EXCURSION_M}\n  stall_timeout_s: {STALL_S}\n"
        "  on_stall: end\n  fallback_window_s: 3.0\n"
        "run:\n  preflight_window_s: 1.0\n  status_period_s: 1.0\n"
    )
    out = tmp_path / "runs"
    run = _Process(
        "run", "--mavlink", autopilot, "--camera", str(recording), "--loop",
        "--calib", str(recording / "calib.yaml"), "--detector", f"ground-truth:{recording}",
        "--mission", str(mission), "--config", str(config), "--out", str(out),
        "--max-duration-s", "90",
    )  # fmt: skip
    rc = run.finish(180.0)
    print(run.output)
    assert rc == 1, run.output
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    summary = json.loads((run_dir / "run.json").read_text())
    print({k: summary[k] for k in ("result", "end", "stalled", "max_excursion_m", "progress")})
    print("fallback warnings:", summary["fallback_warnings"])
    # the stall: declared STALL_S after the mission last advanced, said, and the run ended on it
    s = summary["stalled"]
    assert s is not None and s["at_s"] - s["since_s"] == pytest.approx(STALL_S, abs=0.3)
    assert summary["result"].startswith("mission stalled: mission advanced less than 1 %")
    assert any("STALLED: mission advanced" in ln and "on_stall end" in ln for ln in run.lines)
    assert "disarmed" in summary["end"]
    # the fallbacks: every MPC solve was over its work budget, and the run said so
    w = summary["fallback_warnings"]
    assert w and w[0]["max_fraction"] > 0.2 and "over_budget" in w[0]["statuses"]
    assert any("WARNING planner fell back on" in ln for ln in run.lines)
    # the bound: the autopilot's own positions never went farther than the bound plus a coast
    positions = _positions(run_dir)
    horizontal = np.hypot(positions[:, 0] - positions[0, 0], positions[:, 1] - positions[0, 1])
    print(f"farthest horizontally from the start: {horizontal.max():.2f} m")
    assert summary["max_excursion_m"] <= MAX_EXCURSION_M + 0.35
    assert horizontal.max() <= MAX_EXCURSION_M + 0.35
