"""The simulated vehicle follows its configured time constants, limits and the current."""

from __future__ import annotations

import numpy as np
import pytest

from sim_tests.vehicle import SimVehicle, VehicleDynamicsConfig

CFG = VehicleDynamicsConfig()


def _run(cmd: np.ndarray, yaw_rate: float, t_s: float, dt_s: float = 0.1, **kw: object):
    v = SimVehicle(CFG, np.zeros(3), float(kw.get("yaw", 0.0)))  # type: ignore[arg-type]
    cur = np.asarray(kw.get("current", np.zeros(3)), dtype=float)  # type: ignore[call-overload]
    trace = []
    for _ in range(round(t_s / dt_s)):
        v.step(dt_s, cmd, yaw_rate, cur)
        trace.append((v.body_velocity_m_s.copy(), v.yaw_rate_rad_s))
    return v, trace


@pytest.mark.parametrize(
    ("axis", "tau_s", "gain"),
    [
        (0, CFG.tau_surge_s, CFG.horizontal_tracking_gain),
        (1, CFG.tau_sway_s, CFG.horizontal_tracking_gain),
        (2, CFG.tau_heave_s, 1.0),
    ],
)
def test_small_step_reaches_63_percent_at_the_time_constant(axis: int, tau_s: float, gain: float):
    cmd = np.zeros(3)
    cmd[axis] = 0.2  # small enough that the acceleration limit is not reached
    dt = 0.01
    _, trace = _run(cmd, 0.0, 6 * tau_s, dt)
    v = np.array([t[0][axis] for t in trace])
    steady = gain * 0.2
    k = round(tau_s / dt) - 1
    print(
        f"\naxis {axis}: v(tau)/steady {v[k] / steady:.4f} (1 - 1/e = 0.6321), "
        f"v(6 tau) {v[-1]:.4f} m/s vs {steady:.4f}"
    )
    assert v[k] / steady == pytest.approx(1 - np.exp(-1), abs=0.01)
    assert v[-1] == pytest.approx(steady, rel=0.01)


def test_yaw_rate_time_constant():
    _, trace = _run(np.zeros(3), 0.3, 2.0, 0.01)
    r = np.array([t[1] for t in trace])
    k = round(CFG.tau_yaw_s / 0.01) - 1
    print(f"\nyaw: r(tau)/cmd {r[k] / 0.3:.4f}, r(2 s) {r[-1]:.4f} rad/s")
    assert r[k] / 0.3 == pytest.approx(1 - np.exp(-1), abs=0.01)
    assert r[-1] == pytest.approx(0.3, rel=0.01)


def test_large_step_is_acceleration_limited_then_speed_limited():
    _, trace = _run(np.array([3.0, 0.0, 0.0]), 0.0, 10.0, 0.1)
    v = np.array([t[0][0] for t in trace])
    slope = v[1] / 0.2  # first 0.2 s: (3 m/s clipped to 1.0) * 0.85 far above v -> a_max
    print(
        f"\nsurge: initial slope {slope:.3f} m/s^2 (limit {CFG.max_accel_m_s2}), "
        f"final {v[-1]:.3f} m/s (limit {CFG.max_surge_m_s} x gain)"
    )
    assert slope == pytest.approx(CFG.max_accel_m_s2, rel=1e-6)
    assert v[-1] == pytest.approx(CFG.max_surge_m_s * CFG.horizontal_tracking_gain, rel=0.01)
    assert np.all(np.diff(v) <= CFG.max_accel_m_s2 * 0.1 + 1e-12)
    _, tr = _run(np.array([0.0, -5.0, 5.0]), 10.0, 10.0, 0.1)
    sway, heave, r = tr[-1][0][1], tr[-1][0][2], tr[-1][1]
    print(f"sway {sway:.3f}, heave {heave:.3f} m/s, yaw rate {np.rad2deg(r):.1f} deg/s")
    assert sway == pytest.approx(-CFG.max_sway_m_s * CFG.horizontal_tracking_gain, rel=0.01)
    assert heave == pytest.approx(CFG.max_heave_m_s, rel=0.01)
    assert np.rad2deg(r) == pytest.approx(CFG.max_yaw_rate_deg_s, rel=0.01)


def test_current_drift_and_heading():
    cur = np.array([0.2, -0.1, 0.0])
    v, _ = _run(np.zeros(3), 0.0, 10.0, 0.1, current=cur)
    print(f"\ndrift after 10 s with current {cur}: {v.position_m}")
    np.testing.assert_allclose(v.position_m, [2.0, -1.0, 0.0], atol=1e-9)
    # Surge at heading 90 deg (east) moves east; the current adds on top.
    v2, _ = _run(np.array([0.4, 0.0, 0.0]), 0.0, 30.0, 0.1, yaw=np.pi / 2, current=cur)
    ground = v2.world_velocity_m_s
    print(f"heading east at 0.4 m/s commanded, over ground {ground}")
    np.testing.assert_allclose(
        ground, [0.2, 0.4 * CFG.horizontal_tracking_gain - 0.1, 0.0], atol=1e-3
    )
