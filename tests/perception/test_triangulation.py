import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from perception_fixtures import distorted_calibration

from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from perception.calibration import StereoCalibration
from perception.triangulation import triangulate_rectified


def _rect_obs(c: StereoCalibration, p: np.ndarray):
    rl = c.rectify_points(c.project(p, Frame.CAM_LEFT_OPTICAL), Frame.CAM_LEFT_OPTICAL)
    rr = c.rectify_points(c.project(p, Frame.CAM_RIGHT_OPTICAL), Frame.CAM_RIGHT_OPTICAL)
    return rl, rr


def test_agrees_with_opencv_triangulate_points_and_reproject_image_to_3d():
    c = distorted_calibration()
    rng = np.random.default_rng(2)
    z = rng.uniform(0.5, 4, 40)
    p = np.column_stack([rng.uniform(-0.5, 0.5, 40) * z, rng.uniform(-0.3, 0.3, 40) * z, z])
    rl, rr = _rect_obs(c, p)
    ours, _ = triangulate_rectified(c, rl[:, 0], rl[:, 1], rl[:, 0] - rr[:, 0])
    # cv2.triangulatePoints with the rectified projections gives rectified-frame points.
    X = cv2.triangulatePoints(c.P1, c.P2, rl.T, rr.T)
    X = (X[:3] / X[3]).T @ c.R1  # rectified -> left optical (R1^T x)
    # reprojectImageTo3D on a disparity image holding each point's disparity at its pixel.
    disp = np.zeros((c.image_height_px, c.image_width_px), np.float32)
    q = np.zeros_like(rl)
    for i, ((u, v), d) in enumerate(zip(rl, rl[:, 0] - rr[:, 0], strict=True)):
        q[i] = np.round([u, v])
        disp[int(q[i, 1]), int(q[i, 0])] = d
    img3d = cv2.reprojectImageTo3D(disp, c.Q)
    Y = np.array([img3d[int(v), int(u)] for u, v in q], dtype=np.float64) @ c.R1
    ours_q, _ = triangulate_rectified(c, q[:, 0], q[:, 1], rl[:, 0] - rr[:, 0])
    e1 = np.abs(ours - X).max()
    e2 = np.abs(ours_q - Y).max()
    e3 = np.abs(ours - p).max()
    print(
        f"max |ours - triangulatePoints| {e1:.2e} m, "
        f"|ours - reprojectImageTo3D| {e2:.2e} m, |ours - truth| {e3:.2e} m"
    )
    assert e1 < 1e-6
    assert e2 < 1e-4  # float32 disparity image
    assert e3 < 2e-3  # undistortion is iterative in OpenCV


_CAL = StereoCalibration.from_rig(StereoRigConfig())


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-1.5, 1.5), y=st.floats(-1.0, 1.0), z=st.floats(0.3, 10.0))
def test_project_then_triangulate_returns_the_point(x, y, z):
    p = np.array([[x * z / 2, y * z / 2, z]])
    rl, rr = _rect_obs(_CAL, p)
    q, cov = triangulate_rectified(_CAL, rl[:, 0], rl[:, 1], rl[:, 0] - rr[:, 0])
    np.testing.assert_allclose(q, p, rtol=1e-9, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(cov[0]) > 0)
    np.testing.assert_allclose(cov[0], cov[0].T)


def test_covariance_matches_monte_carlo_within_10_percent():
    c = distorted_calibration()
    rng = np.random.default_rng(3)
    p = np.array([[0.4, -0.2, 1.0], [-0.6, 0.3, 2.5], [0.1, 0.1, 4.0]])
    rl, rr = _rect_obs(c, p)
    s_uv, s_d = 0.5, 0.3
    n = 40000
    worst = 0.0
    for i in range(len(p)):
        _, cov = triangulate_rectified(
            c, rl[i : i + 1, 0], rl[i : i + 1, 1], rl[i : i + 1, 0] - rr[i : i + 1, 0], s_uv, s_d
        )
        u = rl[i, 0] + rng.normal(0, s_uv, n)
        v = rl[i, 1] + rng.normal(0, s_uv, n)
        d = rl[i, 0] - rr[i, 0] + rng.normal(0, s_d, n)
        pts, _ = triangulate_rectified(c, u, v, d)
        mc = np.cov(pts.T)
        sd_model = np.sqrt(np.diag(cov[0]))
        sd_mc = np.sqrt(np.diag(mc))
        rel = np.abs(sd_model / sd_mc - 1)
        z = p[i, 2]
        print(
            f"Z={z} m: sigma model {sd_model.round(5)} MC {sd_mc.round(5)}; "
            f"Z^2 sd/(f b) = {z**2 * s_d / (c.focal_px * c.baseline_m):.5f}"
        )
        worst = max(worst, float(rel.max()))
    print("worst relative sigma difference", worst)
    assert worst < 0.10
