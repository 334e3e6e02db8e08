import numpy as np
import pytest

from fishaware.config import ConfigError, from_mapping
from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth
from perception.detector import GroundTruthDetector
from perception.monodepth import (
    MonoDepth,
    MonoDepthConfig,
    OnlineScaleFit,
    OnnxDepthModel,
    fit_scale_shift,
    stereo_depth_for_detections,
)
from perception.onnx_io import ModelError
from tests.perception.onnx_graphs import depth_model, sam_encoder
from tests.perception.route_scenes import row_depth_scene

CAL = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.5)  # 960 x 600
# The test model's output is y_n = (y + 0.5) / h and the scenes put fins at 1/Z = a - b y_n
# (tests/perception/route_scenes.py): a relative inverse-depth map of unknown scale and shift.


def test_scale_shift_fit_known_answer_with_outliers():
    rng = np.random.default_rng(2)
    z = rng.uniform(0.6, 3.5, 60)
    s, t = 0.8, 0.15
    raw = (1.0 / z - t) / s  # inverse-depth model: 1/Z = s r + t
    zs = z * (1 + rng.normal(0, 0.01, 60))
    zs[:6] *= 1.6  # six wrong stereo pairs
    fit = fit_scale_shift(raw, zs, "inverse", huber_rel=0.03)
    print(fit)
    assert fit.ok and fit.n_pairs == 60
    assert fit.scale == pytest.approx(s, rel=0.03)
    assert fit.shift == pytest.approx(t, abs=0.01)
    pred = fit.depth_m(raw)
    assert np.median(np.abs(pred - z) / z) < 0.01
    assert 0.1 < fit.rms_rel_residual < 0.3  # the outliers show in the reported residual
    assert fit.median_rel_residual < 0.02
    # Metric output with a wrong scale (in-air model under water): Z = s r + t.
    zr = 0.7 * z - 0.1
    fd = fit_scale_shift(zr, z, "depth")
    assert fd.scale == pytest.approx(1 / 0.7, rel=1e-6) and fd.rms_rel_residual < 1e-9
    assert not fit_scale_shift(np.ones(5), z[:5], "inverse").ok  # no spread: no fit


def test_online_fit_forgets_pairs_older_than_the_window():
    cfg = MonoDepthConfig(fit_window_s=2.0, fit_min_pairs=4)
    of = OnlineScaleFit(cfg)
    z = np.array([0.8, 1.2, 1.9, 2.7, 3.1])
    for k in range(4):  # an old scale, t = 0..1.5 s
        of.update((1 / z - 0.1) / 0.5, z, 0.5 * k)
    assert of.fit.scale == pytest.approx(0.5, rel=1e-6)
    for k in range(6):  # the water changed: a new scale from t = 3 s
        fit = of.update((1 / z - 0.2) / 0.9, z, 3.0 + 0.5 * k)
    print(fit, len(of))
    assert fit.scale == pytest.approx(0.9, rel=1e-6) and fit.shift == pytest.approx(0.2)
    assert len(of) == 5 * 5  # only the last 2 s (five frames) are kept


def test_monocular_route_with_scale_fit_tracks_stereo_depth_within_10_percent(tmp_path):
    from sim_tests.render import WaterOptics, render_stereo, to_record

    model = OnnxDepthModel(depth_model(tmp_path / "d.onnx", 120, 192, 0.0, 0.0, 1.0))
    mono = MonoDepth(CAL, MonoDepthConfig(fit_min_pairs=6), model)
    stereo = StereoDepth(CAL, DepthConfig())
    rng = np.random.default_rng(7)
    rel_stereo, rel_gt, n_fins, n_left = [], [], 0, 0
    for f in range(5):
        T, *scene = row_depth_scene(CAL, rng, 16)
        r = render_stereo(CAL, T, *scene, WaterOptics.clear(), rng, stamp_s=0.2 * f, index=f)
        det = GroundTruthDetector([to_record(r, 8, 0.3)], 0.03, seed=f)
        assert r.frame.right is not None
        left = det.detect(r.frame.left, r.frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
        right = det.detect(r.frame.right, r.frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
        s_obs, _ = stereo.process(r.frame.left, r.frame.right, left, right)
        # Frames 0-1 feed the fit; from frame 2 on the right image is "lost" for the monocular
        # route, which keeps the fit it has, and is compared with the stereo depth it missed.
        lost = f >= 2
        obs, st = mono.process(r.frame.left, left, None if lost else s_obs, r.frame.stamp_s)
        if f == 1:
            print("fit", st.fit)
            assert st.fit.ok and st.fit.rms_rel_residual < 0.08
        if not lost:
            continue
        n_left += len(left)
        n_fins += len(obs)
        zs = stereo_depth_for_detections(CAL, left, s_obs)
        gt = {int(i): p for i, p in zip(r.fish_id, r.fin_position_m, strict=True)}
        for fid, p in zip(obs.gt_fish_id, obs.position_m, strict=True):
            k = int(np.flatnonzero(left.gt_fish_id == fid)[0])
            if np.isfinite(zs[k]):
                rel_stereo.append(abs(p[2] - zs[k]) / zs[k])
            rel_gt.append(abs(p[2] - gt[int(fid)][2]) / gt[int(fid)][2])
        # The covariance carries the fit residual: sigma_Z / Z >= the residual floor.
        assert np.all(np.sqrt(obs.cov_m2[:, 2, 2]) / obs.position_m[:, 2] >= 0.03 - 1e-9)
    rs, rg = np.array(rel_stereo), np.array(rel_gt)
    print(
        f"monocular fins {n_fins}/{n_left} left detections; vs stereo: median {np.median(rs):.4f}"
        f" p90 {np.percentile(rs, 90):.4f} (n {len(rs)}); vs truth: median {np.median(rg):.4f}"
    )
    assert n_fins >= 0.9 * n_left
    assert len(rs) >= 20
    assert np.percentile(rs, 90) < 0.10
    assert np.median(rg) < 0.05


def test_monodepth_errors_name_file_and_field(tmp_path):
    enc = sam_encoder(tmp_path / "enc.onnx", 64)
    with pytest.raises(ModelError, match=r"enc\.onnx: expected an output \[1, H, W\]"):
        OnnxDepthModel(enc)
    with pytest.raises(ValueError, match="model_path"):
        MonoDepth(CAL, MonoDepthConfig())
    with pytest.raises(ConfigError, match="fit_window_s"):
        from_mapping(MonoDepthConfig, {"fit_window_s": -1.0}, "routes.yaml", "mono")
    with pytest.raises(ConfigError, match="output"):
        from_mapping(MonoDepthConfig, {"output": "disparity"}, "routes.yaml", "mono")
