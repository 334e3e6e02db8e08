"""Bridge <-> simulated ArduSub over real loopback sockets (ephemeral ports)."""

import argparse
import io
import math
import time
from contextlib import redirect_stdout

import numpy as np
import pytest

from bridge.mavlink.ardusub import ArduSubLink
from bridge.mavlink.config import MavlinkConfig
from bridge.mavlink.link import CommandPath, LinkError
from bridge.mavlink.motion import step_response
from bridge.mavlink.preflight import readiness
from bridge.mavlink.preflight import run as preflight
from fishaware.frames import Frame
from fishaware.types import VelocityCommand
from sim_tests.autopilot import SimAutopilotConfig, start_sim_autopilot
from sim_tests.vehicle import SimVehicle, VehicleDynamicsConfig


@pytest.fixture
def pair():
    made = []

    def make(
        position=True,
        cfg=None,
        yaw_rad=0.0,
        url="udpin:127.0.0.1:0",
        link_cfg=None,
        udp_latest_only=False,
        **kw,
    ):
        veh = SimVehicle(VehicleDynamicsConfig(), np.array([0.0, 0.0, 5.0]), yaw_rad)
        srv = start_sim_autopilot(position, url, cfg, vehicle=veh, udp_latest_only=udp_latest_only)
        link = ArduSubLink(srv.client_url, link_cfg, **kw)
        made.append((srv, link))
        link.connect(3.0)
        time.sleep(0.3)  # first 10 Hz telemetry after the interval request
        return srv, link

    yield make
    for srv, link in made:
        link.close()
        srv.stop()


def wait_for(pred, timeout_s, period_s=0.02):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if pred():
            return time.monotonic() - t0
        time.sleep(period_s)
    return None


def drive(link, cmd, duration_s, rate_hz=10.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration_s:
        assert link.send_velocity(cmd)
        time.sleep(1.0 / rate_hz)


def vel(frame, v, r=0.0):
    return VelocityCommand(0.0, frame, np.array(v, dtype=float), r)


def test_arm_every_mode_and_state(pair):
    srv, link = pair(position=True)
    st = link.latest_state(0.5)
    assert st is not None and st.mode == "MANUAL" and not st.armed and st.position_valid
    assert st.depth_m == pytest.approx(5.0, abs=1e-3)
    ages = st.age_s(link.now())
    print("state part ages at 10 Hz telemetry:", {k: round(v, 3) for k, v in ages.items()})
    assert ages["attitude"] < 0.3 and ages["depth"] < 0.3 and ages["heartbeat"] < 1.5
    for mode in ("STABILIZE", "ALT_HOLD", "GUIDED", "POSHOLD", "SURFACE", "MANUAL"):
        link.set_mode(mode)
        assert srv.snapshot()["mode"] == mode and link.telemetry.mode == mode
    # sticks first: a link that is not engaged sends no keepalive, and the pilot-input
    # failsafe (no MANUAL_CONTROL for 3 s since boot) disarms a vehicle armed without them
    assert link.send_neutral_sticks()
    link.arm()
    assert srv.snapshot()["armed"] and link.latest_state(0.5).armed
    link.disarm()
    assert not srv.snapshot()["armed"]
    with pytest.raises(ValueError, match="mode: expected one of"):
        link.set_mode("LOITER")


def test_guided_refused_without_position_falls_back_to_sticks(pair):
    srv, link = pair(position=False)
    with pytest.raises(LinkError, match=r"mode GUIDED to be ACCEPTED, found FAILED.*position"):
        link.set_mode("GUIDED")
    with pytest.raises(LinkError, match="POSHOLD"):
        link.set_mode("POSHOLD")
    assert link.latest_state(0.5).position_valid is False
    assert link.engage() == CommandPath.MANUAL_CONTROL
    assert srv.snapshot()["mode"] == "ALT_HOLD" and srv.snapshot()["armed"]
    p0 = srv.snapshot()["position_m"]
    drive(link, vel(Frame.BODY_FRD, [0.4, 0.0, 0.0]), 2.0)
    d = srv.snapshot()["position_m"] - p0
    print(f"ALT_HOLD sticks, 0.4 m/s forward for 2 s: moved {d.round(3)} m")
    assert d[0] > 0.3 and abs(d[1]) < 0.02 and abs(d[2]) < 0.05  # depth held
    drive(link, vel(Frame.BODY_FRD, [0.0, 0.0, -0.3]), 1.5)  # climb
    assert srv.snapshot()["position_m"][2] < 5.0 - 0.15
    assert link.stop()
    assert wait_for(lambda: srv.autopilot.current_sticks() == (0, 0, 500, 0), 0.5) is not None


def test_guided_velocity_world_and_body_frames(pair):
    srv, link = pair(position=True, yaw_rad=math.pi / 2)  # facing east
    assert link.engage() == CommandPath.GUIDED
    p0 = srv.snapshot()["position_m"]
    drive(link, vel(Frame.WORLD_NED, [0.3, 0.0, 0.0]), 1.5)
    s1 = srv.snapshot()
    drive(link, vel(Frame.BODY_FRD, [0.3, 0.0, 0.0]), 1.5)
    s2 = srv.snapshot()
    link.stop()
    v1, v2 = s1["world_velocity_m_s"], s2["world_velocity_m_s"]
    print(
        f"world north 1.5 s: moved {(s1['position_m'] - p0).round(3)}, velocity {v1.round(3)}; "
        f"then body forward (facing east): velocity {v2.round(3)}"
    )
    assert s1["position_m"][0] - p0[0] > 0.15 and abs(s1["position_m"][1] - p0[1]) < 0.02
    assert v1[0] > 0.15 and abs(v1[1]) < 0.01
    assert v2[1] > 0.15 and abs(v2[0]) < 0.05


def test_step_response_lag_and_speed(pair):
    _, link = pair(position=True)
    link.engage()
    r = step_response(link, "surge", 0.3, 3.0)
    print(
        f"GUIDED surge 0.3 m/s: achieved {r.achieved:.3f} ({100 * r.ratio:.0f} %) over the "
        f"last second, onset lag {r.onset_lag_s:.2f} s, 50 % lag {r.lag_50_s:.2f} s"
    )
    assert r.direction_ok and 0.55 < r.ratio < 0.95 and r.onset_lag_s < 0.5 and r.lag_50_s < 1.5
    h = step_response(link, "heave", 0.2, 2.0)
    print(
        f"GUIDED heave 0.2 m/s: achieved {h.achieved:.3f} ({100 * h.ratio:.0f} %), "
        f"onset {h.onset_lag_s:.2f} s, 50 % {h.lag_50_s:.2f} s"
    )
    assert h.direction_ok and 0.8 < h.ratio < 1.05


def test_velocity_timeout_and_yaw_rate_that_persists(pair):
    srv, link = pair(position=True)
    link.engage()
    t_send = time.monotonic()
    assert link.send_velocity(vel(Frame.WORLD_NED, [0.3, 0.0, 0.0], 0.3))
    assert wait_for(lambda: srv.autopilot._last_cmd[0].any(), 0.5, 0.005) is not None
    assert wait_for(lambda: not srv.autopilot._last_cmd[0].any(), 4.0, 0.01) is not None
    stopped = time.monotonic() - t_send
    print(f"velocity target timed out {stopped:.2f} s after the last setpoint (ArduSub: 3 s)")
    assert stopped is not None and 2.9 < stopped < 3.3
    time.sleep(0.8)
    s = srv.snapshot()
    print(
        f"after {time.monotonic() - t_send:.1f} s: "
        f"speed {np.linalg.norm(s['world_velocity_m_s']):.3f} m/s, "
        f"yaw rate {s['yaw_rate_rad_s']:.3f} rad/s"
    )
    assert s["yaw_rate_rad_s"] == pytest.approx(0.3, abs=0.02)
    assert link.stop()
    assert wait_for(lambda: abs(srv.snapshot()["yaw_rate_rad_s"]) < 0.02, 1.5) is not None


def test_gcs_failsafe_when_bridge_goes_silent_and_pilot_keepalive(pair):
    srv, link = pair(position=True)
    link.set_param("FS_GCS_TIMEOUT", 2.0)
    link.set_param("FS_GCS_ENABLE", 3)  # ALT_HOLD
    link.set_param("FS_PILOT_TIMEOUT", 0.5)
    link.engage()
    time.sleep(1.2)  # > FS_PILOT_TIMEOUT: the neutral MANUAL_CONTROL keep-alive holds it armed
    assert srv.snapshot()["armed"] and srv.snapshot()["mode"] == "GUIDED"
    link.set_param("FS_PILOT_TIMEOUT", 3.0)  # so the GCS failsafe acts first
    link.close()
    assert wait_for(lambda: srv.snapshot()["mode"] == "ALT_HOLD", 3.0, 0.01) is not None
    t_fs = next(t for t, text in srv.snapshot()["events"] if "heartbeat lost" in text)
    t = t_fs - srv.autopilot.gcs_last_seen_s
    print(f"GCS failsafe (FS_GCS_TIMEOUT=2 s, FS_GCS_ENABLE=3) {t:.3f} s after the last heartbeat")
    assert 2.0 <= t < 2.1 and srv.snapshot()["armed"]
    link2 = ArduSubLink(srv.client_url)
    link2.connect(3.0)
    time.sleep(1.0)
    assert srv.snapshot()["mode"] == "ALT_HOLD"  # does not return to GUIDED by itself
    link2.close()
    assert wait_for(lambda: not srv.snapshot()["armed"], 4.5, 0.01) is not None
    t_off = next(t for t, text in srv.snapshot()["events"] if "pilot input failsafe" in text)
    t = t_off - srv.autopilot.last_pilot_input_s
    print(f"pilot-input failsafe (FS_PILOT_TIMEOUT=3 s) disarmed {t:.3f} s after the last sticks")
    assert 3.0 <= t < 3.1


def test_link_loss_detected_within_1s_and_reconnects(pair):
    events = []
    srv, link = pair(position=True, on_link=events.append)
    srv.pause()
    t = wait_for(lambda: not link.status().up, 2.0, 0.01)
    print(f"link loss detected {t:.2f} s after the autopilot went silent")
    assert t is not None and t < 1.0
    assert not link.send_velocity(vel(Frame.WORLD_NED, [0.1, 0, 0]))
    assert link.latest_state(0.5) is None
    with pytest.raises(LinkError, match="not heard recently"):
        link.arm()


def _lose_then_recover(link, events, silence, resume, window_s=0.0, timeout_s=3.0):
    """Silence the autopilot until the link reports the loss (and ``window_s`` passed), resume.

    Returns (loss detection time after silencing, recovery time after resuming), s.
    """
    t0 = time.monotonic()
    silence()
    t_loss = wait_for(lambda: not link.status().up, 2.0, 0.01)
    assert t_loss is not None and t_loss < 1.0 and events == [False]
    assert not link.send_velocity(vel(Frame.WORLD_NED, [0.1, 0.0, 0.0]))  # withheld
    time.sleep(max(0.0, t0 + window_s - time.monotonic()))
    resume()
    t_back = wait_for(
        lambda: link.status().up and link.latest_state(0.3) is not None, timeout_s, 0.01
    )
    return t_loss, t_back


@pytest.mark.parametrize("latest_only", [False, True], ids=["all-peers", "latest-peer"])
def test_udp_link_comes_back_after_pause(pair, latest_only):
    # latest-peer: the vehicle replies only to the address it heard last (mavlink-router)
    events = []
    srv, link = pair(position=True, on_link=events.append, udp_latest_only=latest_only)
    t_loss, t_back = _lose_then_recover(link, events, srv.pause, srv.resume)
    st = link.status()
    print(f"UDP pause: loss reported after {t_loss:.2f} s, link back {t_back} s after resume; {st}")
    assert t_back is not None and t_back < 0.5
    assert (st.losses, st.reconnects, st.reopens) == (1, 1, 0) and events == [False, True]
    assert link.engage() == CommandPath.GUIDED  # the keepalive runs from the engage's start
    assert srv.snapshot()["armed"]


def test_udp_autopilot_reboot_on_same_port(pair):
    # a new autopilot process on the same port: fresh state, never heard of us before
    events = []
    srv, link = pair(position=True, on_link=events.append, udp_latest_only=True)
    link.engage()
    url = srv.url
    box = {}

    def reboot():
        srv.stop()

    def boot():
        box["t_boot"] = link.now()
        box["srv"] = start_sim_autopilot(True, url, udp_latest_only=True)

    try:
        t_loss, t_back = _lose_then_recover(link, events, reboot, boot)
        print(f"UDP reboot: loss after {t_loss:.2f} s, link back {t_back} s after the new boot")
        assert t_back is not None and t_back < 1.6  # the new vehicle hears our 1 Hz heartbeat
        assert wait_for(lambda: link.telemetry.heartbeat_s > box["t_boot"], 1.5) is not None
        assert link.latest_state(0.3).mode == "MANUAL" and not link.latest_state(0.3).armed
        assert link.engage() == CommandPath.GUIDED and box["srv"].snapshot()["armed"]
        assert events == [False, True] and link.status().reopens == 0
    finally:
        link.close()
        if "srv" in box:
            box["srv"].stop()


def test_connection_withheld_window_recovers(pair):
    # sim_tests/closed_loop.py's telemetry-loss fault: the autopilot neither reads nor sends
    # for the window (connection = None), then gets the same connection object back. 2.5 s:
    # a silence of FS_PILOT_TIMEOUT (3 s) or more disarms, as on ArduSub (no MANUAL_CONTROL)
    events = []
    srv, link = pair(position=True, on_link=events.append, udp_latest_only=True)
    link.engage()
    ap, conn = srv.autopilot, srv.autopilot.connection

    def withhold(c):
        with srv.lock:
            ap.connection = c

    withhold(None)
    time.sleep(0.4)  # shorter than link_timeout_s: no loss
    withhold(conn)
    time.sleep(0.5)
    assert link.status().up and events == []
    t_loss, t_back = _lose_then_recover(
        link, events, lambda: withhold(None), lambda: withhold(conn), window_s=2.5
    )
    st = link.status()
    print(f"2.5 s withheld connection: loss after {t_loss:.2f} s, back {t_back} s after; {st}")
    assert t_back is not None and t_back < 0.5 and events == [False, True]
    assert srv.snapshot()["armed"] and srv.snapshot()["mode"] == "GUIDED"
    drive(link, vel(Frame.WORLD_NED, [0.3, 0.0, 0.0]), 1.0)
    assert srv.snapshot()["world_velocity_m_s"][0] > 0.1


def test_tcp_server_restart_reopens(pair):
    srv, link = pair(position=True, url="tcpin:127.0.0.1:0")
    port_url = srv.url
    srv.stop()
    assert wait_for(lambda: not link.status().up, 2.0) is not None
    srv2 = start_sim_autopilot(True, port_url)
    try:
        t = wait_for(lambda: link.status().up and link.latest_state(0.5) is not None, 8.0)
        print(
            f"TCP: reconnected {t:.2f} s after the server came back; "
            f"reopens {link.status().reopens}"
        )
        assert t is not None and link.status().reopens >= 1
        assert link.engage() == CommandPath.GUIDED
        assert srv2.snapshot()["armed"]
    finally:
        link.close()
        srv2.stop()


def test_tlog_replay_matches_live(pair, tmp_path):
    live = []
    tlog = tmp_path / "run" / "mavlink.tlog"
    _, link = pair(position=True, tlog_path=tlog, on_state=live.append)
    link.engage()
    drive(link, vel(Frame.WORLD_NED, [0.3, 0.2, 0.0], 0.2), 1.0)
    link.stop()
    link.disarm()
    link.close()
    replayed = []
    rep = ArduSubLink(str(tlog), on_state=replayed.append)
    rep.connect(2.0)
    assert rep.replay_done.wait(5.0)
    key = [(s.mode, s.armed, tuple(s.position_m.round(4))) for s in live]
    rkey = [(s.mode, s.armed, tuple(s.position_m.round(4))) for s in replayed]
    print(f"live states {len(key)}, replayed {len(rkey)}, tlog records {tlog.stat().st_size} B")
    assert len(key) > 20 and rkey == key
    assert not rep.send_velocity(vel(Frame.WORLD_NED, [0.1, 0, 0]))
    with pytest.raises(LinkError, match="read-only"):
        rep.arm()
    assert rep.status().rejected_sysid > 0  # our own recorded 255 traffic is not the vehicle
    rep.close()


def test_signing(pair, tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text("net pen secret\n")
    from bridge.mavlink.signing import load_signing_key

    key = load_signing_key(key_file)
    srv = start_sim_autopilot(True, signing_key=key)
    try:
        good = ArduSubLink(srv.client_url, MavlinkConfig(signing_key_file=str(key_file)))
        good.connect(3.0)
        assert good.send_neutral_sticks()  # (not engaged: no keepalive feeds the failsafe)
        good.arm()
        assert srv.snapshot()["armed"]
        good.disarm()
        good.close()
        bad = ArduSubLink(srv.client_url, MavlinkConfig(ack_timeout_s=0.4))
        bad.connect(3.0)  # it hears the (signed) vehicle, but the vehicle ignores it
        with pytest.raises(LinkError, match="expected COMMAND_ACK"):
            bad.arm()
        bad.close()
        print("unsigned packets dropped by the vehicle:", srv.snapshot()["counters"]["bad_data"])
        assert not srv.snapshot()["armed"] and srv.snapshot()["counters"]["bad_data"] > 0
    finally:
        srv.stop()


def _preflight(url, motion, tmp_path, timeout_s=3.0, window_s=0.6):
    ns = argparse.Namespace(
        url=url,
        motion_test=motion,
        timeout_s=timeout_s,
        rate_window_s=window_s,
        speed_m_s=0.2,
        duration_s=2.0,
        config=None,
        signing_key=None,
        tlog=tmp_path / "pf.tlog",
    )
    out = io.StringIO()
    with redirect_stdout(out):
        rc = preflight(ns)
    print(out.getvalue())
    return rc, out.getvalue()


@pytest.mark.parametrize("position", [True, False])
def test_preflight_passes_in_both_paths(tmp_path, position):
    srv = start_sim_autopilot(position, config=SimAutopilotConfig(release="4.5"))
    try:
        rc, out = _preflight(srv.client_url, True, tmp_path)
        assert rc == 0 and "READY" in out and "SYSID_MYGCS = 255" in out
        assert ("GUIDED" if position else "ALT_HOLD + MANUAL_CONTROL") in out
        assert "direction ok" in out and "vehicle left disarmed" in out
        assert not srv.snapshot()["armed"] and srv.snapshot()["mode"] == "MANUAL"
    finally:
        srv.stop()


def test_preflight_fails_clearly_when_nothing_answers(tmp_path):
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    url = f"udpout:127.0.0.1:{s.getsockname()[1]}"
    try:
        rc, out = _preflight(url, False, tmp_path, timeout_s=0.5)
    finally:
        s.close()
    assert rc == 1 and f"{url}: expected a HEARTBEAT from system 1 within 0.5 s" in out


def test_send_neutral_sticks_on_request(pair):
    srv, link = pair(position=True)
    ap = srv.autopilot
    ap.sticks = (300, 0, 500, 0)  # as if a pilot had deflected x
    t_before = link.now()
    assert link.send_neutral_sticks()
    assert wait_for(lambda: ap.sticks == (0, 0, 500, 0), 1.0) is not None
    assert ap.last_pilot_input_s >= t_before


def _wait_pilot_failsafe(srv, timeout_s=5.0):
    """A fresh sim autopilot raises its pilot-input failsafe FS_PILOT_TIMEOUT after boot."""
    assert wait_for(lambda: srv.snapshot()["failsafe_pilot"], timeout_s) is not None


def test_preflight_on_a_fresh_boot_clears_pilot_input_with_neutral_sticks(tmp_path):
    # ArduSub without an RC receiver, nobody has sent sticks: CRITICAL at connect
    srv = start_sim_autopilot(True)
    try:
        _wait_pilot_failsafe(srv)
        t0 = srv.snapshot()["now_s"]
        rc, out = _preflight(srv.client_url, False, tmp_path, window_s=1.2)  # > 1 heartbeat
        sticks = srv.received("MANUAL_CONTROL", since_s=t0, src_system=255)
        print(f"neutral sticks the preflight sent: {len(sticks)}")
        assert rc == 0 and "READY" in out
        assert "system_status: 5 (CRITICAL)" in out
        assert "[ok] pilot-input failsafe cleared by neutral sticks: the vehicle has no RC " \
            "receiver; the controller keeps feeding sticks while engaged" in out  # fmt: skip
        assert 8 <= len(sticks) <= 32 and {s.sticks for s in sticks} == {(0, 0, 500, 0)}
        assert not srv.snapshot()["armed"]
    finally:
        srv.stop()


def test_preflight_then_engage_keeps_a_stickless_vehicle_armed(pair):
    srv, link = pair(position=False)
    _wait_pilot_failsafe(srv)
    ready, lines = readiness(link, link.cfg, 1.2)
    print("\n".join(lines))
    assert ready
    time.sleep(3.5)  # the failsafe is raised again: nobody engaged yet
    assert srv.snapshot()["failsafe_pilot"]
    assert link.engage() == CommandPath.MANUAL_CONTROL
    time.sleep(3.5)  # longer than FS_PILOT_TIMEOUT: the engaged keepalive holds it
    s = srv.snapshot()
    assert s["armed"] and s["mode"] == "ALT_HOLD" and not s["failsafe_pilot"]


def test_preflight_names_a_leak_and_does_not_feed_sticks_to_it(pair):
    # FS_PILOT_INPUT 0: the leak is the only failsafe, however long the checks take
    srv, link = pair(position=True, cfg=SimAutopilotConfig(fs_pilot_input=0))
    srv.set_fault("leak")  # after connecting: ArduSub repeats "Leak Detected" only every 20 s
    t0 = srv.snapshot()["now_s"]
    ready, lines = readiness(link, link.cfg, 1.2)
    print("\n".join(lines))
    assert not ready
    fails = [ln for ln in lines if "[FAIL]" in ln]
    assert fails == ["  [FAIL] failsafe raised: leak failsafe (STATUSTEXT 'Leak Detected')"]
    assert srv.received("MANUAL_CONTROL", since_s=t0) == []


@pytest.mark.parametrize(
    ("fault", "named"),
    [
        ("ekf", "EKF failsafe (SYS_STATUS: AHRS/EKF unhealthy)"),
        ("battery", "battery failsafe (SYS_STATUS: BATTERY unhealthy)"),
    ],
)
def test_preflight_fails_naming_a_failsafe_that_sticks_do_not_clear(tmp_path, fault, named):
    srv = start_sim_autopilot(True)
    srv.set_fault(fault)
    try:
        _wait_pilot_failsafe(srv)  # pilot input too: sticks clear that one only
        rc, out = _preflight(srv.client_url, False, tmp_path, window_s=1.2)
        assert rc == 1 and "NOT READY" in out
        assert f"[FAIL] failsafe raised: {named}" in out
        assert "pilot input" not in out.split("position estimate")[1]
        assert "cleared by neutral sticks" not in out
    finally:
        srv.stop()


@pytest.mark.parametrize("position", [True, False], ids=["guided", "alt_hold"])
def test_threaded_link_goes_quiet_after_a_pilot_takeover(pair, position):
    from sim_tests.autopilot.modes import SubMode

    srv, link = pair(position=position)
    ap = srv.autopilot
    seen = []
    handle = ap.handle

    def counting(msg):
        if msg.get_srcSystem() == 255:
            seen.append((time.monotonic(), msg.get_type()))
        handle(msg)

    with srv.lock:
        ap.handle = counting
    link.engage()
    drive(link, vel(Frame.BODY_FRD, [0.2, 0.0, 0.0]), 0.5)
    with srv.lock:
        ap.mode = SubMode.MANUAL  # the pilot's QGroundControl switched mode
    t_switch = time.monotonic()
    t = wait_for(lambda: link.released, 2.0, 0.005)
    assert t is not None and t < 1.2  # the next 1 Hz heartbeat
    t_release = time.monotonic() + 0.05  # messages already on the socket land within this
    t_end = t_release + 2.0
    while time.monotonic() < t_end:  # a caller that keeps commanding
        assert not link.send_velocity(vel(Frame.BODY_FRD, [0.2, 0.0, 0.0]))
        time.sleep(0.05)
    control = [
        k
        for ts, k in seen
        if ts > t_release and k in ("MANUAL_CONTROL", "SET_POSITION_TARGET_LOCAL_NED")
    ]
    beats = [k for ts, k in seen if ts > t_release and k == "HEARTBEAT"]
    window = [k for ts, k in seen if t_switch < ts <= t_release and k != "HEARTBEAT"]
    print(
        f"threaded, {link.engaged_mode}: released {t:.2f} s after the switch "
        f"({link.release_reason}); {len(window)} messages in that window, "
        f"{len(control)} control messages and {len(beats)} heartbeats in the 2 s after"
    )
    assert control == [] and len(beats) >= 1
    assert srv.snapshot()["mode"] == "MANUAL"
