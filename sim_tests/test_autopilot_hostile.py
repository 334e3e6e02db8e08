"""Hostile input on both sides: garbage, malformed MAVLink, wrong sysids, duplicates, reordering."""

import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from bridge.mavlink.ardusub import ArduSubLink
from sim_tests.autopilot import SimAutopilotConfig, start_sim_autopilot


class _Buf:
    def write(self, b):
        pass


def packet(sysid, build, seq=0):
    mav = mavlink2.MAVLink(_Buf(), srcSystem=sysid, srcComponent=190)
    mav.seq = seq
    return build(mav).pack(mav)


@pytest.mark.parametrize("enforce", [False, True])
def test_garbage_and_impostors_change_nothing(enforce):
    rng = np.random.default_rng(7)
    srv = start_sim_autopilot(True, config=SimAutopilotConfig(enforce_gcs_sysid=enforce))
    link = ArduSubLink(srv.client_url)
    try:
        link.connect(3.0)
        host, port = srv.url.split(":")[1:]
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        to = (host, int(port))
        arm = packet(42, lambda m: m.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        sticks = packet(42, lambda m: m.manual_control_encode(1, 1000, 0, 500, 0, 0))
        good = packet(255, lambda m: m.manual_control_encode(1, 0, 0, 500, 0, 0), seq=9)
        raw.sendto(b"\xfd" * 280, to)  # a header claiming a long payload
        for i in range(60):  # random bytes, truncated and corrupted packets
            raw.sendto(
                rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes(), to
            )
            raw.sendto(good[: int(rng.integers(1, len(good)))], to)
            bad = bytearray(good)
            bad[-1] ^= 0xFF
            raw.sendto(bytes(bad), to)
            if i % 10 == 0:
                time.sleep(0.02)  # let the 50 Hz autopilot drain its socket buffer
        # let the autopilot drain its socket: a starved reader on a busy machine would have the
        # kernel drop the datagrams below, which the counters are checked against
        t_drain = time.monotonic()
        n_bad = -1
        while n_bad != srv.snapshot()["counters"]["bad_data"] and time.monotonic() - t_drain < 3:
            n_bad = srv.snapshot()["counters"]["bad_data"]
            time.sleep(0.1)
        for _ in range(3):  # the stream parser resynchronises on whole packets
            raw.sendto(good, to)
        for _ in range(5):  # duplicated and out-of-order (seq going backwards)
            raw.sendto(sticks, to)
            raw.sendto(good, to)
            time.sleep(0.005)
        if enforce:
            raw.sendto(arm, to)
        time.sleep(0.5)
        snap = srv.snapshot()
        print("sim counters after the barrage:", snap["counters"])
        assert snap["counters"]["bad_data"] > 10
        if enforce:
            assert snap["counters"]["ignored_sysid"] >= 3
            assert not snap["armed"]  # commands from sysid 42 ignored
        # the bridge's socket too: garbage and a forged heartbeat claiming GUIDED + armed
        bridge_port = link._conn.port.getsockname()[1]
        forged = packet(42, lambda m: m.heartbeat_encode(12, 3, 81 | 128, 4, 4, 3))
        for _ in range(50):
            raw.sendto(
                rng.integers(0, 256, 64, dtype=np.uint8).tobytes(), ("127.0.0.1", bridge_port)
            )
            raw.sendto(forged, ("127.0.0.1", bridge_port))
            time.sleep(0.002)
        time.sleep(0.3)
        st = link.status()
        print("bridge status after the barrage:", st)
        assert st.up and st.rejected_sysid >= 20 and st.bad_packets > 0
        assert link.telemetry.mode == "MANUAL" and not link.telemetry.armed
        assert link.send_neutral_sticks()  # not engaged: no keepalive feeds the failsafe
        link.arm()  # both sides still work
        link.set_mode("ALT_HOLD")
        assert srv.snapshot()["armed"] and srv.snapshot()["mode"] == "ALT_HOLD"
        assert srv.snapshot()["position_m"][0] == pytest.approx(0.0, abs=0.05)  # 42's sticks
        raw.close()
    finally:
        link.close()
        srv.stop()


def test_connect_rejects_other_sysid_with_clear_error():
    srv = start_sim_autopilot(True, config=SimAutopilotConfig(sysid=7))
    try:
        link = ArduSubLink(srv.client_url)
        with pytest.raises(Exception, match=r"expected a HEARTBEAT from system 1 .* other system"):
            link.connect(1.5)
    finally:
        srv.stop()
