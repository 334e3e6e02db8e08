"""The shipped ``mavlink`` config section is MavlinkConfig's defaults, every field written out."""

import dataclasses
from pathlib import Path

import pytest
import yaml

from bridge.mavlink.config import MavlinkConfig, StickMapping
from fishaware.config import ConfigError, load

DEFAULT = Path(__file__).resolve().parents[2] / "fishaware" / "config" / "default.yaml"


def test_default_yaml_mavlink_section_is_the_dataclass_default():
    assert load(MavlinkConfig, DEFAULT, "mavlink") == MavlinkConfig()
    section = yaml.safe_load(DEFAULT.read_text())["mavlink"]
    fields = {f.name for f in dataclasses.fields(MavlinkConfig)}
    sticks = {f.name for f in dataclasses.fields(StickMapping)}
    print(f"mavlink section: {len(section)} keys, sticks: {len(section['sticks'])} keys")
    assert set(section) == fields and set(section["sticks"]) == sticks  # documented in full


@pytest.mark.parametrize(
    ("text", "key", "found"),
    [
        ("mavlink: {link_timeout_s: 0.05}", "mavlink.link_timeout_s", "0.05"),
        ("mavlink: {path: fast}", "mavlink.path", "fast"),
        ("mavlink: {body_frame: 9}", "mavlink.body_frame", "9"),
        ("mavlink: {sticks: {surge_full_m_s: -1}}", "mavlink.sticks.surge_full_m_s", "-1"),
        ("mavlink: {hartbeat_period_s: 1}", "mavlink.hartbeat_period_s", "hartbeat"),
    ],
)
def test_bad_mavlink_values_name_file_key_and_value(tmp_path, text, key, found):
    f = tmp_path / "user.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load(MavlinkConfig, f, "mavlink")
    msg = str(err.value)
    print(msg)
    assert str(f) in msg and key in msg and found in msg
