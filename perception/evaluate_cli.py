"""``fishaware evaluate``: several pipelines on the same recordings, and the paper's tables.

Every pipeline sees the same detections and 2D track ids (one detector and one ByteTrack per
case, as in the paper), so their differences are the depth routes' alone. Every case's
recording, calibration and detector are checked before the first frame is processed, and the
files go to a new folder ``<--out>/<date>-<time>_evaluate[_k]`` (``fishaware.rundir``), made
only once every case has run, so nothing of an earlier run is ever overwritten or mixed in:

- ``table2_cases.csv``: per case and pipeline, mean +- sd of the per-frame closest-fish distance
  (and the reference, when ``--reference`` gives one); ``table2_mae.csv``: per pipeline, MAE over
  the cases and its 95 % CI (t distribution); ``figure8_closest_boxplot.png``;
- ``figure9_tracked.csv`` / ``.png``: fins tracked per case and pipeline, and the percentage of
  the monocular pipeline's count (of the left detections when no monocular model is given:
  the count a monocular route would reach);
- ``table1_ranking.csv`` and ``table1_agreement.csv``: per-fish distances and ranks in one frame,
  pairwise Kendall tau / identical ranks and each pipeline's consensus;
- ``figure6_trajectory.csv`` / ``.png``: one fish's trajectory (X-Y and Z vs t), raw and
  Savitzky-Golay smoothed, per pipeline;
- on rendered recordings (``ground_truth.jsonl``): ``ground_truth_errors.csv``, each
  pipeline's range errors by band, its closest-distance error and its match rate of the fins
  visible in both images;
- ``summary.json`` (everything above, plus ms per frame of each pipeline) and ``report.md``.

A case is ``NAME=PATH``: PATH an image folder (``left/``, ``right/``, optional ``stamps.csv``,
``calib.yaml``, ``ground_truth.jsonl``, as ``sim_tests.render_recording`` writes) or a
side-by-side video. Without ``--detector`` the ground-truth boxes of a rendered recording are
used (and the output says so).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from fishaware import rundir
from fishaware.config import ConfigError, load
from fishaware.frames import Frame
from fishaware.types import Detections, FishObservations, StereoFrame
from perception.calibration import CalibrationError, StereoCalibration
from perception.cli_calib import add_calibration_arguments
from perception.detector import GROUND_TRUTH_FILE, Detector, GroundTruthDetector
from perception.evaluate_report import (
    CaseRun,
    PipelineRun,
    ReportOptions,
    report_markdown,
    summarize,
    write_outputs,
)
from perception.offline import Recording, SourceError, open_image_folder, open_side_by_side
from perception.onnx_detector import ModelError
from perception.routes import RoutesConfig, make_segmenter, make_stereo_route

PIPELINES = ("segment_depth", "bbox_depth", "feature", "mono")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``fishaware evaluate``."""
    parser.add_argument(
        "--case",
        action="append",
        required=True,
        metavar="NAME=PATH",
        help="a case: image folder or side-by-side video (repeat for several cases)",
    )
    parser.add_argument(
        "--pipelines",
        default="segment_depth,bbox_depth,feature",
        help=f"comma-separated, from {', '.join(PIPELINES)} (mono needs --mono-model)",
    )
    parser.add_argument("--calib", nargs="+", help="calibration file(s); default PATH/calib.yaml")
    add_calibration_arguments(parser)
    parser.add_argument("--detector", type=Path, help="Ultralytics ONNX model (else ground truth)")
    parser.add_argument("--gt-box-jitter", type=float, default=0.03, help="ground-truth box noise")
    parser.add_argument(
        "--config", type=Path, help="YAML with a perception_routes section (feature, mono, sam)"
    )
    parser.add_argument("--matcher", choices=("orb", "sift", "onnx"), help="feature route matcher")
    parser.add_argument("--matcher-model", type=Path, help="learned matcher ONNX (--matcher onnx)")
    parser.add_argument("--mono-model", type=Path, help="monocular depth ONNX model")
    parser.add_argument("--mono-output", choices=("inverse", "depth"), help="its output kind")
    parser.add_argument("--sam-encoder", type=Path, help="SAM-class encoder ONNX (masks for all)")
    parser.add_argument("--sam-decoder", type=Path, help="SAM-class box-prompted decoder ONNX")
    parser.add_argument(
        "--mono-fit-from",
        choices=("segment_depth", "bbox_depth", "feature"),
        default="segment_depth",
        help="stereo pipeline whose depths the monocular scale fit uses",
    )
    parser.add_argument("--reference", type=Path, help="CSV: case,reference_m (e.g. sonar)")
    parser.add_argument("--ranking-case", help="case of Table 1 (default: the first)")
    parser.add_argument("--ranking-frame", type=int, help="frame of Table 1 (default: most fish)")
    parser.add_argument("--trajectory-case", help="case of Figure 6 (default: the first)")
    parser.add_argument("--trajectory-id", type=int, help="track id of Figure 6 (default: longest)")
    parser.add_argument("--savgol-window", type=int, default=11, help="smoothing window, frames")
    parser.add_argument("--savgol-order", type=int, default=2, help="smoothing polynomial order")
    parser.add_argument("--fps", type=float, default=25.0, help="frame rate when unknown, Hz")
    parser.add_argument("--max-frames", type=int, default=None, help="frames per case at most")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        help="parent of the new run folder <date>-<time>_evaluate (default runs)",
    )


def _parse_cases(items: list[str]) -> list[tuple[str, Path]]:
    out = []
    for item in items:
        if "=" not in item:
            raise ValueError(f"--case: expected NAME=PATH, found {item!r}")
        name, path = item.split("=", 1)
        p = Path(path)
        if not p.exists():
            raise ValueError(f"--case {name}: expected a folder or video at {p}, found nothing")
        out.append((name, p))
    return out


def _open_recording(path: Path) -> Recording:
    return open_image_folder(path) if path.is_dir() else open_side_by_side(path)


def _calibration(path: Path, args: argparse.Namespace) -> StereoCalibration:
    from perception.calib_io import load_calibration

    files = args.calib
    if not files:
        cand = (path if path.is_dir() else path.parent) / "calib.yaml"
        if not cand.is_file():
            raise CalibrationError(str(cand), "calibration", "a calib.yaml or --calib", "none")
        files = [str(cand)]
    return load_calibration(files, args.translation_unit, args.image_size)


def routes_config(args: argparse.Namespace) -> RoutesConfig:
    """The routes' settings: the config file's ``perception_routes`` section, then the flags."""
    cfg = RoutesConfig()
    if args.config is not None:
        cfg = load(RoutesConfig, args.config, "perception_routes")
    feature, mono, sam = cfg.feature, cfg.mono, cfg.sam
    if args.matcher is not None:
        path = str(args.matcher_model) if args.matcher_model is not None else feature.model_path
        feature = dataclasses.replace(feature, matcher=args.matcher, model_path=path)
    if args.mono_model is not None:
        mono = dataclasses.replace(mono, model_path=str(args.mono_model))
    if args.mono_output is not None:
        mono = dataclasses.replace(mono, output=args.mono_output)
    if args.sam_encoder is not None or args.sam_decoder is not None:
        sam = dataclasses.replace(
            sam, encoder_path=str(args.sam_encoder or ""), decoder_path=str(args.sam_decoder or "")
        )
    return RoutesConfig(feature, mono, sam)


class _Routes:
    """The selected pipelines around one calibration (and SAM-class masks when configured)."""

    def __init__(
        self, calib: StereoCalibration, names: list[str], cfg: RoutesConfig, fit_from: str
    ):
        self.fit_from = fit_from
        wanted = [p for p in names if p != "mono"]
        if "mono" in names and fit_from not in wanted:
            wanted.append(fit_from)
        self.stereo = {p: make_stereo_route(p, calib, cfg) for p in wanted}
        self.mono = None
        if "mono" in names:
            from perception.monodepth import MonoDepth

            if not cfg.mono.model_path:
                raise ValueError("--pipelines mono: expected --mono-model FILE, found none")
            self.mono = MonoDepth(calib, cfg.mono)
        self.sam = None
        if cfg.sam.encoder_path or cfg.sam.decoder_path:
            sam_cfg = dataclasses.replace(cfg.sam, schedule="every_n")  # offline: no frame drops
            rc = RoutesConfig(cfg.feature, cfg.mono, sam_cfg)
            self.sam = (make_segmenter(rc), make_segmenter(rc))

    def masks(
        self, frame: StereoFrame, left: Detections, right: Detections
    ) -> tuple[Detections, Detections]:
        """The detections with SAM-class masks, when a segmenter is configured."""
        if self.sam is None:
            return left, right
        assert frame.right is not None
        ml = self.sam[0].segment(frame.left, left, frame.stamp_s).masks
        mr = self.sam[1].segment(frame.right, right, frame.stamp_s).masks
        return dataclasses.replace(left, masks=ml), dataclasses.replace(right, masks=mr)

    def step(
        self, frame: StereoFrame, left: Detections, right: Detections | None
    ) -> dict[str, tuple[FishObservations, float]]:
        """Every route on one frame: observations and seconds spent."""
        out: dict[str, tuple[FishObservations, float]] = {}
        assert frame.right is not None  # the frame sources always give both images
        for name, route in self.stereo.items():
            t0 = time.perf_counter()
            obs, _ = route.process(frame.left, frame.right, left, right)
            out[name] = (obs, time.perf_counter() - t0)
        if self.mono is not None:
            t0 = time.perf_counter()
            obs, _ = self.mono.process(frame.left, left, out[self.fit_from][0], frame.stamp_s)
            out["mono"] = (obs, time.perf_counter() - t0)
        return out


@dataclass(frozen=True, slots=True)
class CaseInput:
    """One case, checked: its recording opens, its calibration loads and fits its images."""

    name: str
    path: Path
    recording: Recording
    calib: StereoCalibration
    gt: GroundTruthDetector | None


def check_case(name: str, path: Path, args: argparse.Namespace) -> CaseInput:
    """Open a case's recording, calibration and ground truth; one sentence on what is wrong."""
    recording = _open_recording(path)
    calib = _calibration(path, args)
    w, h = recording.image_size_px
    if (w, h) != (calib.image_width_px, calib.image_height_px):
        raise SourceError(
            f"--case {name}: {recording.name}: expected {calib.image_width_px}x"
            f"{calib.image_height_px} images (the calibration {calib.source}), found {w}x{h}"
        )
    folder = path if path.is_dir() else path.parent
    gt = None
    if (folder / GROUND_TRUTH_FILE).is_file():
        gt = GroundTruthDetector.load(folder, args.gt_box_jitter)
    elif args.detector is None:
        raise ValueError(f"--case {name}: expected --detector or a {GROUND_TRUTH_FILE} in {folder}")
    return CaseInput(name, path, recording, calib, gt)


def run_case(
    case_in: CaseInput,
    detector: Detector,
    args: argparse.Namespace,
    pipelines: list[str],
    routes_cfg: RoutesConfig,
) -> CaseRun:
    """Detect and track once, run every pipeline on every frame of one case (progress bar)."""
    from tqdm import tqdm

    from perception.bytetrack import ByteTracker

    routes = _Routes(case_in.calib, pipelines, routes_cfg, args.mono_fit_from)
    tracker = ByteTracker()
    gt = case_in.gt
    case = CaseRun(case_in.name, runs={p: PipelineRun() for p in pipelines})
    total = case_in.recording.frame_count
    if args.max_frames is not None:
        total = args.max_frames if total is None else min(total, args.max_frames)
    frames = case_in.recording.frames(args.fps)
    bar = tqdm(frames, total=total, unit="frame", desc=f"case {case_in.name}", file=sys.stderr)
    for i, frame in enumerate(bar):
        if args.max_frames is not None and i >= args.max_frames:
            break
        left = detector.detect(frame.left, frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
        assert frame.right is not None
        right = detector.detect(frame.right, frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
        left = tracker.step(left)
        left, right = routes.masks(frame, left, right)
        case.left_detections += len(left)
        case.frame_stamps_s.append(frame.stamp_s)
        for p, (obs, secs) in routes.step(frame, left, right).items():
            if p in case.runs:
                case.runs[p].frames.append(obs)
                case.runs[p].seconds += secs
        if gt is not None:
            rec = gt.record(frame.stamp_s) or {}
            fp = rec.get("fin_position_m", {"fish_id": [], "xyz": []})
            case.gt_fin_m.append(
                {int(k): np.asarray(v) for k, v in zip(fp["fish_id"], fp["xyz"], strict=True)}
            )
            seen = {
                side: set(int(k) for k in rec.get(side, {}).get("fish_id", []))
                for side in ("left", "right")
            }
            case.gt_visible.append(seen["left"])
            case.gt_visible_both.append(seen["left"] & seen["right"])
    bar.close()
    return case


def _read_reference(path: Path) -> dict[str, float]:
    ref: dict[str, float] = {}
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for k, row in enumerate(rows):
        if "case" not in row or "reference_m" not in row:
            raise ValueError(f"{path}: expected columns case,reference_m, found {list(row)}")
        try:
            ref[row["case"]] = float(row["reference_m"])
        except ValueError:
            raise ValueError(
                f"{path}: row {k + 2}: reference_m: expected a number, found {row['reference_m']!r}"
            ) from None
    return ref


def run(args: argparse.Namespace) -> int:
    """Evaluate; 0 on success, 1 with one sentence on bad input (and then no folder made)."""
    try:
        pipelines = [p.strip() for p in args.pipelines.split(",") if p.strip()]
        bad = [p for p in pipelines if p not in PIPELINES]
        if bad or not pipelines:
            raise ValueError(f"--pipelines: expected some of {', '.join(PIPELINES)}, found {bad}")
        if not args.fps > 0:
            raise ValueError(f"--fps: expected a frame rate > 0 Hz, found {args.fps}")
        if args.max_frames is not None and args.max_frames < 1:
            raise ValueError(f"--max-frames: expected 1 or more, found {args.max_frames}")
        routes_cfg = routes_config(args)
        inputs = [check_case(name, path, args) for name, path in _parse_cases(args.case)]
        names = [c.name for c in inputs]
        for flag, wanted in (("--ranking-case", args.ranking_case),
                             ("--trajectory-case", args.trajectory_case)):  # fmt: skip
            if wanted is not None and wanted not in names:
                raise ValueError(f"{flag}: expected one of the cases {names}, found {wanted!r}")
        ref = _read_reference(args.reference) if args.reference is not None else {}
        model: Detector | None = None
        if args.detector is not None:
            from perception.onnx_detector import OnnxDetector

            model = OnnxDetector(args.detector)
        cases: list[CaseRun] = []
        detector_name = ""
        for c in inputs:
            det: Detector | None = model if model is not None else c.gt
            if det is None:  # check_case refuses such a case; kept for the type checker
                raise ValueError(f"--case {c.name}: expected --detector or a {GROUND_TRUTH_FILE}")
            detector_name = det.name
            run_c = run_case(c, det, args, pipelines, routes_cfg)
            cases.append(run_c)
            print(
                f"case {c.name}: {len(run_c.frame_stamps_s)} frames, "
                f"{run_c.left_detections} detections"
            )
        opts = ReportOptions(
            args.ranking_case,
            args.ranking_frame,
            args.trajectory_case,
            args.trajectory_id,
            args.savgol_window,
            args.savgol_order,
        )
        s = summarize(cases, pipelines, ref, opts, detector_name)
        out = rundir.new_run_dir(args.out, "evaluate", datetime.now())
        write_outputs(out, cases, pipelines, ref, s)
    except (CalibrationError, ConfigError, ModelError, ValueError, OSError) as exc:
        print(f"evaluate: {exc}", file=sys.stderr)
        return 1
    sys.stdout.write(report_markdown(s, pipelines))
    print(f"wrote {out}/")
    return 0
