"""The example data under ``examples/`` loads, so the README's first ten minutes cannot rot.

Both shipped calibrations pass ``fishaware calib check``, the recording opens as ``perceive``
and ``run`` open it, its ground truth parses and holds fins at the 3-5 m it was rendered at,
the mission loads, and every ``examples/`` path the README's first-ten-minutes section names
exists.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from bridge.frame_source import open_camera
from fishaware.cli import main
from fishaware.config import from_mapping, load_yaml
from fishaware.frames import Frame
from fishaware.mission import MissionConfig
from fishaware.rig import StereoRigConfig
from perception.calib_io import load_calibration
from perception.calibration import StereoCalibration
from perception.detector import GroundTruthDetector
from perception.offline import open_image_folder

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "examples"
REC = EX / "recording"
FRAMES = 30


@pytest.mark.parametrize(
    "files",
    [
        ["calib/opencv/intrinsics.yml", "calib/opencv/extrinsics.yml"],
        ["calib/ros/left.yaml", "calib/ros/right.yaml"],
        ["calib/fishaware.yaml"],
    ],
    ids=["opencv", "ros", "project"],
)
def test_shipped_calibrations_pass_calib_check(files, capsys):
    paths = [str(EX / f) for f in files]
    assert main(["calib", "check", *paths]) == 0
    out = capsys.readouterr().out
    print(out)
    assert "1920 x 1200 px" in out and "baseline              42.00 mm" in out
    assert re.search(r"4\.00\s+13\.87\s+0\.2883", out)  # disparity and depth step at 4 m
    rig = StereoCalibration.from_rig(StereoRigConfig())
    assert load_calibration(paths).focal_px == pytest.approx(rig.focal_px, rel=1e-12)


def test_shipped_recording_opens_as_perceive_and_run_open_it():
    calib = load_calibration([REC / "calib.yaml"])
    half = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.5)
    np.testing.assert_allclose(calib.K1, half.K1, rtol=1e-12)  # the default rig at half size
    size = (calib.image_width_px, calib.image_height_px)
    assert size == (960, 600)
    rec = open_image_folder(REC)  # fishaware perceive --images
    assert (rec.image_size_px, rec.frame_count) == (size, FRAMES)
    cam = open_camera(str(REC), expected_size_px=size)  # fishaware run --camera
    try:
        assert cam.fps == pytest.approx(5.0)  # from stamps.csv
    finally:
        cam.close()
    frames = list(rec.frames(25.0))
    assert len(frames) == FRAMES
    assert frames[-1].stamp_s == pytest.approx((FRAMES - 1) / 5.0)
    assert frames[0].left.shape == (600, 960, 3)


def test_shipped_ground_truth_parses_with_fins_at_3_to_5_m():
    det = GroundTruthDetector.load(REC)
    records = [det.record(k / 5.0) for k in range(FRAMES)]
    assert all(r is not None for r in records)
    z = np.array([p[2] for r in records if r for p in r["fin_position_m"]["xyz"]])
    print(f"fin depths {z.min():.2f}-{z.max():.2f} m over {len(z)} fin-frames")
    assert z.min() >= 3.0 - 0.7 and z.max() <= 5.0 + 0.7  # 0.1 m/s for 6 s from 3-5 m
    boxes = det.detect(np.zeros((600, 960, 3), np.uint8), 0.0, Frame.CAM_LEFT_OPTICAL)
    assert len(boxes) >= 5  # of the 8 fish, those visible enough to detect


def test_shipped_mission_loads():
    data = load_yaml(EX / "mission_descent.yaml")
    m = from_mapping(MissionConfig, data["mission"], "mission_descent.yaml", "mission")
    assert m.kind == "waypoints" and np.allclose(m.waypoints_m, [[0.0, 0.0, 7.5]])


def test_examples_stay_small_and_every_readme_path_exists():
    total = sum(p.stat().st_size for p in EX.rglob("*") if p.is_file())
    print(f"examples/: {total / 1e6:.2f} MB")
    assert total < 5e6
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("## First ten minutes", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"examples/[\w./-]*[\w]", section))
    print(sorted(named))
    assert len(named) >= 5
    missing = [n for n in sorted(named) if not (REPO / n).exists()]
    assert missing == []
