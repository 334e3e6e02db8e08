"""The full graph under ``--sim`` closes the loop on a short scenario, within the SIL bounds.

``fishaware ros launch --sim --scenario SHORT`` runs in its own process: the scenario's world
and the simulated ArduSub step on sim time there (``/clock``, every node on ``use_sim_time``,
the world held at each controller tick until its status arrived), the observation model's fish
reach the graph on the perception node's topic, and the controller node (the runtime's control
core and the MAVLink link) flies the mission. The test client, on sim time too, watches the
topics until the controller reports the mission complete, sends one SIGINT and reads the
metrics the launcher wrote. The bounds are those of the SIL suite (``sim_tests/test_sil.py``),
counted in sim time: command rate >= 9.0 Hz with no gap over 0.6 s, task progress >= 0.95,
hull-to-fish clearance >= 1.0 BL. Wall-clock figures (how long the run took, command
arrivals) are printed, not asserted: the lockstep makes a loaded host run slower, not worse.
"""

import json
import time

import numpy as np
import pytest
import yaml

from tests.ros.graph_helpers import ROOT, start_launch, stop_launch, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _short_scenario(path):
    """net_inspection cut to 10 deg of arc (about 4 m of transect) and 40 s."""
    d = yaml.safe_load((ROOT / "sim_tests/scenarios/net_inspection.yaml").read_text())
    d["name"] = "net_inspection_short"
    d["duration_s"] = 40.0
    d["mission"]["end_deg"] = -10.0
    path.write_text(yaml.safe_dump(d))
    return path


def test_sim_graph_flies_a_short_transect_within_the_sil_bounds(tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2

    from bridge.ros import common, convert

    metrics_path = tmp_path / "metrics.json"
    proc = start_launch(
        "--sim", "--scenario", str(_short_scenario(tmp_path / "short.yaml")),
        "--metrics-out", str(metrics_path), "--duration", "240",
    )  # fmt: skip
    rclpy.init()
    node = Node("sim_loop_client", parameter_overrides=[Parameter("use_sim_time", value=True)])
    cmd_s, obs, tracks, progress, work, clock_s = [], [], [], [0.0], {}, []

    def _on_diag(msg):
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if "work_ms" in values:
                work[st.name.split("/")[-1]] = f"{values['rate_hz']} Hz, {values['work_ms']} ms"
            if st.name == "fishaware/controller" and "progress" in values:
                progress[0] = float(values["progress"])

    def _on_obs(msg):
        now_s = node.get_clock().now().nanoseconds * 1e-9
        obs.append((msg.header.frame_id, now_s - convert.stamp_to_s(msg.header.stamp), msg.width))

    node.create_subscription(DiagnosticArray, common.DIAGNOSTICS, _on_diag, common.STATE_QOS)
    node.create_subscription(
        TwistStamped,
        common.CMD_VEL,
        lambda m: cmd_s.append(convert.stamp_to_s(m.header.stamp)),
        100,  # deep: a client busy with other topics must still count every command
    )
    node.create_subscription(PointCloud2, common.OBSERVATIONS, _on_obs, common.STATE_QOS)
    node.create_subscription(
        Clock, "/clock", lambda m: clock_s.append(convert.stamp_to_s(m.clock)), common.STATE_QOS
    )
    node.create_subscription(
        PointCloud2, common.FISH, lambda m: tracks.append(m.width), common.STATE_QOS
    )
    t0 = time.monotonic()
    try:
        done = wait_for(node, lambda: progress[0] >= 1.0 or proc.poll() is not None, 240.0)
        took_s = time.monotonic() - t0
        wait_for(node, lambda: False, 1.0)  # the vehicle holds at the end
    finally:
        node.destroy_node()
        rclpy.shutdown()
        code, _stop_s, out = stop_launch(proc, timeout_s=15.0)
    print(out[-2000:])
    assert code == 0, out[-3000:]
    assert done and progress[0] >= 1.0, f"mission not complete after {took_s:.0f} s: {progress}"
    m = json.loads(metrics_path.read_text())
    ros = m["ros"]
    cmd = np.asarray(cmd_s)
    client_rate = (len(cmd) - 1) / (cmd[-1] - cmd[0])
    client_gap = float(np.diff(cmd).max())
    lag = np.array([o[1] for o in obs])
    print(
        f"mission complete after {took_s:.1f} s wall, {ros['sim_s']:.1f} s sim (real-time "
        f"factor {ros['real_time_factor']:.2f}, world held at the gate "
        f"{ros['gate_wait_wall_s']:.1f} s wall, lockstep overruns {ros['lockstep_overruns']}): "
        f"progress "
        f"{m['task_progress']:.3f}, min clearance {m['min_clearance_body_lengths']:.2f} BL, below "
        f"standoff {m['time_below_standoff_fraction']:.1%}, startles {m['startle_events']}, path "
        f"{m['path_length_m']:.2f} m; commands {ros['commands']} at {ros['command_rate_hz']:.2f} "
        f"Hz sim (gaps between stamps: p99 {ros['command_gap_p99_s']:.3f} s, max "
        f"{ros['max_command_gap_s']:.3f} s) in the graph, {len(cmd)} at {client_rate:.2f} Hz "
        f"(max stamp gap {client_gap:.3f} s) at the client; wall-clock arrivals "
        f"{ros['wall_arrival_command_rate_hz']:.2f} Hz, max gap "
        f"{ros['wall_arrival_max_command_gap_s']:.3f} s; observation frames "
        f"{ros['observation_frames']} published, {len(obs)} received (median age "
        f"{1e3 * np.median(lag):.1f} ms sim), fish tracks up to {max(tracks, default=0)}; node "
        f"rate (wall), work: {work}"
    )
    assert ros["error"] is None
    # Time was the world's: /clock reached the client and ran the length of the mission.
    assert clock_s and clock_s[-1] >= 0.9 * ros["sim_s"] - 2.0
    # The SIL suite's bounds, in sim time (the commands' stamps: the controller's ticks).
    assert ros["command_rate_hz"] >= 9.0 and client_rate >= 9.0
    assert ros["max_command_gap_s"] <= 0.6 and client_gap <= 0.6
    assert m["mission_complete"] and m["task_progress"] >= 0.95
    assert m["min_clearance_body_lengths"] >= 1.0  # hull to fish body, in its body lengths
    # The loop was closed through the fish: observations on the perception node's topic, in
    # the left optical frame, stamped with the frame's sim time, became tracks the planner got.
    assert len(obs) >= 0.5 * 25.0 * ros["sim_s"]  # the rig's 25 fps, less discovery
    assert {o[0] for o in obs} == {convert.CAMERA_FRAME}
    assert np.median(lag) < 0.1 and lag.min() > -0.05  # the client's clock is /clock too
    assert max(tracks) >= 1 and sum(o[2] for o in obs) > 0
    # The launcher's stop handed the vehicle back: zero setpoint, disarmed, still in GUIDED.
    assert ros["end_mode"] == "GUIDED" and not ros["end_armed"]


@pytest.mark.parametrize(("lead_ticks", "held_s"), [(1, 0.18), (0, 0.1)])
def test_sim_world_holds_sim_time_at_the_gate_until_the_command_or_the_timeout(lead_ticks, held_s):
    """The lockstep gate in isolation: no graph, ticks handed to ``on_tick`` directly."""
    from sim_tests.ros_sim import SimWorld, load

    sim = SimWorld(
        load("net_inspection"), fish=False, lockstep_timeout_s=1.0, lead_ticks=lead_ticks
    )
    clock_ns = []
    sim.publish_clock = clock_ns.append
    sim.start()
    try:
        sim.on_tick(0.0)  # the tick at 0 reported: the world may not pass the gate
        time.sleep(0.6)
        assert sim.now() == pytest.approx(held_s, abs=1e-12)
        assert sim.lockstep_overruns == 0
        sim.on_tick(0.1 + 1e-4)  # the tick at 0.1 reported (stamped a little late)
        time.sleep(0.5)
        assert sim.now() == pytest.approx(held_s + 0.1, abs=1e-12)
        time.sleep(0.9)  # no command for over lockstep_timeout_s: one overrun, then free
        assert sim.lockstep_overruns == 1 and sim.now() > held_s + 0.2
    finally:
        sim.stop()
    assert all(ns % 20_000_000 == 0 for ns in clock_ns)  # /clock on the 20 ms physics steps
    assert clock_ns == sorted(clock_ns)
