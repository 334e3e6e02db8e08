"""Round trips and known answers for the MAVLink boundary conversions and pure helpers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.mavlink import convert
from bridge.mavlink.config import StickMapping
from bridge.mavlink.signing import load_signing_key
from bridge.mavlink.sticks import NEUTRAL, sticks_to_velocity, velocity_to_sticks
from fishaware.frames import enu_to_ned, ned_to_enu

finite = st.floats(-1e3, 1e3, allow_nan=False)


def test_known_answers():
    assert convert.deg_to_dege7(63.4305149) == 634305149
    assert convert.depth_m_to_relative_alt_mm(12.345) == -12345
    assert convert.relative_alt_mm_to_depth_m(-12345) == pytest.approx(12.345)
    assert convert.heading_rad_to_cdeg(-math.pi / 2) == 27000
    assert convert.m_s_to_cm_s(0.256) == 26
    assert convert.m_s_to_cm_s(1e6) == 32767
    assert convert.hz_to_interval_us(10.0) == 100_000
    assert convert.interval_us_to_hz(-1) == 0.0
    with pytest.raises(ValueError, match="message interval"):
        convert.interval_us_to_hz(0)
    assert convert.encode_flight_sw_version(4, 7, 0) == 0x040700FF
    assert convert.cdeg_to_heading_rad(65535) != convert.cdeg_to_heading_rad(65535)  # NaN


@settings(max_examples=200, deadline=None)
@given(st.floats(-90, 90), st.floats(-180, 180))
def test_dege7_round_trip(lat, lon):
    assert convert.dege7_to_deg(convert.deg_to_dege7(lat)) == pytest.approx(lat, abs=5.1e-8)
    assert convert.dege7_to_deg(convert.deg_to_dege7(lon)) == pytest.approx(lon, abs=5.1e-8)


@settings(max_examples=200, deadline=None)
@given(finite)
def test_mm_cm_s_mv_round_trips(x):
    assert convert.mm_to_m(convert.m_to_mm(x)) == pytest.approx(x, abs=5e-4 + 1e-9)
    d = convert.relative_alt_mm_to_depth_m(convert.depth_m_to_relative_alt_mm(x))
    assert d == pytest.approx(x, abs=5e-4 + 1e-9)
    v = max(-300.0, min(300.0, x))
    assert convert.cm_s_to_m_s(convert.m_s_to_cm_s(v)) == pytest.approx(v, abs=5e-3 + 1e-9)
    volts = abs(x) % 60
    assert convert.mv_to_volts(convert.volts_to_mv(volts)) == pytest.approx(volts, abs=5e-4 + 1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(-10 * math.pi, 10 * math.pi))
def test_heading_round_trip(yaw):
    back = convert.cdeg_to_heading_rad(convert.heading_rad_to_cdeg(yaw))
    err = (back - yaw + math.pi) % (2 * math.pi) - math.pi
    assert abs(err) <= math.radians(0.005) + 1e-12


@settings(max_examples=100, deadline=None)
@given(st.floats(-80, 80), st.floats(-179, 179), st.floats(-500, 500), st.floats(-500, 500))
def test_latlon_offset_round_trip(lat0, lon0, north, east):
    lat, lon = convert.ned_to_latlon(lat0, lon0, north, east)
    n2, e2 = convert.latlon_to_ned(lat0, lon0, lat, lon)
    assert (n2, e2) == pytest.approx((north, east), abs=1e-6)
    # and through the degE7 wire format: ~1 cm
    lat_w = convert.dege7_to_deg(convert.deg_to_dege7(lat))
    lon_w = convert.dege7_to_deg(convert.deg_to_dege7(lon))
    n3, e3 = convert.latlon_to_ned(lat0, lon0, lat_w, lon_w)
    assert abs(n3 - north) < 0.01 and abs(e3 - east) < 0.01


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=3, max_size=3))
def test_ned_enu_round_trip(v):
    assert np.allclose(enu_to_ned(ned_to_enu(v)), v)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1, 1), st.floats(-0.6, 0.6), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0))
def test_sticks_round_trip(u, v, w, r):
    m = StickMapping()
    sticks = velocity_to_sticks(np.array([u, v, w]), r, m)
    assert all(-1000 <= s <= 1000 for s in sticks) and 0 <= sticks[2] <= 1000
    back, r2 = sticks_to_velocity(sticks, m)
    assert back[0] == pytest.approx(u, abs=1e-3) and back[1] == pytest.approx(v, abs=1e-3)
    # heave below 0.1 % of full stick rounds to neutral; elsewhere 1 z-unit resolution
    assert back[2] == pytest.approx(w, abs=2e-3)
    assert r2 == pytest.approx(r, abs=2e-3)


def test_sticks_known_answers():
    m = StickMapping()
    assert velocity_to_sticks(np.zeros(3), 0.0, m) == NEUTRAL
    x, y, z, r = velocity_to_sticks(np.array([0.5, -0.3, -0.25]), math.radians(30), m)
    print("sticks for (0.5, -0.3, -0.25 up) m/s, 30 deg/s:", (x, y, z, r))
    assert (x, y, r) == (500, -500, 500)
    assert z == 500 + 100 + 200  # climb: past the deadzone, half of the remaining travel
    assert velocity_to_sticks(np.array([5.0, 0, 5.0]), 0.0, m)[::2] == (1000, 0)


def test_signing_key_formats(tmp_path):
    raw = bytes(range(32))
    (tmp_path / "raw.key").write_bytes(raw)
    (tmp_path / "hex.key").write_text(raw.hex() + "\n")
    (tmp_path / "pass.key").write_text("salmon pen 7\n")
    (tmp_path / "empty.key").write_text("\n")
    assert load_signing_key(tmp_path / "raw.key") == raw
    assert load_signing_key(tmp_path / "hex.key") == raw
    assert len(load_signing_key(tmp_path / "pass.key")) == 32
    with pytest.raises(ValueError, match=r"empty\.key: expected 32 raw bytes"):
        load_signing_key(tmp_path / "empty.key")
    with pytest.raises(ValueError, match=r"missing\.key: expected a readable"):
        load_signing_key(tmp_path / "missing.key")
