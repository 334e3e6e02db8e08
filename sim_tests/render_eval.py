"""Scores the image pipeline on rendered stereo frames against their ground truth.

Used by ``sim_tests/test_perception_rendered.py`` and ``benchmarks/bench_perception.py``: render
seeded dense schools at 0.5-4 m, detect fins with the ground-truth detector (box jitter as a
real detector's), run SegmentDepth and BBoxDepth, and count matches, wrong matches and depth
errors by range band.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fishaware.frames import Frame
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth
from perception.detector import GroundTruthDetector
from sim_tests.render import (
    WaterOptics,
    camera_pose_looking_north,
    random_scene,
    render_stereo,
    to_record,
)

RANGE_BANDS_M = ((0.5, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0))


@dataclass
class StereoScore:
    """Counts and errors accumulated over frames for one pipeline."""

    visible_both: int = 0
    matched_of_visible: int = 0
    matches: int = 0
    wrong: int = 0
    range_gt_m: list[float] = field(default_factory=list)
    range_err_m: list[float] = field(default_factory=list)

    @property
    def match_ratio(self) -> float:
        """Matched / fins visible in both images."""
        return self.matched_of_visible / max(self.visible_both, 1)

    @property
    def wrong_rate(self) -> float:
        """Wrong matches / all matches."""
        return self.wrong / max(self.matches, 1)

    def median_rel_error(self, lo_m: float, hi_m: float) -> tuple[float, int]:
        """Median |range error| / range over fins whose true range is in [lo, hi)."""
        r = np.asarray(self.range_gt_m)
        e = np.asarray(self.range_err_m)
        sel = (r >= lo_m) & (r < hi_m)
        if not sel.any():
            return float("nan"), 0
        return float(np.median(np.abs(e[sel]) / r[sel])), int(sel.sum())


def score_frames(
    calib: StereoCalibration,
    seeds: range | list[int],
    water: WaterOptics,
    n_fish: int = 30,
    frames_per_seed: int = 1,
    box_jitter_frac: float = 0.03,
    min_px: int = 30,
    min_fraction: float = 0.5,
    pipelines: tuple[str, ...] = ("segment_depth", "bbox_depth"),
) -> dict[str, StereoScore]:
    """Render, detect, match and triangulate; return a score per pipeline."""
    T = camera_pose_looking_north()
    scale = calib.image_width_px / 1920.0
    min_px_scaled = max(8, round(min_px * scale**2))
    depth = {p: StereoDepth(calib, DepthConfig(pipeline=p)) for p in pipelines}  # type: ignore[arg-type]
    scores = {p: StereoScore() for p in pipelines}
    for seed in seeds:
        rng = np.random.default_rng(seed)
        for f in range(frames_per_seed):
            scene = random_scene(calib, T, rng, n_fish)
            r = render_stereo(calib, T, *scene, water, rng, stamp_s=0.04 * f, index=f)
            rec = to_record(r, min_px_scaled, 0.3)
            det = GroundTruthDetector([rec], box_jitter_frac, seed=seed)
            left = det.detect(r.frame.left, r.frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
            right = det.detect(r.frame.right, r.frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
            both = r.visible_in_both(min_px_scaled, min_fraction)
            ranges = np.linalg.norm(r.fin_position_m, axis=1)
            assert r.frame.right is not None
            for name, sd in depth.items():
                obs, m = sd.process(r.frame.left, r.frame.right, left, right)
                s = scores[name]
                s.visible_both += int(both.sum())
                lid = left.gt_fish_id[m.left_index] if left.gt_fish_id is not None else None
                rid = right.gt_fish_id[m.right_index] if right.gt_fish_id is not None else None
                if lid is None or rid is None:
                    raise ValueError("score_frames needs ground-truth ids on the detections")
                good = lid == rid
                s.matches += len(m)
                s.wrong += int((~good).sum())
                s.matched_of_visible += int(np.isin(lid[good], r.fish_id[both]).sum())
                assert obs.gt_fish_id is not None
                for fid, p in zip(obs.gt_fish_id, obs.position_m, strict=True):
                    k = int(np.flatnonzero(r.fish_id == fid)[0])
                    if not both[k]:
                        continue
                    s.range_gt_m.append(float(ranges[k]))
                    s.range_err_m.append(float(np.linalg.norm(p) - ranges[k]))
    return scores


def main() -> int:
    """Print the table: ``python -m sim_tests.render_eval [--scale 1.0] [--seeds 8]``."""
    import argparse

    from fishaware.rig import StereoRigConfig

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scale", type=float, default=1.0, help="resolution x 1920x1200")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--fish", type=int, default=30)
    a = ap.parse_args()
    calib = StereoCalibration.from_rig(StereoRigConfig())
    if a.scale != 1.0:
        calib = calib.scaled(a.scale)
    print(f"{calib.image_width_px}x{calib.image_height_px}, {a.seeds} seeds x {a.fish} fish")
    head = "water   pipeline        visible  matched  wrong   " + "  ".join(
        f"{lo:.1f}-{hi:.1f} m" for lo, hi in RANGE_BANDS_M
    )
    print(head)
    for name, water in (("clear", WaterOptics.clear()), ("turbid", WaterOptics.turbid())):
        for pipe, s in score_frames(calib, range(100, 100 + a.seeds), water, a.fish).items():
            bands = "  ".join(
                f"{100 * e:6.2f}%" if n else "      - "
                for e, n in (s.median_rel_error(lo, hi) for lo, hi in RANGE_BANDS_M)
            )
            print(
                f"{name:7s} {pipe:15s} {s.visible_both:7d} {100 * s.match_ratio:6.1f}% "
                f"{100 * s.wrong_rate:5.2f}%  {bands}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
