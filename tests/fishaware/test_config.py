from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest

from fishaware.config import (
    ConfigError,
    UnknownKeyError,
    from_mapping,
    load,
    spec,
    suggest_keys,
    to_mapping,
)
from fishaware.mission import MissionConfig
from fishaware.rig import StereoRigConfig, VehicleBodyConfig


@dataclass(frozen=True)
class Inner:
    gain: float = spec(1.0, 0.0, 10.0, "a gain")
    mode: Literal["a", "b"] = spec("a", doc="a mode")


@dataclass(frozen=True)
class Outer:
    rate_hz: float = spec(10.0, 0.0, 100.0, "rate", lo_open=True)
    count: int = spec(3, 1, 10, "count")
    offsets_m: tuple[float, float] = spec((0.0, 0.0), doc="offsets")
    inner: Inner = spec(Inner(), doc="nested")


def test_defaults_and_values():
    c = from_mapping(Outer, {"rate_hz": 5, "inner": {"mode": "b"}})
    assert c.rate_hz == 5.0 and isinstance(c.rate_hz, float)
    assert c.inner.mode == "b" and c.inner.gain == 1.0
    assert from_mapping(Outer, to_mapping(c)) == c


@pytest.mark.parametrize(
    ("data", "key", "expected", "found"),
    [
        ({"rate_hz": "fast"}, "rate_hz", "a number", "fast"),
        ({"rate_hz": 0.0}, "rate_hz", "a value in (0.0, 100.0]", 0.0),
        ({"count": 2.5}, "count", "an integer", 2.5),
        ({"count": True}, "count", "an integer", True),
        ({"offsets_m": [1.0]}, "offsets_m", "a list of 2 values", [1.0]),
        ({"inner": {"gain": 11}}, "inner.gain", "a value in [0.0, 10.0]", 11.0),
        ({"inner": {"mode": "c"}}, "inner.mode", "one of 'a', 'b'", "c"),
        ({"inner": 3}, "inner", "a mapping", 3),
    ],
)
def test_errors_name_key_expected_and_found(data, key, expected, found):
    with pytest.raises(ConfigError) as err:
        from_mapping(Outer, data, "cfg.yaml")
    e = err.value
    assert e.source == "cfg.yaml" and e.key_path == key
    assert expected in e.expected and e.found == found
    assert str(e).startswith(f"cfg.yaml: {key}: expected ")


@dataclass(frozen=True)
class Wide:
    standoff_body_lengths: float = spec(3.8)
    standoff_no_worse_than_hold: bool = spec(True)
    hard_min_body_lengths: float = spec(1.0)
    max_speed_horizontal_m_s: float = spec(0.5)
    max_speed_vertical_m_s: float = spec(0.3)
    approach_speed_m_s: float = spec(0.2)
    blind_speed_m_s: float = spec(0.1)
    crowd_speed_m_s: float = spec(0.03)
    horizon_s: float = spec(4.0)
    inner: Inner = spec(Inner())


@pytest.mark.parametrize(
    ("key", "message"),
    [
        # a typo names the one closest key, not a list
        ("standof_body_lengths", "did you mean 'standoff_body_lengths'?"),
        ("Max_Speed_Horizontal_m_s", "did you mean 'max_speed_horizontal_m_s'?"),
        # a short form names the keys it abbreviates
        ("max_speed_m_s", "did you mean 'max_speed_vertical_m_s' or 'max_speed_horizontal_m_s'?"),
        ("standoff", "did you mean 'standoff_body_lengths' or 'standoff_no_worse_than_hold'?"),
        # a key one level too high
        ("gain", "did you mean 'inner.gain'?"),
        # nothing close: at most 8 keys listed, and how many more there are
        ("zzz", "expected one of approach_speed_m_s, blind_speed_m_s, crowd_speed_m_s, "
                "hard_min_body_lengths, horizon_s, inner, max_speed_horizontal_m_s, "
                "max_speed_vertical_m_s (and 2 more)"),
    ],
)  # fmt: skip
def test_unknown_key_suggests_the_closest_keys_first(key, message):
    with pytest.raises(UnknownKeyError) as err:
        from_mapping(Wide, {"horizon_s": 2.0, key: 1.0}, "cfg.yaml", "planner")
    e = err.value
    print(e)
    assert str(e) == f"cfg.yaml: planner.{key}: unknown key; {message}"
    assert isinstance(e, ConfigError) and e.key_path == f"planner.{key}" and e.found == key
    assert e.expected.startswith("one of the known keys approach_speed_m_s, blind_speed_m_s")
    assert len(e.known) == 10


def test_unknown_key_in_a_small_mapping_lists_every_key_and_moves_with_its_source():
    with pytest.raises(UnknownKeyError) as err:
        from_mapping(Outer, {"cout": 2}, "a.yaml")
    assert str(err.value) == "a.yaml: cout: unknown key; did you mean 'count'?"
    moved = err.value.with_source("b.yaml")
    assert str(moved) == "b.yaml: cout: unknown key; did you mean 'count'?"
    assert (moved.key_path, moved.found) == ("cout", "cout")
    with pytest.raises(UnknownKeyError) as err:
        from_mapping(Outer, {"qq": 2}, "a.yaml")
    assert (
        str(err.value)
        == "a.yaml: qq: unknown key; expected one of count, inner, offsets_m, rate_hz"
    )
    # the first unknown key in file order is the one reported
    with pytest.raises(UnknownKeyError, match=r"a.yaml: zz: "):
        from_mapping(Outer, {"zz": 1, "aa": 2}, "a.yaml")


def test_suggest_keys_known_answers():
    known = ["rate_hz", "count", "offsets_m"]
    assert suggest_keys("rate", known) == ("rate_hz",)
    assert suggest_keys("offset_m", known) == ("offsets_m",)
    assert suggest_keys("xyz", known) == ()
    assert suggest_keys("gain", known, {"inner": ["gain", "mode"]}) == ("inner.gain",)


def test_load_file_errors(tmp_path: Path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("outer:\n  count: [1,\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: line \d+: expected valid YAML"):
        load(Outer, bad, "outer")
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=r"nope.yaml: <root>: expected a readable YAML file"):
        load(Outer, missing)
    good = tmp_path / "good.yaml"
    good.write_text("outer:\n  count: 4\n")
    assert load(Outer, good, "outer").count == 4


def test_shipped_default_config_loads_every_known_section():
    """Every section of the shipped default config is valid for its component."""
    path = Path(__file__).resolve().parents[2] / "fishaware" / "config" / "default.yaml"
    sections = {"rig": StereoRigConfig, "vehicle_body": VehicleBodyConfig, "mission": MissionConfig}
    for name, cls in sections.items():
        load(cls, path, name)


def test_rig_geometry():
    rig = StereoRigConfig()
    # 72 deg HFOV on 1920 px -> f ~ 1321 px; a fin at 0.7 m moves ~80 px between views.
    assert 1300 < rig.focal_px < 1340
    assert 75 < rig.focal_px * rig.baseline_m / 0.7 < 85
    T = rig.T_body_cam()
    # the camera looks along body +x
    import numpy as np

    np.testing.assert_allclose(T.rotate([0, 0, 1.0]), [1, 0, 0], atol=1e-12)
