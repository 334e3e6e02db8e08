"""A closed-loop run's ``metrics.json`` counts the camera model's frames (issue 19 item 8).

It said ``observation.frames: 0`` beside ``closed_loop.observation_frames: 1854``: only the
open-loop runner fed the recorder's camera counters.
"""

import numpy as np
import pytest

from sim_tests.closed_loop import ClosedLoopConfig, run_closed_loop
from sim_tests.metrics import MetricsRecorder
from sim_tests.report import write_run
from sim_tests.scenario import load_scenario
from sim_tests.world import World


def test_closed_loop_metrics_count_every_camera_frame_the_loop_got(tmp_path):
    cfg = load_scenario("transit")
    res = run_closed_loop(cfg, seed=2, duration_s=8.0)
    obs, loop = res.metrics["observation"], res.metrics["closed_loop"]
    end_s = res.ticks[-1].now_s
    # one camera-model frame per camera frame while the run's metrics were recorded
    frames = sum(1 for t, _, _ in res.truth if t <= end_s + 1e-9)
    print(
        f"observation {obs}; controller took {loop['observation_frames']} frames; "
        f"{frames} camera frames up to the last tick at {end_s:.2f} s, {len(res.truth)} in all"
    )
    assert obs["frames"] == frames
    assert obs["frames"] == pytest.approx(cfg.rig.fps * end_s, abs=2)  # 25 fps, 8 s
    assert loop["observation_frames"] <= obs["frames"]  # the loop takes the frames it got
    assert 0.0 < obs["recall_left"] <= 1.0
    assert obs["true_detections_left_mean"] <= obs["fins_in_view_mean"]
    write_run(res, tmp_path, plots=False)  # type: ignore[arg-type]  # a closed-loop result
    report = (tmp_path / "report.md").read_text()
    assert f"Camera model ({obs['frames']} frames)" in report


def test_detection_counts_match_the_open_loop_runners():
    """``record_detections`` counts true, false and paired detections against the truth."""
    cfg = load_scenario("transit")
    world = World(cfg, 4)
    rec = MetricsRecorder(cfg)
    dets = world.observe()
    rec.record_detections(dets)
    gl, gr = dets.left.gt_fish_id, dets.right.gt_fish_id
    assert gl is not None and gr is not None
    true_left = int(np.count_nonzero(gl >= 0))
    assert (rec.obs_frames, rec.obs_in_view, rec.obs_true_left) == (
        1,
        len(dets.gt_fish_id),
        true_left,
    )
    assert rec.obs_false_left == len(gl) - true_left
    assert rec.obs_stereo_pairs == len(set(gl[gl >= 0].tolist()) & set(gr[gr >= 0].tolist()))


def test_rendered_closed_loop_has_no_camera_model_section(tmp_path):
    """With ``--render`` the camera model never runs: no ``observation`` counts of it at all."""
    cfg = load_scenario("transit")
    res = run_closed_loop(cfg, seed=2, duration_s=2.0, loop=ClosedLoopConfig(perception="render"))
    print({k: res.metrics["closed_loop"][k] for k in ("perception", "observation_frames")})
    assert "observation" not in res.metrics
    assert res.metrics["closed_loop"]["perception"] == "render/segment_depth"
    write_run(res, tmp_path, plots=False)  # type: ignore[arg-type]
    assert "Camera model" not in (tmp_path / "report.md").read_text()
