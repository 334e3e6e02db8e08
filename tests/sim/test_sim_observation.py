"""The stereo observation model: pinhole geometry, misses with range/turbidity, occlusion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fishaware.frames import Frame
from fishaware.pose import Pose
from fishaware.rig import StereoRigConfig
from sim_tests.fish_geometry import FIN_HEIGHT_BL, FIN_LENGTH_BL, FIN_OFFSET_BL
from sim_tests.observation import FIN_BEAT_BL, ObservationConfig, StereoObservationModel

RIG = StereoRigConfig()
IDEAL = ObservationConfig(
    p_detect_max=1.0,
    visibility_m=1e3,
    jitter_px=0.0,
    false_positives_per_image=0.0,
    confidence_sd=0.0,
)
POSE0 = Pose.identity(Frame.WORLD_NED, Frame.BODY_FRD)  # at the origin, heading north


def _model(cfg: ObservationConfig = IDEAL, seed: int = 0) -> StereoObservationModel:
    return StereoObservationModel(RIG, cfg, np.random.default_rng(seed))


def test_fin_box_matches_a_direct_pinhole_computation():
    # A fish 3 m ahead, 0.4 m right, 0.2 m up, swimming east (fin seen side-on).
    L = 0.44
    centre = np.array([[3.0, 0.4, -0.2]])
    direction = np.array([[0.0, 1.0, 0.0]])
    obs = _model().observe(0.0, POSE0, centre, direction, np.array([L]), np.array([7]))
    assert obs.left.gt_fish_id.tolist() == [7] and obs.right.gt_fish_id.tolist() == [7]
    f, cx, cy = RIG.focal_px, (RIG.image_width_px - 1) / 2, (RIG.image_height_px - 1) / 2
    fin = centre[0] - FIN_OFFSET_BL * L * direction[0]
    cam_origin = np.asarray(RIG.mount_position_m)  # body = world here
    for det, dx in ((obs.left, 0.0), (obs.right, RIG.baseline_m)):
        us, vs = [], []
        for sl in (-1, 1):
            for sw in (-1, 1):
                for sh in (-1, 1):
                    # Body FRD corner -> optical (x right = east, y down, z forward = north).
                    p = (
                        fin
                        + np.array(
                            [
                                sw * FIN_BEAT_BL * L / 2,
                                sl * FIN_LENGTH_BL * L / 2,
                                sh * FIN_HEIGHT_BL * L / 2,
                            ]
                        )
                        - cam_origin
                    )
                    X, Y, Z = p[1] - dx, p[2], p[0]
                    us.append(f * X / Z + cx)
                    vs.append(f * Y / Z + cy)
        expected = np.array([min(us), min(vs), max(us), max(vs)])
        print(
            f"\n{det.camera.value}: model {np.round(det.xyxy_px[0], 3)} direct "
            f"{np.round(expected, 3)}"
        )
        np.testing.assert_allclose(det.xyxy_px[0], expected, atol=1e-6)
    # Disparity of the box centres is f b / Z (the fin's depth).
    disp = obs.left.centre_px[0, 0] - obs.right.centre_px[0, 0]
    z = fin[0] - cam_origin[0]
    assert disp == pytest.approx(f * RIG.baseline_m / z, rel=1e-3)
    np.testing.assert_allclose(obs.gt_fin_cam_m[0], [fin[1], fin[2] - cam_origin[2], z], atol=1e-9)


def _ranges_rate(cfg: ObservationConfig, range_m: float, n: int = 400) -> float:
    """Fraction of n well-separated fins at one range detected in the left image."""
    rng = np.random.default_rng(1)
    # Fins on a spherical cap ahead of the camera, spread so none occludes another.
    az = rng.uniform(-0.45, 0.45, n)
    el = rng.uniform(-0.3, 0.3, n)
    cam = np.asarray(RIG.mount_position_m)
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    fins = cam + range_m * dirs
    swim = np.tile([0.0, 1.0, 0.0], (n, 1))
    centre = fins + FIN_OFFSET_BL * 0.44 * swim
    model = _model(dataclasses.replace(cfg, occlusion_fraction=1.01), seed=3)
    hits = 0
    for _ in range(5):
        obs = model.observe(0.0, POSE0, centre, swim, np.full(n, 0.44), np.arange(n))
        hits += int(np.count_nonzero(obs.left.gt_fish_id >= 0))
    return hits / (5 * n)


def test_miss_rate_rises_with_range_and_turbidity_as_configured():
    print("\nvisibility  range  detected  configured")
    for vis in (8.0, 3.0):
        cfg = ObservationConfig(visibility_m=vis, false_positives_per_image=0.0)
        rates = []
        for r in (1.0, 3.0, 6.0):
            got = _ranges_rate(cfg, r)
            want = float(_model(cfg).detection_probability(np.array([r]))[0])
            print(f"{vis:6.1f} m  {r:4.1f} m    {got:.3f}     {want:.3f}")
            assert got == pytest.approx(want, abs=4 * np.sqrt(want * (1 - want) / 2000) + 0.01)
            rates.append(got)
        assert rates[0] > rates[1] > rates[2]
    clear = _ranges_rate(ObservationConfig(visibility_m=8.0), 3.0)
    turbid = _ranges_rate(ObservationConfig(visibility_m=3.0), 3.0)
    assert turbid < clear - 0.2


def test_occluded_fins_are_not_reported():
    L = np.array([0.44, 0.44])
    swim = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    cam = np.asarray(RIG.mount_position_m)
    far_fin = cam + np.array([3.0, 0.0, 0.0])
    far_centre = far_fin + FIN_OFFSET_BL * 0.44 * swim[0]
    # A nearer fish whose body lies across the line of sight to the far fin.
    near_centre = cam + np.array([1.5, 0.0, 0.0])
    centres = np.stack([far_centre, near_centre])
    hidden = _model().observe(0.0, POSE0, centres, swim, L, np.array([0, 1]))
    print(
        f"\nwith occlusion: left ids {hidden.left.gt_fish_id.tolist()}, "
        f"in view {hidden.gt_fish_id.tolist()}"
    )
    assert 0 not in hidden.left.gt_fish_id and 0 not in hidden.right.gt_fish_id
    assert 0 in hidden.gt_fish_id  # still in view, just hidden
    # The same scene with the near fish moved 1 m aside: the far fin is seen again.
    moved = np.stack([far_centre, near_centre + np.array([0.0, 1.0, 0.0])])
    seen = _model().observe(0.0, POSE0, moved, swim, L, np.array([0, 1]))
    print(f"near fish moved aside: left ids {sorted(seen.left.gt_fish_id.tolist())}")
    assert sorted(seen.left.gt_fish_id.tolist()) == [0, 1]


def test_false_positives_and_jitter_follow_the_config():
    cfg = ObservationConfig(
        false_positives_per_image=2.0, jitter_px=2.0, visibility_m=1e3, p_detect_max=1.0
    )
    model = _model(cfg, seed=5)
    centre = np.array([[2.0, 0.0, 0.0]])
    swim = np.array([[0.0, 1.0, 0.0]])
    clean = _model().observe(0.0, POSE0, centre, swim, np.array([0.44]), np.array([0]))
    n_fp, err = 0, []
    for _ in range(500):
        obs = model.observe(0.0, POSE0, centre, swim, np.array([0.44]), np.array([0]))
        gt = obs.left.gt_fish_id
        n_fp += int(np.count_nonzero(gt == -1))
        err.append(obs.left.xyxy_px[gt == 0][0] - clean.left.xyxy_px[0])
    e = np.asarray(err)
    print(
        f"\nfalse positives per image {n_fp / 500:.3f} (configured 2.0), "
        f"edge jitter sd {e.std():.3f} px (configured 2.0)"
    )
    assert n_fp / 500 == pytest.approx(2.0, abs=0.2)
    assert e.std() == pytest.approx(2.0, rel=0.1)
