"""``perception.calib_write``: what it writes loads back to the same calibration."""

import cv2
import numpy as np
import pytest
from perception_fixtures import distorted_calibration

from fishaware.rig import StereoRigConfig
from perception.calib_io import load_calibration
from perception.calib_write import main, save_opencv, save_ros_pair
from perception.calibration import StereoCalibration


def _same(a: StereoCalibration, b: StereoCalibration) -> None:
    assert (a.image_width_px, a.image_height_px) == (b.image_width_px, b.image_height_px)
    for name in ("K1", "D1", "K2", "D2", "R", "T_m", "R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_opencv_files_load_back_with_the_unit_inferred(tmp_path, unit):
    calib = distorted_calibration()  # |T| = 41.9 mm: only one unit fits either way
    ip, ep = save_opencv(calib, tmp_path / "intrinsics.yml", tmp_path / "extrinsics.yml", unit)
    back = load_calibration([ip, ep])
    _same(back, calib)
    assert f"translation unit {unit} inferred" in back.source
    fs = cv2.FileStorage(str(ep), cv2.FILE_STORAGE_READ)
    t = fs.getNode("T").mat().ravel()
    fs.release()
    scale = 1e3 if unit == "mm" else 1.0
    np.testing.assert_allclose(t, calib.T_m * scale)  # the file holds T in that unit


def test_ros_pair_loads_back_and_keeps_the_baseline_in_metres(tmp_path):
    calib = distorted_calibration()
    lp, rp = save_ros_pair(calib, tmp_path / "left.yaml", tmp_path / "right.yaml")
    back = load_calibration([lp, rp])
    np.testing.assert_allclose(back.K1, calib.K1)
    np.testing.assert_allclose(back.P2, calib.P2, atol=1e-12)
    assert back.baseline_m == pytest.approx(calib.baseline_m, rel=1e-12)
    # the ROS reader rebuilds R and T from the rectification: the same rig
    np.testing.assert_allclose(back.R, calib.R, atol=1e-12)
    np.testing.assert_allclose(back.T_m, -calib.R2.T @ [calib.baseline_m, 0, 0], atol=1e-12)


def test_existing_files_are_never_overwritten(tmp_path):
    calib = distorted_calibration()
    (tmp_path / "right.yaml").write_text("precious")
    with pytest.raises(FileExistsError, match=r"right\.yaml: expected a new file"):
        save_ros_pair(calib, tmp_path / "left.yaml", tmp_path / "right.yaml")
    assert not (tmp_path / "left.yaml").exists()
    assert (tmp_path / "right.yaml").read_text() == "precious"
    with pytest.raises(ValueError, match="translation_unit: expected one of"):
        save_opencv(calib, tmp_path / "i.yml", tmp_path / "e.yml", "cm")


def test_command_writes_the_default_rig_in_three_formats(tmp_path, capsys):
    assert main([str(tmp_path / "calib")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 5 and all(line.startswith("wrote ") for line in out)
    c = tmp_path / "calib"
    rig = StereoCalibration.from_rig(StereoRigConfig())
    for files in (
        [c / "opencv/intrinsics.yml", c / "opencv/extrinsics.yml"],
        [c / "ros/left.yaml", c / "ros/right.yaml"],
        [c / "fishaware.yaml"],
    ):
        got = load_calibration(files)
        assert got.focal_px == pytest.approx(rig.focal_px, rel=1e-12)
        assert got.baseline_m == pytest.approx(0.042, rel=1e-12)
    assert main([str(tmp_path / "calib")]) == 1  # a second time: refused, nothing replaced
    assert "expected a new file" in capsys.readouterr().err
