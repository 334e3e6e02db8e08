"""The tables, plots and summary that ``fishaware evaluate`` writes, from per-frame observations.

``CaseRun`` holds what one case produced (per pipeline, the observations of every frame; on
rendered recordings, the ground truth); ``summarize`` turns a list of them into the numbers,
with the arithmetic of ``perception.evaluate``, and ``write_outputs`` writes the files listed in
``perception.evaluate_cli``.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fishaware.types import FishObservations
from perception.evaluate import (
    closest_distance_m,
    mae_ci,
    mean_sd,
    percent_of,
    rank_agreement,
    ranks,
    savgol_smooth,
)

RANGE_BANDS_M = ((0.5, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0))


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
    gt_visible_both: list[set[int]] = field(default_factory=list)


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with path.open("x", newline="", encoding="utf-8") as fh:  # never over an earlier run
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in r])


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


OFF_M = 0.3
OFF_REL = 0.15


def _gt_errors(cases: list[CaseRun], pipelines: list[str]) -> dict[str, Any]:
    """Per pipeline: match rate of the fins visible in both images, range errors, closest error.

    The match rate's denominator is the fins that the ground truth lists in both images of a
    frame (a rendered recording lists every fin at least 30 % unoccluded, so fins 30-50 %
    occluded count); a fin counts as matched when the pipeline made an observation of it.
    Range errors are over every observation of a fin with known ground truth; ``off_fraction``
    is the share of them off by more than ``OFF_M`` m or ``OFF_REL`` of the range.
    """
    out: dict[str, Any] = {}
    for p in pipelines:
        rng, err, closest_err = [], [], []
        visible = matched = 0
        for c in cases:
            for k, o in enumerate(c.runs[p].frames):
                gtf, vis, both = c.gt_fin_m[k], c.gt_visible[k], c.gt_visible_both[k]
                visible += len(both)
                if o.gt_fish_id is None:
                    continue
                matched += len(both.intersection(int(f) for f in o.gt_fish_id))
                for fid, pos in zip(o.gt_fish_id, o.position_m, strict=True):
                    if int(fid) in gtf:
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
        off = (np.abs(e) > OFF_M) | (np.abs(e) > OFF_REL * r)
        out[p] = {
            "visible_in_both_fins": visible,
            "matched_fins": matched,
            "match_rate_of_visible_in_both": matched / visible if visible else float("nan"),
            "observations": len(r),
            "off_fraction": float(off.mean()) if len(r) else float("nan"),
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


@dataclass(frozen=True, slots=True)
class ReportOptions:
    """Which frame and fish the per-frame tables use, and the smoothing of Figure 6."""

    ranking_case: str | None = None
    ranking_frame: int | None = None
    trajectory_case: str | None = None
    trajectory_id: int | None = None
    savgol_window: int = 11
    savgol_order: int = 2


def summarize(
    cases: list[CaseRun],
    pipelines: list[str],
    ref: dict[str, float],
    opts: ReportOptions,
    detector_name: str,
) -> dict[str, Any]:
    """Everything ``write_outputs`` writes, as one dictionary (``summary.json``'s content).

    Raises:
        ValueError: a ranking/trajectory case or frame that the cases do not have.
    """
    by_name = {c.name: c for c in cases}
    rcase = by_name.get(opts.ranking_case or cases[0].name)
    tcase = by_name.get(opts.trajectory_case or cases[0].name)
    if rcase is None or tcase is None:
        raise ValueError(f"--ranking-case/--trajectory-case: expected one of {list(by_name)}")
    s: dict[str, Any] = {
        "detector": detector_name,
        "pipelines": pipelines,
        "table2": _table2(cases, pipelines, ref),
        "figure9": _figure9(cases, pipelines),
        "table1": _table1(rcase, pipelines, opts.ranking_frame),
        "figure6": _trajectory(
            tcase, pipelines, opts.trajectory_id, opts.savgol_window, opts.savgol_order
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
    return s


def write_outputs(
    out: Path, cases: list[CaseRun], pipelines: list[str], ref: dict[str, float], s: dict[str, Any]
) -> None:
    """All tables, plots, ``summary.json`` and ``report.md`` of summary ``s`` into ``out``.

    ``out`` is a new folder (``fishaware.rundir``); every file is created exclusively, so an
    earlier run's files are never written over.
    """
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
            ["pipeline", "visible_in_both_fins", "matched_fins", "match_rate_of_visible_in_both",
             "observations", "off_fraction", "median_abs_rel_error", "p90_abs_rel_error",
             "closest_mae_m"]
            + [f"median_abs_rel_error_{b}m" for b in g[pipelines[0]]["bands"]],
            [
                [p, v["visible_in_both_fins"], v["matched_fins"],
                 v["match_rate_of_visible_in_both"], v["observations"], v["off_fraction"],
                 v["median_abs_rel_error"], v["p90_abs_rel_error"], v["closest_mae_m"]]
                + [b["median_abs_rel_error"] for b in v["bands"].values()]
                for p, v in g.items()
            ],
        )  # fmt: skip
    _plots(out, cases, pipelines, s)
    with (out / "summary.json").open("x", encoding="utf-8") as fh:
        fh.write(json.dumps(s, indent=1, default=float))
    with (out / "report.md").open("x", encoding="utf-8") as fh:
        fh.write(report_markdown(s, pipelines))


def report_markdown(s: dict[str, Any], pipelines: list[str]) -> str:
    """The summary as a short Markdown report (also printed by the command)."""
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
                f"- {p}: matched {v['matched_fins']} of {v['visible_in_both_fins']} fins "
                f"visible in both images ({_fmt(100 * v['match_rate_of_visible_in_both'])} %), "
                f"median |range error| {_fmt(100 * v['median_abs_rel_error'])} %, "
                f"{_fmt(100 * v['off_fraction'])} % of {v['observations']} observations off by "
                f"more than {OFF_M:g} m or {100 * OFF_REL:g} %, closest-distance MAE "
                f"{_fmt(v['closest_mae_m'])} m"
            )
    return "\n".join(lines) + "\n"
