from pathlib import Path

import numpy as np
import pytest
import yaml
from perception_fixtures import distorted_calibration, write_opencv, write_ros

from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from perception.calib_io import load_calibration, load_opencv, save_project
from perception.calibration import CalibrationError, StereoCalibration


def _same(a: StereoCalibration, b: StereoCalibration) -> None:
    np.testing.assert_allclose(a.K1, b.K1, atol=1e-9)
    np.testing.assert_allclose(a.D2, b.D2, atol=1e-12)
    np.testing.assert_allclose(a.R, b.R, atol=1e-9)
    np.testing.assert_allclose(a.T_m, b.T_m, atol=1e-9)
    np.testing.assert_allclose(a.P2, b.P2, atol=1e-6)
    assert abs(a.baseline_m - b.baseline_m) < 1e-9


def test_from_rig_matches_rig_geometry():
    rig = StereoRigConfig()
    c = StereoCalibration.from_rig(rig)
    print("f", c.focal_px, "b", c.baseline_m, "d(0.7 m)", float(c.disparity_px(0.7)))
    assert c.baseline_m == pytest.approx(0.042)
    assert c.focal_px == pytest.approx(rig.focal_px)
    assert float(c.disparity_px(0.7)) == pytest.approx(rig.focal_px * 0.042 / 0.7)
    # The right camera centre sits +b along left x.
    np.testing.assert_allclose(-c.R.T @ c.T_m, [0.042, 0, 0], atol=1e-12)
    half = c.scaled(0.5)
    assert (half.image_width_px, half.image_height_px) == (960, 600)
    assert half.focal_px == pytest.approx(c.focal_px / 2)


def test_rectify_points_round_trip_and_rows_agree():
    c = distorted_calibration()
    rng = np.random.default_rng(1)
    p = np.column_stack(
        [rng.uniform(-0.8, 0.8, 50), rng.uniform(-0.5, 0.5, 50), rng.uniform(0.5, 4, 50)]
    )
    pl = c.project(p, Frame.CAM_LEFT_OPTICAL)
    pr = c.project(p, Frame.CAM_RIGHT_OPTICAL)
    rl = c.rectify_points(pl, Frame.CAM_LEFT_OPTICAL)
    rr = c.rectify_points(pr, Frame.CAM_RIGHT_OPTICAL)
    row_err = np.abs(rl[:, 1] - rr[:, 1]).max()
    back = c.unrectify_points(rl, Frame.CAM_LEFT_OPTICAL)
    print("max row offset after rectification", row_err, "round trip", np.abs(back - pl).max())
    assert row_err < 0.01
    np.testing.assert_allclose(back, pl, atol=0.01)


def test_opencv_pair_loads_in_mm_and_computes_rectification_when_absent(tmp_path: Path):
    c = distorted_calibration()
    ip, ep = write_opencv(c, tmp_path)
    loaded = load_calibration([str(ep), str(ip)], translation_unit="mm")
    _same(loaded, c)
    (tmp_path / "b").mkdir()
    ip2, ep2 = write_opencv(c, tmp_path / "b", unit_scale=1.0, with_rect=False)
    _same(load_opencv(ip2, ep2, "m"), c)


def _zed_like(baseline_m: float) -> StereoCalibration:
    """The fixture rig with its T scaled to ``baseline_m`` (a ZED has 0.0652 m... or 0.12 m)."""
    c = distorted_calibration()
    T = c.T_m * baseline_m / np.linalg.norm(c.T_m)
    return StereoCalibration(1920, 1200, c.K1, c.D1, c.K2, c.D2, c.R, T, source="fixture")


@pytest.mark.parametrize(
    ("baseline_m", "unit_scale", "unit"),
    [(0.0652, 1.0, "m"), (0.0419, 1000.0, "mm"), (0.012, 1.0, "m"), (0.9, 1000.0, "mm")],
)
def test_opencv_unit_is_inferred_where_only_one_is_plausible(
    tmp_path: Path, baseline_m: float, unit_scale: float, unit: str
):
    c = _zed_like(baseline_m)
    ip, ep = write_opencv(c, tmp_path, unit_scale=unit_scale)
    loaded = load_calibration([ip, ep])
    print(loaded.source)
    _same(loaded, c)
    t = baseline_m * unit_scale
    other = "mm" if unit == "m" else "m"
    in_other_mm = baseline_m * 1e3 * (1e3 if other == "m" else 1e-3)
    assert (
        f"translation unit {unit} inferred: |T| = {t:g} is a {baseline_m * 1e3:g} mm baseline "
        f"in {unit} and {in_other_mm:g} mm in {other}, and only {unit} is inside the 10-1000 mm"
    ) in loaded.source
    # A declared unit is used as declared: no inference, no note.
    assert "translation unit" not in load_calibration([ip, ep], translation_unit=unit).source


@pytest.mark.parametrize("t", [3.0, 0.005, 5000.0])
def test_opencv_unit_is_refused_where_no_unit_is_plausible(tmp_path: Path, t: float):
    # |T| = 3: 3 m is too wide for an ROV rig and 3 mm too narrow, so the unit must be declared.
    c = distorted_calibration()
    ip, ep = write_opencv(c, tmp_path, unit_scale=t / np.linalg.norm(c.T_m))
    with pytest.raises(CalibrationError) as err:
        load_calibration([ip, ep])
    print(err.value)
    assert str(err.value).startswith(
        f"{ep}: translation unit: expected a declared unit of T, 'm' or 'mm' (e.g. "
        f"--translation-unit mm), found none, and |T| = {t:g} cannot be told apart "
        f"({t * 1e3:g} mm if in m, {t:g} mm if in mm: neither in the 10-1000 mm"
    )


def test_opencv_unit_mix_up_is_caught(tmp_path: Path):
    c = distorted_calibration()
    ip, ep = write_opencv(c, tmp_path)  # T in mm
    with pytest.raises(CalibrationError, match=r"extrinsics.yml: T: .*looks like millimetres"):
        load_calibration([ip, ep], translation_unit="m")


def test_opencv_missing_size_field_and_wrong_shape(tmp_path: Path):
    c = distorted_calibration()
    ip, ep = write_opencv(c, tmp_path, with_size=False)
    with pytest.raises(
        CalibrationError, match=r"intrinsics.yml: image size: expected .*--image-size"
    ):
        load_calibration([ip, ep], translation_unit="mm")
    ok = load_calibration([ip, ep], translation_unit="mm", image_size_px=(1920, 1200))
    assert ok.image_width_px == 1920
    text = ip.read_text().replace("rows: 3\n   cols: 3", "rows: 1\n   cols: 9", 1)
    ip.write_text(text)
    with pytest.raises(
        CalibrationError, match=r"intrinsics.yml: K1: expected shape \(3, 3\), found shape \(1, 9\)"
    ):
        load_calibration([ip, ep], translation_unit="mm", image_size_px=(1920, 1200))


def test_ros_pair_loads(tmp_path: Path):
    c = distorted_calibration()
    lp, rp = write_ros(c, tmp_path)
    loaded = load_calibration([lp, rp])
    _same(loaded, c)
    np.testing.assert_allclose(loaded.Q, c.Q, atol=1e-6)


def test_ros_pair_given_right_first_is_recognised_as_swapped(tmp_path: Path):
    c = distorted_calibration()
    lp, rp = write_ros(c, tmp_path)
    p03 = float(c.P2[0, 3])  # -fx b of the right camera, the value in right.yaml
    with pytest.raises(CalibrationError) as err:
        load_calibration([rp, lp])
    print(err.value)
    assert str(err.value) == (
        f"{lp}: projection_matrix: expected P[0,3] = -fx b with b != 0 in the right camera's "
        f"file, found 0.0, while {rp} has P[0,3] = {p03:g}: the files look swapped: pass the "
        "left camera first"
    )
    # A right file without a baseline, and none in the left either, is not called a swap.
    data = yaml.safe_load(rp.read_text())
    data["projection_matrix"]["data"][3] = 0.0
    rp.write_text(yaml.safe_dump(data))
    with pytest.raises(CalibrationError) as err:
        load_calibration([lp, rp])
    assert "swapped" not in str(err.value) and "P[0,3] = -fx b with b != 0" in str(err.value)


def test_project_yaml_round_trip_and_broken_files(tmp_path: Path):
    c = distorted_calibration()
    p = tmp_path / "calib.yaml"
    save_project(c, p)
    _same(load_calibration([p]), c)
    data = yaml.safe_load(p.read_text())
    bad = dict(data)
    del bad["R"]
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(CalibrationError, match=r"calib.yaml: R: expected a matrix, found missing"):
        load_calibration([p])
    bad = dict(data)
    bad["R"] = (np.asarray(data["R"]) * 1.1).tolist()
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(CalibrationError, match=r"calib.yaml: R: expected an orthonormal rotation"):
        load_calibration([p])
    bad = dict(data)
    bad["T"] = (np.asarray(data["T"]) * 1000).tolist()  # mm values declared as m
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(
        CalibrationError,
        match=r"calib.yaml: T: expected a baseline of 5-2000 mm, found 41.* mm .*millimetres",
    ):
        load_calibration([p])
    bad = dict(data)
    bad["left"] = {"K": [[-5, 0, 1], [0, 5, 1], [0, 0, 1]], "D": []}
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(CalibrationError, match=r"calib.yaml: K1: expected positive focal lengths"):
        load_calibration([p])
    bad = dict(data)
    del bad["image_height_px"]
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(
        CalibrationError, match=r"calib.yaml: image_height_px: expected the image size"
    ):
        load_calibration([p])


def test_rectified_patch_matches_full_frame_remap():
    import cv2

    c = distorted_calibration()
    rng = np.random.default_rng(9)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (1200, 1920)).astype(np.float32), (0, 0), 3)
    img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    mx, my = cv2.initUndistortRectifyMap(c.K1, c.D1, c.R1, c.P1, (1920, 1200), cv2.CV_32FC1)
    full = cv2.remap(img, mx, my, cv2.INTER_LINEAR).astype(float)
    worst = 0.0
    for x0, y0, w, h in ((100, 80, 61, 45), (1500, 900, 120, 90), (900, 500, 33, 70)):
        patch = c.rectified_patch(img, Frame.CAM_LEFT_OPTICAL, x0, y0, w, h).astype(float)
        worst = max(worst, float(np.abs(patch - full[y0 : y0 + h, x0 : x0 + w]).max()))
    print("max grey-level difference patch vs full-frame remap", worst)
    assert worst <= 2.0


def test_default_yaml_perception_section_is_the_dataclass_default():
    from fishaware.config import load
    from perception.runner import PerceptionConfig

    root = Path(__file__).resolve().parents[2]
    assert (
        load(PerceptionConfig, root / "fishaware/config/default.yaml", "perception")
        == PerceptionConfig()
    )


def test_calib_check_states_the_inferred_unit_and_suggests_the_swap(tmp_path: Path, capsys):
    import re

    from fishaware.cli import main

    ip, ep = write_opencv(_zed_like(0.0652), tmp_path, unit_scale=1.0)  # |T| = 0.0652, no unit
    assert main(["calib", "check", str(ip), str(ep)]) == 0
    out = capsys.readouterr().out
    print(out)
    assert "translation unit m inferred: |T| = 0.0652 is a 65.2 mm baseline in m" in out
    assert re.search(r"baseline\s+65\.20 mm", out)
    (tmp_path / "ros").mkdir()
    lp, rp = write_ros(distorted_calibration(), tmp_path / "ros")
    assert main(["calib", "check", str(rp), str(lp)]) == 1
    err = capsys.readouterr().err
    print(err)
    assert err.startswith(f"invalid calibration: {lp}: projection_matrix:")
    assert err.rstrip().endswith("the files look swapped: pass the left camera first")
