"""Naming ArduSub failsafes from HEARTBEAT, SYS_STATUS and STATUSTEXT (pure, table-driven)."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink.failsafes import (
    FailsafeKind,
    failsafes_seen,
    unhealthy_sensors,
    waits_for_sticks,
)
from bridge.mavlink.motion import MotionResult, velocity_loop_fit
from bridge.mavlink.preflight import velocity_loop_keys
from bridge.mavlink.telemetry import TelemetryState

OK_BITS = 0x10009C07 | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY | 0x8
K = FailsafeKind


class _Buf:
    def write(self, b):
        pass


def _decoded(msg):
    m = mav.MAVLink(_Buf(), srcSystem=1, srcComponent=1)
    return m.decode(bytearray(msg.pack(m)))


def telemetry(status, health=OK_BITS, texts=()):
    tel = TelemetryState()
    tel.update(_decoded(mav.MAVLink_heartbeat_message(12, 3, 81, 19, status, 3)), 0.0)
    sys_status = mav.MAVLink_sys_status_message(
        OK_BITS, OK_BITS, health, 250, 15800, 150, 90, 0, 0, 0, 0, 0, 0
    )
    tel.update(_decoded(sys_status), 0.1)
    for i, (severity, text) in enumerate(texts):
        tel.update(_decoded(mav.MAVLink_statustext_message(severity, text.encode())), 0.2 + i)
    return tel


CRIT, WARN = mav.MAV_SEVERITY_CRITICAL, mav.MAV_SEVERITY_WARNING
CASES = [
    # (system_status, health, texts, kinds named)
    ("healthy standby", 3, OK_BITS, [], []),
    ("pilot input, text seen", 5, OK_BITS, [(CRIT, "Lost manual control")], [K.PILOT_INPUT]),
    ("pilot input, text missed", 5, OK_BITS, [], [K.UNNAMED]),
    ("pilot input cleared since", 3, OK_BITS, [(CRIT, "Lost manual control")], []),
    ("leak: status unchanged", 3, OK_BITS, [(CRIT, "Leak Detected")], [K.LEAK]),
    (
        "leak while pilot input",
        5,
        OK_BITS,
        [(CRIT, "Leak Detected"), (CRIT, "Lost manual control")],
        [K.LEAK, K.PILOT_INPUT],
    ),
    ("EKF from SYS_STATUS", 5, OK_BITS & ~mav.MAV_SYS_STATUS_AHRS, [], [K.EKF]),
    (
        "battery",
        5,
        OK_BITS & ~mav.MAV_SYS_STATUS_SENSOR_BATTERY,
        [(WARN, "Battery 1 is low 13.50V used 0 mAh")],
        [K.BATTERY],
    ),
    ("depth sensor", 4, OK_BITS & ~0x8, [(CRIT, "Depth sensor error!")], [K.DEPTH_SENSOR]),
    ("GCS lost while armed", 5, OK_BITS, [(WARN, "MYGCS: 255, heartbeat lost")], [K.GCS]),
    (
        "GCS cleared by its text",
        5,
        OK_BITS,
        [(WARN, "MYGCS: heartbeat lost"), (WARN, "GCS Failsafe Cleared")],
        [K.UNNAMED],
    ),
    ("info texts are not failsafes", 3, OK_BITS, [(6, "Arming motors")], []),
]


@pytest.mark.parametrize(("status", "health", "texts", "kinds"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])  # fmt: skip
def test_failsafes_named(status, health, texts, kinds):
    found = failsafes_seen(telemetry(status, health, texts), -math.inf)
    print([f.describe() for f in found])
    assert [f.kind for f in found] == kinds


def test_evidence_and_waits_for_sticks():
    (f,) = failsafes_seen(telemetry(5, texts=[(CRIT, "Lost manual control")]), -math.inf)
    assert f.describe() == "pilot input failsafe (STATUSTEXT 'Lost manual control')"
    assert waits_for_sticks((f,))
    unnamed = failsafes_seen(telemetry(5), -math.inf)
    assert waits_for_sticks(unnamed) and "system_status CRITICAL" in unnamed[0].describe()
    leak = failsafes_seen(telemetry(5, texts=[(CRIT, "Leak Detected")]), -math.inf)
    assert [x.kind for x in leak] == [K.LEAK, K.UNNAMED] and not waits_for_sticks(leak)
    assert not waits_for_sticks(())


def test_texts_before_since_are_ignored_and_other_sensors_only_warn():
    tel = telemetry(3, texts=[(CRIT, "Leak Detected")])  # stamped 0.2 s
    assert failsafes_seen(tel, 0.3) == ()
    mag_bad = telemetry(3, OK_BITS & ~mav.MAV_SYS_STATUS_SENSOR_3D_MAG)
    assert failsafes_seen(mag_bad, -math.inf) == ()
    assert unhealthy_sensors(mag_bad) == ("3D_MAG",)


def _result(axis, ratio, lag_50_s, ok=True):
    return MotionResult(axis, 0.3, 0.3 * ratio, ratio, 0.1, lag_50_s, 0.5, ok, 30)


def test_velocity_loop_fit_recovers_a_first_order_loop():
    tau_s, gain = 0.7, 0.8
    t50 = -tau_s * math.log(1.0 - 0.5 / gain)  # v(t50) = 0.5 u for v = g u (1 - exp(-t/tau))
    assert velocity_loop_fit(_result("surge", gain, t50)) == pytest.approx((tau_s, gain))
    assert velocity_loop_fit(_result("surge", 0.45, 1.0)) is None  # never reached 50 %
    assert velocity_loop_fit(_result("surge", 0.8, math.nan)) is None
    keys = velocity_loop_keys([_result("surge", gain, t50), _result("heave", 1.02, 0.25)])
    print(keys)
    assert keys == pytest.approx(
        {
            "tau_horizontal_s": 0.7,
            "gain_horizontal": 0.8,
            "tau_vertical_s": -0.25 / math.log(1 - 0.5 / 1.02),
            "gain_vertical": 1.0,  # measured 1.02: capped at the config's limit
        }
    )
