"""``fishaware run`` refuses bad input before it touches a vehicle (in process, no sockets)."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path

import cv2
import numpy as np
import pytest

from bridge import run_cli
from fishaware.config import load
from fishaware.rig import StereoRigConfig
from perception.calib_io import save_project
from perception.calibration import StereoCalibration

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def inputs(tmp_path: Path) -> dict[str, Path]:
    calib = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.05)  # 96x60
    save_project(calib, tmp_path / "calib.yaml")
    rec = tmp_path / "rec"
    (rec / "left").mkdir(parents=True)
    (rec / "right").mkdir()
    img = np.zeros((calib.image_height_px, calib.image_width_px, 3), np.uint8)
    cv2.imwrite(str(rec / "left" / "0.png"), img)
    cv2.imwrite(str(rec / "right" / "0.png"), img)
    (rec / "ground_truth.jsonl").write_text('{"index": 0, "stamp_s": 0.0}\n')
    return {"calib": tmp_path / "calib.yaml", "rec": rec, "dir": tmp_path}


def _args(inputs: dict[str, Path], *extra: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    run_cli.add_arguments(parser)
    base = [
        "--mavlink", "udpout:127.0.0.1:9",  # never reached: every case fails before connecting
        "--camera", str(inputs["rec"]), "--calib", str(inputs["calib"]),
        "--detector", f"ground-truth:{inputs['rec']}", "--out", str(inputs["dir"] / "runs"),
    ]  # fmt: skip
    return parser.parse_args([*base, *extra])


def _set(ns: argparse.Namespace, **kw: object) -> argparse.Namespace:
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def test_default_yaml_run_section_is_the_dataclass_default():
    assert load(run_cli.RunConfig, ROOT / "fishaware/config/default.yaml", "run") == (
        run_cli.RunConfig()
    )


@pytest.mark.parametrize(
    ("change", "needles"),
    [
        (lambda a, d: _set(a, camera=str(d / "nope.avi")), ["nope.avi", "no such file"]),
        (lambda a, d: _set(a, calib=[str(d / "missing.yaml")]), ["missing.yaml"]),
        (lambda a, d: _set(a, detector=str(d / "fins.onnx")), ["fins.onnx"]),
        (lambda a, d: _set(a, detector=f"ground-truth:{d}"), ["ground_truth.jsonl"]),
        (lambda a, d: _set(a, camera="/dev/video96"), ["/dev/video96"]),
    ],
    ids=["camera", "calib", "model", "ground-truth-dir", "device"],
)
def test_bad_input_exits_2_naming_it(inputs, capsys, change, needles):
    args = change(_args(inputs), inputs["dir"])
    rc = run_cli.run(args)
    out = capsys.readouterr().out
    print(out)
    assert rc == 2
    assert all(n in out for n in needles)
    assert not (inputs["dir"] / "runs").exists()  # refused before a run folder or a link


def test_bad_config_and_mission_name_file_and_key(inputs, capsys):
    cfg = inputs["dir"] / "bad.yaml"
    cfg.write_text("run:\n  camera:\n    max_frame_age_s: -1\n")
    assert run_cli.run(_args(inputs, "--config", str(cfg))) == 2
    out = capsys.readouterr().out
    print(out)
    assert "bad.yaml" in out and "run.camera.max_frame_age_s" in out and "-1" in out
    mission = inputs["dir"] / "m.yaml"
    mission.write_text("mission:\n  kind: zigzag\n")
    assert run_cli.run(_args(inputs, "--mission", str(mission))) == 2
    out = capsys.readouterr().out
    print(out)
    assert "m.yaml" in out and "mission.kind" in out and "zigzag" in out


def test_ground_truth_detector_needs_a_recording(inputs, capsys, monkeypatch):
    class _Device:
        name, paced, fps = "/dev/video0", False, 25.0

        def close(self) -> None:
            pass

    monkeypatch.setattr(run_cli, "open_camera", lambda *a, **k: _Device())
    assert run_cli.run(_args(inputs)) == 2
    assert "the camera must be one too" in capsys.readouterr().out


def test_run_folders_are_never_reused(tmp_path):
    now = datetime(2025, 1, 2, 3, 4, 5)
    a, b = run_cli.new_run_dir(tmp_path, now), run_cli.new_run_dir(tmp_path, now)
    print(a.name, b.name)
    assert a != b and a.is_dir() and b.is_dir()
    assert (a.name, b.name) == ("20250102-030405_run", "20250102-030405_run_2")
