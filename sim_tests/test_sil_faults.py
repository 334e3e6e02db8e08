"""Faults injected into the simulated closed loop, each with its expected reaction asserted.

All on the short ``transit`` case (through the school at 6 m depth) over MAVLink, with what
reached the vehicle counted at the simulated autopilot (``SimAutopilot.commands``). The ROS
graph's half of the same matrix is in ``tests/ros/``.
"""

import numpy as np
import pytest

from sim_tests.closed_loop import Faults
from sim_tests.sil import run_case

pytestmark = [pytest.mark.sil, pytest.mark.slow]


def _events(m):
    return [(round(t, 1), mode) for t, mode, _ in m["closed_loop"]["events"]]


def _speed(res_path, t, t0, t1):
    """Mean speed over ground between t0 and t1 from the recorded path."""
    t = np.asarray(t)
    k = (t >= t0) & (t <= t1)
    p = np.asarray(res_path)[k]
    return float(np.linalg.norm(p[-1] - p[0]) / max(t[k][-1] - t[k][0], 1e-9))


def run(faults, **kw):
    m = run_case("transit", 0, faults=faults, keep_trace=True, **kw)
    print(m["case"], _events(m), m["events_autopilot"][-5:])
    return m


def _motion_at_vehicle(m, t0, t1=np.inf):
    """Stick and setpoint messages the autopilot received in [t0, t1]."""
    return [t for t in m["trace"]["motion_received_s"] if t0 <= t <= t1]


def test_camera_blackout_slows_to_a_stop_and_recovers():
    m = run(Faults(camera_blackout_s=(10.0, 12.0)))
    ev = _events(m)
    assert any(mode == "no_perception" and 10.9 <= t <= 11.6 for t, mode in ev), ev
    assert any(mode == "active" and t >= 12.0 for t, mode in ev), ev
    tr = m["trace"]
    v_before = _speed(tr["path_m"], tr["t_s"], 8.0, 10.0)
    v_ramp = _speed(tr["path_m"], tr["t_s"], 11.3, 11.6)
    v_late = _speed(tr["path_m"], tr["t_s"], 11.8, 12.2)
    sent = np.array(tr["sent_s"])
    speed = np.array(tr["sent_speed_m_s"])
    ramp = speed[(sent > 11.05) & (sent < 11.5)]
    held = speed[(sent >= 11.5) & (sent <= 12.0)]
    print(
        f"speed before {v_before:.2f} m/s, end of the command ramp {v_ramp:.2f} m/s, end of "
        f"blackout {v_late:.2f} m/s; commanded {np.round(ramp, 3)} then {np.round(held, 3)}"
    )
    # The runtime ramps the command to zero over 0.5 s and then holds zero; the vehicle's own
    # velocity loop (0.66 s to 50 %, issue 3) slows it from there (it was 0.05-0.25 m/s before
    # the blackout in different runs: the fish-aware loop slows among fish).
    assert len(ramp) >= 3 and np.all(np.diff(ramp) < 0)
    assert len(held) >= 4 and np.all(held < 1e-9)
    assert v_late <= v_ramp + 0.02


def test_telemetry_loss_stops_commanding_and_recovers():
    """3 s without telemetry: detected within 1 s, nothing sent meanwhile, loop resumes after.

    The uplink still works, but a bridge that hears nothing sends nothing (not even the
    MANUAL_CONTROL keep-alive), so the vehicle coasts to a stop on ArduSub's 3 s velocity
    timeout; if the pilot-input failsafe disarms it, the runtime reports a pilot override and
    never re-arms.
    """
    m = run(Faults(telemetry_loss_s=(10.0, 13.0)))
    ev = _events(m)
    assert any(mode == "link_lost" and 10.0 <= t <= 11.2 for t, mode in ev), ev
    after = [mode for t, mode in ev if t >= 13.0]
    assert not [t for t in m["trace"]["sent_s"] if 11.2 <= t <= 13.0]
    # commands still reach the vehicle in a downlink loss: none did once the loss was seen
    assert not _motion_at_vehicle(m, 11.2, 13.0)
    if "pilot_override" in after:
        assert not m["closed_loop"]["end_armed"]
    else:
        assert "active" in after, ev  # (frames wait a tick for the first fresh poses)
        assert m["task_progress"] > 0.9
    print("after the loss:", after)


def test_autopilot_reboot_is_a_pilot_override_never_rearmed():
    m = run(Faults(autopilot_reboot_at_s=10.0, reboot_duration_s=2.0))
    ev = _events(m)
    assert any(mode == "link_lost" for t, mode in ev), ev
    assert ev[-1][1] == "pilot_override", ev
    assert not m["closed_loop"]["end_armed"]
    assert not [t for t in m["trace"]["sent_s"] if t > 12.5]
    # the rebooted vehicle (disarmed, MANUAL) hears nothing from us: no sticks, no setpoints
    assert not _motion_at_vehicle(m, 12.0)


def test_planner_failure_sends_the_safe_command():
    m = run(Faults(planner_failure_s=(10.0, 13.0)))
    ev = _events(m)
    assert any(mode == "planner_fallback" and 10.0 <= t <= 10.3 for t, mode in ev), ev
    kinds = {k for t, k in m["trace"]["kinds"] if 10.1 <= t <= 12.9}
    assert kinds and kinds <= {"hold", "back_away"}, kinds
    assert m["closed_loop"]["planner_fallbacks"] >= 25
    assert m["min_clearance_body_lengths"] >= 1.0


def test_garbage_observations_are_refused_and_counted():
    m = run(Faults(garbage_observations_s=(5.0, 15.0)))
    rej = m["closed_loop"]["tracker_rejected"]
    print(rej)
    assert rej.get("row_not_finite", 0) >= 100
    assert rej.get("row_cov_not_positive_definite", 0) >= 100
    assert m["closed_loop"]["planner_fallbacks"] <= 5
    assert m["min_clearance_body_lengths"] >= 1.0


def test_pilot_mode_switch_stops_commanding():
    # half-way between two of the autopilot's 1 Hz heartbeats (the worst case is just after one)
    m = run(Faults(pilot_mode_switch_at_s=10.5))
    ev = _events(m)
    assert ev[-1][1] == "pilot_override", ev
    assert m["closed_loop"]["end_mode"] == "MANUAL"
    # Counted at the vehicle. The switch is known from the autopilot's next HEARTBEAT (1 Hz):
    # the link goes quiet on it, the controller's next tick reports the override. From then on
    # not one stick or setpoint message reaches the vehicle (GUIDED setpoints in that window
    # are ignored by ArduSub in MANUAL; see docs/mavlink.md for the window on the stick path).
    seen = next(t for t, mode in ev if mode == "pilot_override")
    window = _motion_at_vehicle(m, 10.5, seen)
    late = _motion_at_vehicle(m, seen)
    before = _motion_at_vehicle(m, 5.0, 10.0)
    print(
        f"stick/setpoint messages at the vehicle: {len(before)} in 5-10 s, {len(window)} between "
        f"the switch at 10.5 s and the override seen at {seen:.2f} s, {len(late)} after"
    )
    assert 10.5 < seen <= 11.6  # within one heartbeat period and one tick
    assert not [t for t in m["trace"]["sent_s"] if t >= seen]
    assert len(before) >= 50 and late == []
