"""``fishaware evaluate``: several pipelines on the same recordings, and the paper's tables.

Every pipeline sees the same detections and 2D track ids (one detector and one ByteTrack per
case, as in the paper), so their differences are the depth routes' alone. Written to ``--out``:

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
  pipeline's range errors by band, its closest-distance error and its match rate;
- ``summary.json`` (everything above, plus ms per frame of each pipeline) and ``report.md``.

A case is ``NAME=PATH``: PATH an image folder (``left/``, ``right/``, optional ``stamps.csv``,
``calib.yaml``, ``ground_truth.jsonl``, as ``sim_tests.render_recording`` writes) or a
side-by-side video. Without ``--detector`` the ground-truth boxes of a rendered recording are
used (and the output says so).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fishaware.config import ConfigError
from fishaware.frames import Frame
from fishaware.types import Detections, FishObservations, StereoFrame
from perception.calibration import CalibrationError, StereoCalibration
from perception.evaluate import (
    closest_distance_m,
    mae_ci,
    mean_sd,
    percent_of,
    rank_agreement,
    ranks,
    savgol_smooth,
)
from perception.onnx_detector import ModelError

PIPELINES = ("segment_depth", "bbox_depth", "feature", "mono")
RANGE_BANDS_M = ((0.5, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0))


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
    parser.add_argument(
        "--translation-unit", choices=("m", "mm"), default=None, help="unit of T in the file"
    )
    parser.add_argument("--detector", type=Path, help="Ultralytics ONNX model (else ground truth)")
    parser.add_argument("--gt-box-jitter", type=float, default=0.03, help="ground-truth box noise")
    parser.add_argument("--matcher", choices=("orb", "sift", "onnx"), default="orb")
    parser.add_argument("--matcher-model", type=Path, help="learned matcher ONNX (--matcher onnx)")
    parser.add_argument("--mono-model", type=Path, help="monocular depth ONNX model")
    parser.add_argument(
        "--mono-output", choices=("inverse", "depth"), default="inverse", help="its output kind"
    )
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
    parser.add_argument("--out", type=Path, default=Path("evaluate_out"), help="output folder")


@dataclass
class PipelineRun:
    """One pipeline's per-frame observations on one case."""

    frames: list[FishObservations] = field(default_factory=list)
    seconds: float = 0.0


@dataclass
class CaseRun:
    """Everything measured on one case."""

    name: str
    frame_stamps_s: list[float] = field(default_factory=list)
    left_detections: int = 0
    runs: dict[str, PipelineRun] = field(default_factory=dict)
    gt_fin_m: list[dict[int, np.ndarray]] = field(default_factory=list)
    gt_visible: list[set[int]] = field(default_factory=list)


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


def _frames(path: Path, fps: float) -> Iterator[StereoFrame]:
    from perception.offline import frames_image_folder, frames_side_by_side

    return frames_image_folder(path, fps) if path.is_dir() else frames_side_by_side(path, fps)


def _calibration(path: Path, args: argparse.Namespace) -> StereoCalibration:
    from perception.calib_io import load_calibration

    files = args.calib
    if not files:
        cand = (path if path.is_dir() else path.parent) / "calib.yaml"
        if not cand.is_file():
            raise CalibrationError(str(cand), "calibration", "a calib.yaml or --calib", "none")
        files = [str(cand)]
    return load_calibration(files, args.translation_unit, None)


class _Routes:
    """The selected pipelines around one calibration."""

    def __init__(self, calib: StereoCalibration, names: list[str], args: argparse.Namespace):
        from perception.depth import DepthConfig, StereoDepth

        self.names = names
        self.calib = calib
        self.fit_from = args.mono_fit_from
        self.stereo: dict[str, Any] = {}
        for p in ("segment_depth", "bbox_depth"):
            if p in names or (p == self.fit_from and "mono" in names):
                self.stereo[p] = StereoDepth(calib, DepthConfig(pipeline=p))
        if "feature" in names or (self.fit_from == "feature" and "mono" in names):
            from perception.features import FeatureConfig, FeatureDepth

            mpath = str(args.matcher_model) if args.matcher_model is not None else ""
            self.stereo["feature"] = FeatureDepth(
                calib, FeatureConfig(matcher=args.matcher, model_path=mpath)
            )
        self.mono = None
        if "mono" in names:
            from perception.monodepth import MonoDepth, MonoDepthConfig

            if args.mono_model is None:
                raise ValueError("--pipelines mono: expected --mono-model FILE, found none")
            self.mono = MonoDepth(
                calib, MonoDepthConfig(model_path=str(args.mono_model), output=args.mono_output)
            )

    def step(
        self, frame: StereoFrame, left: Detections, right: Detections | None
    ) -> dict[str, tuple[FishObservations, float]]:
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


def run_case(
    name: str, path: Path, args: argparse.Namespace, pipelines: list[str]
) -> tuple[CaseRun, str]:
    """Detect and track once, run every pipeline on every frame of one case."""
    from perception.bytetrack import ByteTracker
    from perception.detector import GROUND_TRUTH_FILE, Detector, GroundTruthDetector

    calib = _calibration(path, args)
    detector: Detector
    gt: GroundTruthDetector | None = None
    folder = path if path.is_dir() else path.parent
    if (folder / GROUND_TRUTH_FILE).is_file():
        gt = GroundTruthDetector.load(folder, args.gt_box_jitter)
    if args.detector is not None:
        from perception.onnx_detector import OnnxDetector

        detector = OnnxDetector(args.detector)
    elif gt is not None:
        detector = gt
    else:
        raise ValueError(f"--case {name}: expected --detector or a {GROUND_TRUTH_FILE} in {folder}")
    routes = _Routes(calib, pipelines, args)
    tracker = ByteTracker()
    case = CaseRun(name, runs={p: PipelineRun() for p in pipelines})
    for i, frame in enumerate(_frames(path, args.fps)):
        if args.max_frames is not None and i >= args.max_frames:
            break
        left = detector.detect(frame.left, frame.stamp_s, Frame.CAM_LEFT_OPTICAL)
        assert frame.right is not None
        right = detector.detect(frame.right, frame.stamp_s, Frame.CAM_RIGHT_OPTICAL)
        left = tracker.step(left)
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
            case.gt_visible.append(set(int(k) for k in rec.get("left", {}).get("fish_id", [])))
    return case, detector.name


# ---------------------------------------------------------------------------- outputs


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in r])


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


def _closest_series(run: PipelineRun) -> np.ndarray:
    return np.array([closest_distance_m(o.position_m) for o in run.frames])


def _table2(cases: list[CaseRun], pipelines: list[str], ref: dict[str, float]) -> dict[str, Any]:
    per_case: dict[str, dict[str, dict[str, float]]] = {}
    for c in cases:
        per_case[c.name] = {}
        for p in pipelines:
            ms = mean_sd(_closest_series(c.runs[p]))
            per_case[c.name][p] = {"mean_m": ms.mean, "sd_m": ms.sd, "frames": ms.n}
    mae: dict[str, dict[str, float]] = {}
    if ref:
        names = [c.name for c in cases]
        r = np.array([ref.get(n, np.nan) for n in names])
        for p in pipelines:
            est = np.array([per_case[n][p]["mean_m"] for n in names])
            m = mae_ci(est, r)
            mae[p] = {"mae_m": m.mae, "ci_lo_m": m.ci_lo, "ci_hi_m": m.ci_hi, "cases": m.n}
    return {"cases": per_case, "mae": mae}


def _figure9(cases: list[CaseRun], pipelines: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for c in cases:
        counts = {p: int(sum(len(o) for o in c.runs[p].frames)) for p in pipelines}
        base_name = "mono" if "mono" in pipelines else "left_detections"
        base = counts["mono"] if "mono" in pipelines else c.left_detections
        out[c.name] = {
            "counts": counts,
            "base": base_name,
            "base_count": base,
            "percent": percent_of(counts, base),
        }
    return out


def _distances_in_frame(run: PipelineRun, k: int) -> dict[int, float]:
    o = run.frames[k]
    r = np.linalg.norm(o.position_m, axis=1)
    return {int(t): float(d) for t, d in zip(o.track_id, r, strict=True) if t >= 0}


def _table1(case: CaseRun, pipelines: list[str], frame: int | None) -> dict[str, Any]:
    n = len(case.frame_stamps_s)
    if frame is None:
        common = [
            len(set.intersection(*(set(_distances_in_frame(case.runs[p], k)) for p in pipelines)))
            for k in range(n)
        ]
        frame = int(np.argmax(common)) if n else 0
    if not 0 <= frame < n:
        raise ValueError(f"--ranking-frame: expected 0..{n - 1}, found {frame}")
    dist = {p: _distances_in_frame(case.runs[p], frame) for p in pipelines}
    agree, consensus = rank_agreement(dist)
    rk = {p: ranks(d) for p, d in dist.items()}
    ids = sorted(set().union(*(set(d) for d in dist.values())))
    rows = [{"track_id": i, **{p: (dist[p].get(i), rk[p].get(i)) for p in pipelines}} for i in ids]
    return {
        "case": case.name,
        "frame": frame,
        "rows": rows,
        "agreement": [
            {
                "a": a.a,
                "b": a.b,
                "n": a.n,
                "kendall_tau": a.kendall_tau,
                "same_rank": a.same_rank_fraction,
            }
            for a in agree
        ],
        "consensus": consensus,
    }


def _trajectory(
    case: CaseRun, pipelines: list[str], fid: int | None, window: int, order: int
) -> dict[str, Any]:
    if fid is None:
        seen: dict[int, int] = {}
        for o in case.runs[pipelines[0]].frames:
            for t in o.track_id:
                if t >= 0:
                    seen[int(t)] = seen.get(int(t), 0) + 1
        fid = max(seen, key=lambda k: (seen[k], -k)) if seen else -1
    out: dict[str, Any] = {"case": case.name, "track_id": fid, "pipelines": {}}
    for p in pipelines:
        ts, xyz = [], []
        for t, o in zip(case.frame_stamps_s, case.runs[p].frames, strict=True):
            hit = np.flatnonzero(o.track_id == fid)
            if len(hit):
                ts.append(t)
                xyz.append(o.position_m[hit[0]])
        arr = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        out["pipelines"][p] = {
            "t_s": ts,
            "raw_m": arr.tolist(),
            "smooth_m": savgol_smooth(arr, window, order).tolist(),
        }
    return out


def _gt_errors(cases: list[CaseRun], pipelines: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for p in pipelines:
        rng, err, closest_err = [], [], []
        visible = matched = 0
        for c in cases:
            for k, o in enumerate(c.runs[p].frames):
                gtf, vis = c.gt_fin_m[k], c.gt_visible[k]
                visible += len(vis)
                if o.gt_fish_id is None:
                    continue
                for fid, pos in zip(o.gt_fish_id, o.position_m, strict=True):
                    if int(fid) in gtf and int(fid) in vis:
                        matched += 1
                        g = float(np.linalg.norm(gtf[int(fid)]))
                        rng.append(g)
                        err.append(float(np.linalg.norm(pos)) - g)
                gt_close = closest_distance_m(np.array([gtf[i] for i in vis if i in gtf]))
                est_close = closest_distance_m(o.position_m)
                if np.isfinite(gt_close) and np.isfinite(est_close):
                    closest_err.append(est_close - gt_close)
        r, e = np.asarray(rng), np.asarray(err)
        bands = {}
        for lo, hi in RANGE_BANDS_M:
            sel = (r >= lo) & (r < hi)
            bands[f"{lo:g}-{hi:g}"] = {
                "n": int(sel.sum()),
                "median_abs_rel_error": float(np.median(np.abs(e[sel]) / r[sel]))
                if sel.any()
                else float("nan"),
            }
        ce = np.abs(np.asarray(closest_err))
        out[p] = {
            "visible_fins": visible,
            "matched_fins": matched,
            "match_rate": matched / visible if visible else float("nan"),
            "median_abs_rel_error": float(np.median(np.abs(e) / r)) if len(r) else float("nan"),
            "p90_abs_rel_error": float(np.percentile(np.abs(e) / r, 90))
            if len(r)
            else float("nan"),
            "closest_mae_m": float(ce.mean()) if len(ce) else float("nan"),
            "bands": bands,
        }
    return out


def _plots(out: Path, cases: list[CaseRun], pipelines: list[str], s: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.6 + 1.2 * len(cases) * len(pipelines) / 2, 4))
    data, labels = [], []
    for c in cases:
        for p in pipelines:
            v = _closest_series(c.runs[p])
            data.append(v[np.isfinite(v)])
            labels.append(f"{c.name}\n{p}")
    ax.boxplot(data, tick_labels=labels)
    ax.set_ylabel("closest fish distance, m")
    ax.set_title("Per-frame closest-fish distance (paper Fig. 8)")
    ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(out / "figure8_closest_boxplot.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    width = 0.8 / len(pipelines)
    x = np.arange(len(cases))
    for j, p in enumerate(pipelines):
        vals = [s["figure9"][c.name]["percent"][p] for c in cases]
        ax.bar(x + j * width, vals, width, label=p)
    ax.set_xticks(x + 0.4 - width / 2, [c.name for c in cases])
    base = s["figure9"][cases[0].name]["base"]
    ax.set_ylabel(f"fins tracked, % of {base}")
    ax.set_title("Fins tracked per pipeline (paper Fig. 9)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure9_tracked.png", dpi=110)
    plt.close(fig)

    tr = s["figure6"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for p, d in tr["pipelines"].items():
        raw, sm = np.asarray(d["raw_m"]).reshape(-1, 3), np.asarray(d["smooth_m"]).reshape(-1, 3)
        if not len(raw):
            continue
        (line,) = a1.plot(raw[:, 0], raw[:, 1], ".", alpha=0.4)
        a1.plot(sm[:, 0], sm[:, 1], "-", color=line.get_color(), label=p)
        a2.plot(d["t_s"], raw[:, 2], ".", color=line.get_color(), alpha=0.4)
        a2.plot(d["t_s"], sm[:, 2], "-", color=line.get_color(), label=p)
    a1.set_xlabel("X, m (camera right)")
    a1.set_ylabel("Y, m (camera down)")
    a1.invert_yaxis()
    a2.set_xlabel("t, s")
    a2.set_ylabel("Z, m (depth)")
    a1.legend(fontsize=8)
    fig.suptitle(f"Track {tr['track_id']} in {tr['case']}: raw (dots), Savitzky-Golay (lines)")
    fig.tight_layout()
    fig.savefig(out / "figure6_trajectory.png", dpi=110)
    plt.close(fig)


def _fmt(v: Any) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.3f}"


def write_outputs(
    out: Path,
    cases: list[CaseRun],
    pipelines: list[str],
    ref: dict[str, float],
    args: argparse.Namespace,
    detector_name: str,
) -> dict[str, Any]:
    """All tables, plots, ``summary.json`` and ``report.md``; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    by_name = {c.name: c for c in cases}
    rcase = by_name.get(args.ranking_case or cases[0].name)
    tcase = by_name.get(args.trajectory_case or cases[0].name)
    if rcase is None or tcase is None:
        raise ValueError(f"--ranking-case/--trajectory-case: expected one of {list(by_name)}")
    s: dict[str, Any] = {
        "detector": detector_name,
        "pipelines": pipelines,
        "table2": _table2(cases, pipelines, ref),
        "figure9": _figure9(cases, pipelines),
        "table1": _table1(rcase, pipelines, args.ranking_frame),
        "figure6": _trajectory(
            tcase, pipelines, args.trajectory_id, args.savgol_window, args.savgol_order
        ),
        "ms_per_frame": {
            p: 1e3
            * sum(c.runs[p].seconds for c in cases)
            / max(sum(len(c.runs[p].frames) for c in cases), 1)
            for p in pipelines
        },
        "frames": {c.name: len(c.frame_stamps_s) for c in cases},
    }
    if all(c.gt_fin_m for c in cases):
        s["ground_truth"] = _gt_errors(cases, pipelines)
    t2 = s["table2"]
    _write_csv(
        out / "table2_cases.csv",
        ["case", "pipeline", "mean_m", "sd_m", "frames_with_fish", "reference_m"],
        [
            [c, p, v["mean_m"], v["sd_m"], v["frames"], ref.get(c, float("nan"))]
            for c, row in t2["cases"].items()
            for p, v in row.items()
        ],
    )
    if t2["mae"]:
        _write_csv(
            out / "table2_mae.csv",
            ["pipeline", "mae_m", "ci95_lo_m", "ci95_hi_m", "cases"],
            [[p, v["mae_m"], v["ci_lo_m"], v["ci_hi_m"], v["cases"]] for p, v in t2["mae"].items()],
        )
    _write_csv(
        out / "figure9_tracked.csv",
        ["case", "pipeline", "fins_tracked", "base", "base_count", "percent_of_base"],
        [
            [c, p, f["counts"][p], f["base"], f["base_count"], f["percent"][p]]
            for c, f in s["figure9"].items()
            for p in pipelines
        ],
    )
    t1 = s["table1"]
    _write_csv(
        out / "table1_ranking.csv",
        ["track_id"] + [f"{p}_{k}" for p in pipelines for k in ("distance_m", "rank")],
        [
            [r["track_id"]] + [x if x is not None else "" for p in pipelines for x in r[p]]
            for r in t1["rows"]
        ],
    )
    _write_csv(
        out / "table1_agreement.csv",
        ["a", "b", "fish", "kendall_tau", "same_rank_fraction"],
        [[a["a"], a["b"], a["n"], a["kendall_tau"], a["same_rank"]] for a in t1["agreement"]],
    )
    tr = s["figure6"]
    _write_csv(
        out / "figure6_trajectory.csv",
        ["pipeline", "t_s", "x_m", "y_m", "z_m", "x_smooth_m", "y_smooth_m", "z_smooth_m"],
        [
            [p, t, *raw, *sm]
            for p, d in tr["pipelines"].items()
            for t, raw, sm in zip(d["t_s"], d["raw_m"], d["smooth_m"], strict=True)
        ],
    )
    if "ground_truth" in s:
        g = s["ground_truth"]
        _write_csv(
            out / "ground_truth_errors.csv",
            ["pipeline", "visible_fins", "matched_fins", "match_rate", "median_abs_rel_error",
             "p90_abs_rel_error", "closest_mae_m"]
            + [f"median_abs_rel_error_{b}m" for b in g[pipelines[0]]["bands"]],
            [
                [p, v["visible_fins"], v["matched_fins"], v["match_rate"],
                 v["median_abs_rel_error"], v["p90_abs_rel_error"], v["closest_mae_m"]]
                + [b["median_abs_rel_error"] for b in v["bands"].values()]
                for p, v in g.items()
            ],
        )  # fmt: skip
    _plots(out, cases, pipelines, s)
    (out / "summary.json").write_text(json.dumps(s, indent=1, default=float), encoding="utf-8")
    (out / "report.md").write_text(_report(s, pipelines), encoding="utf-8")
    return s


def _report(s: dict[str, Any], pipelines: list[str]) -> str:
    lines = [f"# Evaluation ({s['detector']})", "", "## Table 2: closest fish, mean +- sd (m)", ""]
    lines.append("| case | " + " | ".join(pipelines) + " |")
    lines.append("|---" * (len(pipelines) + 1) + "|")
    for c, row in s["table2"]["cases"].items():
        cell = [f"{_fmt(row[p]['mean_m'])} +- {_fmt(row[p]['sd_m'])}" for p in pipelines]
        lines.append(f"| {c} | " + " | ".join(cell) + " |")
    if s["table2"]["mae"]:
        m = s["table2"]["mae"]
        lines.append("| MAE | " + " | ".join(_fmt(m[p]["mae_m"]) for p in pipelines) + " |")
        lines.append(
            "| CI (95 %) | "
            + " | ".join(f"{_fmt(m[p]['ci_lo_m'])}-{_fmt(m[p]['ci_hi_m'])}" for p in pipelines)
            + " |"
        )
    lines += ["", "## Figure 9: fins tracked", ""]
    for c, f in s["figure9"].items():
        cells = ", ".join(f"{p} {f['counts'][p]} ({_fmt(f['percent'][p])} %)" for p in pipelines)
        lines.append(f"- {c}: {cells} of {f['base']} {f['base_count']}")
    t1 = s["table1"]
    lines += ["", f"## Table 1: ranking in {t1['case']} frame {t1['frame']}", ""]
    for a in t1["agreement"]:
        lines.append(
            f"- {a['a']} vs {a['b']}: {a['n']} fish, Kendall tau {_fmt(a['kendall_tau'])}, "
            f"same rank {_fmt(a['same_rank'])}"
        )
    for p, v in t1["consensus"].items():
        lines.append(f"- consensus of {p}: {_fmt(v)}")
    lines += ["", "## Cost", ""]
    for p, v in s["ms_per_frame"].items():
        lines.append(f"- {p}: {v:.1f} ms/frame (after detection and tracking)")
    if "ground_truth" in s:
        lines += ["", "## Against ground truth (rendered)", ""]
        for p, v in s["ground_truth"].items():
            lines.append(
                f"- {p}: match rate {_fmt(v['match_rate'])}, median |range error| "
                f"{_fmt(100 * v['median_abs_rel_error'])} %, closest-distance MAE "
                f"{_fmt(v['closest_mae_m'])} m"
            )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Evaluate; 0 on success, 1 with one sentence on bad input."""
    try:
        pipelines = [p.strip() for p in args.pipelines.split(",") if p.strip()]
        bad = [p for p in pipelines if p not in PIPELINES]
        if bad or not pipelines:
            raise ValueError(f"--pipelines: expected some of {', '.join(PIPELINES)}, found {bad}")
        cases_in = _parse_cases(args.case)
        ref = _read_reference(args.reference) if args.reference is not None else {}
        cases: list[CaseRun] = []
        detector_name = ""
        for name, path in cases_in:
            c, detector_name = run_case(name, path, args, pipelines)
            cases.append(c)
            print(f"case {name}: {len(c.frame_stamps_s)} frames, {c.left_detections} detections")
        s = write_outputs(args.out, cases, pipelines, ref, args, detector_name)
    except (CalibrationError, ConfigError, ModelError, ValueError, OSError) as exc:
        print(f"evaluate: {exc}", file=sys.stderr)
        return 1
    sys.stdout.write(_report(s, pipelines))
    print(f"wrote {args.out}/")
    return 0
