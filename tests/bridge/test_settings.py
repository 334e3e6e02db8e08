from dataclasses import fields

import pytest

from bridge.settings import DEFAULT_CONFIG, Settings, load_settings
from fishaware.config import ConfigError, load_yaml


def test_default_config_has_every_section_and_loads():
    data = load_yaml(DEFAULT_CONFIG)
    assert set(data) == {f.name for f in fields(Settings)}
    s = load_settings()
    assert s.planner.standoff_body_lengths == 3.8
    assert s.runtime.watchdog.perception_timeout_s == 1.0


def test_user_file_sections_are_optional_and_checked(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("planner:\n  standoff_body_lengths: 5.0\n")
    assert load_settings(p).planner.standoff_body_lengths == 5.0
    p.write_text("runtime:\n  watchdog:\n    perception_timeout_s: -1\n")
    with pytest.raises(ConfigError, match=r"mine.yaml: runtime.watchdog.perception_timeout_s"):
        load_settings(p)
    p.write_text("plannr: {}\n")
    with pytest.raises(ConfigError, match=r"mine.yaml: plannr: expected one of the known keys"):
        load_settings(p)
