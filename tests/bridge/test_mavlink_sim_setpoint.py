"""ArduSub's SET_POSITION_TARGET_LOCAL_NED semantics in the simulator (no sockets)."""

import math

import numpy as np
import pytest

from sim_tests.autopilot.control import Limits, climb_rate_from_throttle
from sim_tests.autopilot.setpoint import parse_setpoint

POS = np.array([10.0, -2.0, 5.0])
YAW = math.pi / 2  # facing east


def parse(frame, mask, p=(0, 0, 0), v=(0, 0, 0), yaw=0.0, rate=0.0):
    return parse_setpoint(frame, mask, p, v, yaw, rate, POS, YAW)


def test_velocity_masks_and_frames():
    t = parse(1, 0x0DC7, v=(1, 0, 0.2))
    assert t.position_m is None and np.allclose(t.velocity_m_s, [1, 0, 0.2])
    assert t.yaw_rad is None and t.yaw_rate_rad_s is None
    for body_frame in (8, 9, 12):  # forward while facing east = east
        assert np.allclose(parse(body_frame, 0x0DC7, v=(1, 0, 0)).velocity_m_s, [0, 1, 0])
    t = parse(1, 0x05C7, v=(0, 0, 0), rate=0.3)
    assert t.yaw_rate_rad_s == 0.3 and t.yaw_rad is None
    t = parse(1, 0x09C7, yaw=1.0)
    assert t.yaw_rad == 1.0 and t.yaw_rate_rad_s is None


def test_position_frames():
    assert np.allclose(parse(1, 0x0DF8, p=(1, 2, 3)).position_m, [1, 2, 3])
    assert np.allclose(parse(7, 0x0DF8, p=(1, 2, 3)).position_m, POS + np.array([1, 2, 3]))
    assert np.allclose(parse(8, 0x0DF8, p=(1, 0, 0)).position_m, POS + np.array([0, 1, 0]))


@pytest.mark.parametrize(
    "frame,mask",
    [(0, 0x0DC7), (6, 0x0DC7), (1, 0x0DC7 & ~0x1C0), (1, 0x0FFF), (1, 0x0C07)],
)
def test_ignored(frame, mask):
    assert parse(frame, mask, v=(1, 0, 0)) is None


def test_nan_ignored():
    assert parse(1, 0x0DC7, v=(math.nan, 0, 0)) is None


def test_throttle_deadzone():
    lim = Limits(1.0, 0.6, 0.5, 1.0, 0.5, 0.4, 100)
    assert climb_rate_from_throttle(500, lim) == 0.0
    assert climb_rate_from_throttle(599, lim) == 0.0
    assert climb_rate_from_throttle(1000, lim) == pytest.approx(-0.5)
    assert climb_rate_from_throttle(0, lim) == pytest.approx(0.4)
    assert climb_rate_from_throttle(800, lim) == pytest.approx(-0.25)
