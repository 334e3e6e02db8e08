"""bridge.settings: default.yaml overlaid with the user's file, one loader for every entry point."""

from __future__ import annotations

import argparse
import dataclasses
import shutil
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import pytest
import yaml

import bridge.settings as settings_mod
from bridge import run_cli
from bridge.settings import DEFAULT_CONFIG, Settings, given, load_settings, merge
from fishaware.config import ConfigError, load_yaml


def test_default_config_has_every_section_and_loads():
    data = load_yaml(DEFAULT_CONFIG)
    assert set(data) == {f.name for f in fields(Settings)}
    s = load_settings()
    assert s.planner.standoff_body_lengths == 3.8
    assert s.runtime.watchdog.perception_timeout_s == 1.0


def _default_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, **planner: Any) -> Path:
    """A copy of default.yaml with some planner values changed, made the shipped default."""
    data = yaml.safe_load(DEFAULT_CONFIG.read_text(encoding="utf-8"))
    data["planner"].update(planner)
    path = tmp_path / "default.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    monkeypatch.setattr(settings_mod, "DEFAULT_CONFIG", path)
    return path


def test_default_yaml_is_read_not_the_dataclass_defaults(tmp_path, monkeypatch):
    _default_copy(tmp_path, monkeypatch, standoff_body_lengths=4.4)
    assert load_settings(None).planner.standoff_body_lengths == 4.4
    user = tmp_path / "mine.yaml"
    user.write_text("runtime:\n  rate_hz: 10.0\n", encoding="utf-8")
    assert load_settings(user).planner.standoff_body_lengths == 4.4  # the user left it alone


def test_user_file_overlays_only_what_it_names(tmp_path, monkeypatch):
    _default_copy(tmp_path, monkeypatch, standoff_body_lengths=4.4)
    base = load_settings(None)
    user = tmp_path / "mine.yaml"
    user.write_text(
        "planner:\n  hard_min_body_lengths: 1.5\n"
        "runtime:\n  watchdog:\n    perception_timeout_s: 0.7\n"
        "mission:\n",  # an empty section keeps the default's
        encoding="utf-8",
    )
    got = load_settings(user)
    want = replace(
        base,
        planner=replace(base.planner, hard_min_body_lengths=1.5),
        runtime=replace(
            base.runtime, watchdog=replace(base.runtime.watchdog, perception_timeout_s=0.7)
        ),
    )
    assert got == want
    assert got.planner.standoff_body_lengths == 4.4 and got.planner.hard_min_body_lengths == 1.5
    user.write_text("", encoding="utf-8")  # an empty file changes nothing
    assert load_settings(user) == base


def test_user_file_sections_are_optional_and_checked(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("planner:\n  standoff_body_lengths: 5.0\n")
    assert load_settings(p).planner.standoff_body_lengths == 5.0
    p.write_text("runtime:\n  watchdog:\n    perception_timeout_s: -1\n")
    with pytest.raises(ConfigError, match=r"mine.yaml: runtime.watchdog.perception_timeout_s"):
        load_settings(p)
    p.write_text("plannr: {}\n")
    with pytest.raises(ConfigError) as err:
        load_settings(p)
    assert str(err.value) == f"{p}: plannr: unknown key; did you mean 'planner'?"
    p.write_text("- planner\n")
    with pytest.raises(ConfigError, match=r"mine.yaml: <root>: expected a mapping of sections"):
        load_settings(p)


def test_a_key_typo_names_the_closest_key(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("planner:\n  standof_body_lengths: 5.0\n")
    with pytest.raises(ConfigError) as err:
        load_settings(p)
    print(err.value)
    assert str(err.value) == (
        f"{p}: planner.standof_body_lengths: unknown key; did you mean 'standoff_body_lengths'?"
    )
    # a key written one level too high
    p.write_text("runtime:\n  perception_timeout_s: 0.5\n")
    with pytest.raises(ConfigError) as err:
        load_settings(p)
    assert str(err.value).endswith(
        "runtime.perception_timeout_s: unknown key; did you mean 'watchdog.perception_timeout_s'?"
    )


def test_errors_name_the_file_that_gave_the_value(tmp_path, monkeypatch):
    default = _default_copy(tmp_path, monkeypatch, max_speed_vertical_m_s=-1.0)
    user = tmp_path / "mine.yaml"
    user.write_text("planner:\n  standoff_body_lengths: 4.0\n", encoding="utf-8")
    with pytest.raises(ConfigError) as err:  # the broken value is the default file's
        load_settings(user)
    assert err.value.source == str(default)
    assert err.value.key_path == "planner.max_speed_vertical_m_s"
    user.write_text("planner:\n  max_speed_vertical_m_s: 0.2\n", encoding="utf-8")
    assert load_settings(user).planner.max_speed_vertical_m_s == 0.2  # the user's value wins
    # a cross-field rule broken by the user's value names the user's file and the section
    _default_copy(tmp_path, monkeypatch)
    user.write_text("planner:\n  hard_min_body_lengths: 9.0\n", encoding="utf-8")
    with pytest.raises(ConfigError) as err:
        load_settings(user)
    print(err.value)
    assert err.value.source == str(user) and err.value.key_path == "planner"


def test_merge_and_given():
    base = {"a": {"b": 1, "c": [1, 2]}, "d": 3}
    assert merge(base, {"a": {"c": [5]}, "e": 1}) == {"a": {"b": 1, "c": [5]}, "d": 3, "e": 1}
    assert merge(base, {"a": None}) == base
    assert merge(base, {"d": None}) == {"a": {"b": 1, "c": [1, 2]}, "d": None}
    assert base == {"a": {"b": 1, "c": [1, 2]}, "d": 3}  # untouched
    user = {"a": {"c": [5, {"x": 1}]}, "f": 2}
    assert given(user, "a.c[1].x") and given(user, "a.c[0]") and given(user, "f.g")
    assert not given(user, "a.b") and not given(user, "a.c[2]") and not given(user, "d")


# ------------------------------------------------- the same settings through every entry point


class _Captured(Exception):
    """Raised by the stand-in for run_closed_loop once it has seen its arguments."""


def _capture_closed_loop(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    import sim_tests.closed_loop as closed_loop

    seen: dict[str, Any] = {}

    def fake(cfg, seed=None, duration_s=None, loop=None, planner_cfg=None, tracker_cfg=None,
             runtime_cfg=None, *args, **kwargs):  # fmt: skip
        seen.update(planner=planner_cfg, tracker=tracker_cfg, runtime=runtime_cfg)
        raise _Captured

    monkeypatch.setattr(closed_loop, "run_closed_loop", fake)
    return seen


def test_run_sim_and_tune_get_the_same_settings(tmp_path, monkeypatch):
    from fishaware.cli import main as cli_main
    from sim_tests.tune import execute_run
    from sim_tests.tune_config import expand, sweep_from_mapping

    _default_copy(tmp_path, monkeypatch, standoff_body_lengths=4.4)
    user = tmp_path / "mine.yaml"
    user.write_text("estimation:\n  tracker:\n    confirm_after_s: 0.45\n", encoding="utf-8")
    want = load_settings(user)
    assert (want.planner.standoff_body_lengths, want.estimation.tracker.confirm_after_s) == (
        4.4, 0.45,
    )  # fmt: skip

    def run_args(config: Path | None) -> argparse.Namespace:
        return argparse.Namespace(config=config, mission=None, signing_key=None)

    # fishaware run, without and with --config
    assert run_cli._load_configs(run_args(None)).planner.standoff_body_lengths == 4.4
    cfg = run_cli._load_configs(run_args(user))
    assert cfg.planner == want.planner and cfg.estimation == want.estimation
    assert cfg.runtime == want.runtime and cfg.run == want.run
    # fishaware sim (the closed loop gets the settings' sections)
    seen = _capture_closed_loop(monkeypatch)
    with pytest.raises(_Captured):
        cli_main(["sim", "--config", str(user), "--duration", "1", "--quiet", "--no-plots",
                  "--out", str(tmp_path / "sim")])  # fmt: skip
    assert seen["planner"] == want.planner
    assert seen["tracker"] == want.estimation.tracker and seen["runtime"] == want.runtime
    seen.clear()
    with pytest.raises(_Captured):
        cli_main(["sim", "--duration", "1", "--quiet", "--out", str(tmp_path / "sim")])
    assert seen["planner"].standoff_body_lengths == 4.4
    # fishaware tune: the sweep's base config, with the sweep's planner values over it
    sweep = sweep_from_mapping(
        {"config": str(user), "scenarios": ["transit"], "duration_s": 1.0,
         "planner": {"max_speed_horizontal_m_s": 0.3}},
        "sweep.yaml",
    )  # fmt: skip
    (spec,) = expand(sweep).runs
    with pytest.raises(_Captured):
        execute_run(spec)
    assert seen["planner"] == replace(want.planner, max_speed_horizontal_m_s=0.3)
    assert seen["tracker"] == want.estimation.tracker and seen["runtime"] == want.runtime
    # the base config is part of each closed-loop run's key
    default_sweep = dataclasses.replace(sweep, base=dataclasses.replace(
        sweep.base, tracker=load_settings(None).estimation.tracker))  # fmt: skip
    assert expand(default_sweep).runs[0].key != spec.key


def test_run_mission_file_replaces_the_mission_section(tmp_path):
    mission = tmp_path / "m.yaml"
    mission.write_text("mission:\n  kind: hold\n  depth_m: 3.0\n", encoding="utf-8")
    args = argparse.Namespace(config=None, mission=mission, signing_key=Path("key.bin"))
    cfg = run_cli._load_configs(args)
    assert (cfg.mission.kind, cfg.mission.depth_m) == ("hold", 3.0)
    assert cfg.mavlink.signing_key_file == "key.bin"
    assert cfg.planner == load_settings(None).planner


def test_copy_of_shipped_default_is_the_default(tmp_path, monkeypatch):
    path = tmp_path / "default.yaml"
    shutil.copy(DEFAULT_CONFIG, path)
    monkeypatch.setattr(settings_mod, "DEFAULT_CONFIG", path)
    assert load_settings(None) == load_settings(DEFAULT_CONFIG)
