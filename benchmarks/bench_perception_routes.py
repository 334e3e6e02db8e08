"""Cost, accuracy and rate of the perception routes on the same rendered frames.

Part 1: full-resolution (1920x1200) stereo frames with 30 fins whose depth is a known function of
the row (0.63-3.3 m, ``tests/perception/route_scenes.py``), ground-truth boxes with 3 % jitter.
Every route runs on the same frames: SegmentDepth and BBoxDepth (``perception.depth``), the
feature route (ORB, SIFT, and the paper's box-centre offset) and the monocular route, whose
model is a test graph that is exactly a relative inverse-depth map of these scenes; its scale
fit learns from SegmentDepth on the first half of the frames and runs alone (right image
"lost") on the second half. Costs exclude model inference (the monocular map is computed
before the clock starts).

Part 2: the SAM-class path's sustained rate. The encoder is an ONNX graph sized to cost what
MobileSAM's encoder costs on this CPU (~0.8 s per image, as measured for the issue), the
decoder is the test decoder; frames arrive at 10 Hz and the async segmenter is asked for
masks of 30 boxes each frame. Printed: frames served per second, their per-frame cost,
embeddings computed per second, the fraction of frames with SAM masks and their age.

Run: ``.venv/bin/python benchmarks/bench_perception_routes.py [--frames 4] [--sam-seconds 8]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fishaware.frames import Frame
from fishaware.rig import StereoRigConfig
from perception.calibration import StereoCalibration
from perception.depth import DepthConfig, StereoDepth
from perception.detector import GroundTruthDetector
from perception.features import FeatureConfig, FeatureDepth
from perception.monodepth import (
    MonoDepth,
    MonoDepthConfig,
    OnnxDepthModel,
    stereo_depth_for_detections,
)


class _Precomputed:
    """A depth model whose map was computed before the clock started (inference excluded)."""

    name = "precomputed"

    def __init__(self) -> None:
        self.map: np.ndarray | None = None

    def infer(self, image: np.ndarray) -> np.ndarray:
        assert self.map is not None
        return self.map


def part1(n_frames: int) -> None:
    from sim_tests.render import WaterOptics, render_stereo, to_record
    from tests.perception.onnx_graphs import depth_model
    from tests.perception.route_scenes import row_depth_scene

    cal = StereoCalibration.from_rig(StereoRigConfig())
    tmp = Path(tempfile.mkdtemp())
    model = OnnxDepthModel(depth_model(tmp / "d.onnx", 240, 384, 0.0, 0.0, 1.0))
    pre = _Precomputed()
    stereo = {
        "segment_depth": StereoDepth(cal, DepthConfig()),
        "bbox_depth": StereoDepth(cal, DepthConfig(pipeline="bbox_depth")),
        "feature_orb": FeatureDepth(cal, FeatureConfig(matcher="orb")),
        "feature_sift": FeatureDepth(cal, FeatureConfig(matcher="sift")),
        "feature_box_centre": FeatureDepth(cal, FeatureConfig(disparity="box_centre_offset")),
    }
    mono = MonoDepth(cal, MonoDepthConfig(), pre)
    names = [*stereo, "mono"]
    cost = {k: [] for k in names}
    err = {k: [] for k in names}
    got = {k: 0 for k in names}
    vs_stereo: list[float] = []
    visible = visible_lost = 0
    infer_s = []
    rng = np.random.default_rng(11)
    for f in range(n_frames):
        T, *scene = row_depth_scene(cal, rng, 30)
        r = render_stereo(cal, T, *scene, WaterOptics.clear(), rng, stamp_s=0.2 * f, index=f)
        det = GroundTruthDetector([to_record(r)], 0.03, seed=f)
        assert r.frame.right is not None
        left = det.detect(r.frame.left, r.frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
        right = det.detect(r.frame.right, r.frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
        both = r.visible_in_both(30, 0.5)
        visible += int(both.sum())
        if f >= n_frames // 2:
            visible_lost += int(both.sum())
        truth = {int(i): p for i, p in zip(r.fish_id, r.fin_position_m, strict=True)}
        out = {}
        for k, route in stereo.items():
            t0 = time.perf_counter()
            obs, _ = route.process(r.frame.left, r.frame.right, left, right)
            cost[k].append(time.perf_counter() - t0)
            out[k] = obs
        t0 = time.perf_counter()
        pre.map = model.infer(r.frame.left)
        infer_s.append(time.perf_counter() - t0)
        lost = f >= n_frames // 2
        t0 = time.perf_counter()
        obs, _ = mono.process(
            r.frame.left, left, None if lost else out["segment_depth"], r.frame.stamp_s
        )
        cost["mono"].append(time.perf_counter() - t0)
        out["mono"] = obs
        if lost:
            zs = stereo_depth_for_detections(cal, left, out["segment_depth"])
            for fid, p in zip(obs.gt_fish_id, obs.position_m, strict=True):
                k = int(np.flatnonzero(left.gt_fish_id == fid)[0])
                if np.isfinite(zs[k]):
                    vs_stereo.append(abs(p[2] - zs[k]) / zs[k])
        for k, o in out.items():
            if k == "mono" and not lost:
                continue
            for fid, p in zip(o.gt_fish_id, o.position_m, strict=True):
                j = int(np.flatnonzero(r.fish_id == fid)[0])
                if both[j]:
                    got[k] += 1
                    z = truth[int(fid)][2]
                    err[k].append(abs(p[2] - z) / z)
    print(f"\n{n_frames} frames 1920x1200, 30 fins each, depth 0.63-3.3 m, clear water")
    head = f"{'route':<20}{'ms/frame':>10}{'Hz':>8}{'fins/visible':>14}"
    print(head + f"{'med |dz|/z':>12}{'p90':>8}")
    for k in names:
        c = 1e3 * float(np.median(cost[k]))
        e = np.asarray(err[k])
        frac = got[k] / (visible if k != "mono" else visible_lost)  # mono: scored alone
        print(
            f"{k:<20}{c:>10.1f}{1e3 / c:>8.1f}{frac:>14.2f}"
            f"{np.median(e):>12.4f}{np.percentile(e, 90):>8.4f}"
        )
    vs = np.asarray(vs_stereo)
    print(
        f"mono vs SegmentDepth (right image lost, fit kept): median {np.median(vs):.4f}, "
        f"p90 {np.percentile(vs, 90):.4f}; fit {mono.scale_fit.fit}"
    )
    ratio = np.median(cost["feature_orb"]) / np.median(cost["segment_depth"])
    print(
        f"ratio feature_orb / segment_depth cost: {ratio:.1f}x; "
        f"monocular test-graph inference (excluded) {1e3 * np.median(infer_s):.1f} ms"
    )


def _busy_encoder(path: Path, size: int, blocks: int) -> Path:
    """A SAM-shaped encoder with ``blocks`` chained 1024x1024 MatMuls (adjustable cost)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    w = (rng.normal(0, 1.0 / 32, (1024, 1024))).astype(np.float32)
    nodes = [
        helper.make_node("Constant", [], ["w"], value=numpy_helper.from_array(w, "w")),
        helper.make_node("Reshape", ["images", "shape"], ["x0"]),
    ]
    nodes.insert(
        0,
        helper.make_node(
            "Constant",
            [],
            ["shape"],
            value=numpy_helper.from_array(np.array([-1, 1024], np.int64), "shape"),
        ),
    )
    for b in range(blocks):
        nodes.append(helper.make_node("MatMul", [f"x{b}", "w"], [f"m{b}"]))
        nodes.append(helper.make_node("Tanh", [f"m{b}"], [f"x{b + 1}"]))
    k = size // 64
    nodes += [
        helper.make_node("ReduceMean", [f"x{blocks}"], ["mean"], keepdims=1),
        helper.make_node("AveragePool", ["images"], ["p"], kernel_shape=[k, k], strides=[k, k]),
        helper.make_node("ReduceMean", ["p"], ["pm"], axes=[1], keepdims=1),
        helper.make_node("Add", ["pm", "mean"], ["pm2"]),
        helper.make_node(
            "Constant",
            [],
            ["rep"],
            value=numpy_helper.from_array(np.array([1, 256, 1, 1], np.int64), "rep"),
        ),
        helper.make_node("Tile", ["pm2", "rep"], ["image_embeddings"]),
    ]
    g = helper.make_graph(
        nodes,
        "busy_encoder",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, size, size])],
        [helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT, [1, 256, 64, 64])],
    )
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    onnx.save(m, str(path))
    return path


def part2(seconds: float, max_decoded: int, target_encoder_s: float = 0.8) -> None:
    from perception.sam import SamConfig, SamDecoder, SamEncoder, SamSegmenter
    from sim_tests.render import WaterOptics, render_stereo, to_record
    from tests.perception.onnx_graphs import sam_decoder
    from tests.perception.route_scenes import row_depth_scene

    cal = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.5)
    H, W, S = cal.image_height_px, cal.image_width_px, 1024
    tmp = Path(tempfile.mkdtemp())
    rng = np.random.default_rng(3)
    T, *scene = row_depth_scene(cal, rng, 30)
    r = render_stereo(cal, T, *scene, WaterOptics.clear(), rng)
    det = GroundTruthDetector([to_record(r, 8, 0.3)], 0.03, seed=0)
    dets = det.detect(r.frame.left, 0.0, Frame.CAM_LEFT_OPTICAL)
    # Size the busy encoder to the target cost (1024*1024*3/1024 = 3072 rows per MatMul).
    probe = SamEncoder(_busy_encoder(tmp / "probe.onnx", S, 4), threads=2)
    t0 = time.perf_counter()
    probe.encode(r.frame.left, 0.0)
    per_block = (time.perf_counter() - t0) / 4
    blocks = max(1, round(target_encoder_s / per_block))
    enc = SamEncoder(_busy_encoder(tmp / "enc.onnx", S, blocks), threads=2)
    t0 = time.perf_counter()
    enc.encode(r.frame.left, 0.0)
    enc_s = time.perf_counter() - t0
    dec = SamDecoder(sam_decoder(tmp / "dec.onnx", S, H, W), S)
    seg = SamSegmenter(
        enc.encode, dec.masks, SamConfig(max_embedding_age_s=3.0, max_decoded_boxes=max_decoded)
    )
    t_start = time.perf_counter()
    n = 0
    costs, ages, sam = [], [], 0
    n_dec: list[int] = []
    try:
        while time.perf_counter() - t_start < seconds:
            now = time.perf_counter() - t_start
            t0 = time.perf_counter()
            res = seg.segment(r.frame.left, dets, now)
            costs.append(time.perf_counter() - t0)
            if res.source == "sam":
                sam += 1
                ages.append(res.embedding_age_s)
            n_dec.append(int(res.decoded.sum()))
            n += 1
            wait = (n / 10.0) - (time.perf_counter() - t_start)  # frames at 10 Hz
            if wait > 0:
                time.sleep(wait)
        elapsed = time.perf_counter() - t_start
    finally:
        seg.close()
    print(
        f"\nSAM-class path, {W}x{H}, {len(dets)} boxes per frame, frames offered at 10 Hz for "
        f"{elapsed:.1f} s, at most {max_decoded} boxes decoded per frame; encoder "
        f"{enc_s:.2f} s per image alone (stand-in for MobileSAM)"
    )
    print(
        f"served {n / elapsed:.1f} frames/s, per-frame segment() median "
        f"{1e3 * np.median(costs):.1f} ms (p90 {1e3 * np.percentile(costs, 90):.1f}); "
        f"embeddings {seg.encodes / elapsed:.2f}/s; frames with SAM masks {sam / n:.2f}, "
        f"embedding age median {np.median(ages) if ages else float('nan'):.2f} s, "
        f"boxes decoded per SAM frame {np.mean([d for d in n_dec if d]) if sam else 0:.1f}"
    )
    emb = enc.encode(r.frame.left, 0.0)
    t0 = time.perf_counter()
    dec.masks(emb, dets)
    per_box = (time.perf_counter() - t0) / len(dets)
    print(f"test decoder alone: {1e3 * per_box:.1f} ms per box at {W}x{H} (masks at full size)")


def main() -> int:
    """Run both parts and print their tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--sam-seconds", type=float, default=8.0)
    ap.add_argument("--sam-boxes", type=int, default=2, help="boxes decoded per frame at most")
    a = ap.parse_args()
    part1(a.frames)
    part2(a.sam_seconds, a.sam_boxes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
