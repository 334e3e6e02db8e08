import csv
import json

import numpy as np
import pytest

from fishaware.cli import main
from fishaware.rig import StereoRigConfig
from perception.calibration import StereoCalibration
from perception.evaluate import mae_ci, mean_sd, rank_agreement, ranks, savgol_smooth
from tests.perception.onnx_graphs import depth_model

# Føre et al. (2025) Table 2: per-case mean closest distance (m) and the sonar reference.
CASES = ["BY", "BW", "CY", "CW", "SY", "SW"]
REFERENCE = [1.72, 0.93, 1.72, 0.99, 1.23, 0.77]
TABLE2 = {
    "DepthAnything": ([1.80, 1.51, 1.59, 1.58, 1.65, 1.44], (0.412, 0.148, 0.676)),
    "SuperGlue": ([1.55, 1.15, 1.34, 1.05, 1.38, 0.91], (0.187, 0.073, 0.300)),
    "SegmentDepth": ([1.72, 1.19, 1.46, 1.06, 1.64, 1.00], (0.205, 0.050, 0.360)),
    "BBoxDepth": ([1.73, 1.19, 1.47, 1.06, 1.64, 0.95], (0.197, 0.046, 0.348)),
}

# Table 1: distances (m) of nine fish in one frame.
TABLE1_IDS = [628, 652, 670, 683, 685, 695, 696, 697, 699]
TABLE1 = {
    "SuperGlue": [2.174, 1.582, 2.017, 1.350, 0.670, 2.244, 1.062, 1.514, 1.933],
    "SegmentDepth": [3.748, 1.898, 2.015, 1.378, 0.678, 2.221, 0.739, 1.471, 1.955],
    "BBoxDepth": [2.734, 1.960, 1.659, 1.414, 0.717, 2.262, 1.011, 1.630, 2.227],
    "DepthAnything": [2.302, 2.844, 1.896, 2.114, 1.381, 2.397, 1.300, 2.848, 3.400],
}
TABLE1_RANKS_DA = [5, 7, 3, 4, 2, 6, 1, 8, 9]  # the paper's superscripts


@pytest.mark.parametrize("pipeline", list(TABLE2))
def test_mae_and_t_interval_reproduce_the_papers_table2(pipeline):
    est, (mae, lo, hi) = TABLE2[pipeline]
    m = mae_ci(np.array(est), np.array(REFERENCE))
    print(f"{pipeline}: MAE {m.mae:.4f} ({m.ci_lo:.4f}-{m.ci_hi:.4f}); paper {mae} ({lo}-{hi})")
    assert m.n == 6
    # The paper rounds to 3 decimals: the t(0.975, 5) interval reproduces every digit.
    assert abs(m.mae - mae) <= 5e-4 + 1e-12
    assert abs(m.ci_lo - lo) <= 5e-4 + 1e-12
    assert abs(m.ci_hi - hi) <= 5e-4 + 1e-12


def test_a_normal_interval_would_not_reproduce_the_paper():
    est, (_, lo, _) = TABLE2["SegmentDepth"]
    a = np.abs(np.array(est) - REFERENCE)
    z_lo = a.mean() - 1.959964 * a.std(ddof=1) / np.sqrt(6)
    print(f"z interval lower bound {z_lo:.3f} vs paper {lo}")
    assert abs(z_lo - lo) > 0.02


def test_mae_ci_hand_computation_and_missing_cases():
    # |e| = 0.1, 0.2, 0.3: MAE 0.2, s = 0.1, t(0.975, 2) = 4.302653 -> half width 0.248414.
    m = mae_ci(np.array([1.1, 0.8, 2.3, np.nan]), np.array([1.0, 1.0, 2.0, 5.0]))
    print(m)
    assert m.n == 3
    assert m.mae == pytest.approx(0.2, abs=1e-12)
    assert m.sd == pytest.approx(0.1, abs=1e-12)
    assert m.ci_lo == pytest.approx(0.2 - 0.248414, abs=1e-6)
    assert m.ci_hi == pytest.approx(0.2 + 0.248414, abs=1e-6)
    one = mae_ci(np.array([1.5]), np.array([1.0]))
    assert one.mae == pytest.approx(0.5) and np.isnan(one.ci_lo)
    with pytest.raises(ValueError, match="equal lengths"):
        mae_ci(np.zeros(2), np.zeros(3))
    ms = mean_sd(np.array([1.0, 2.0, 3.0, np.nan]))
    assert (ms.mean, ms.sd, ms.n) == (2.0, 1.0, 3)


def test_rankings_and_consensus_of_the_papers_table1():
    d = {p: dict(zip(TABLE1_IDS, v, strict=True)) for p, v in TABLE1.items()}
    r = ranks(d["DepthAnything"])
    assert [r[i] for i in TABLE1_IDS] == TABLE1_RANKS_DA
    pairs, consensus = rank_agreement(d)
    for p in pairs:
        print(f"{p.a} vs {p.b}: tau {p.kendall_tau:.3f}, same rank {p.same_rank_fraction:.3f}")
    print("consensus", consensus)
    # The paper: every SegmentDepth slot agrees with another pipeline; DepthAnything's none.
    assert consensus["SegmentDepth"] == 1.0
    assert consensus["DepthAnything"] == 0.0
    sg_sd = next(p for p in pairs if {p.a, p.b} == {"SuperGlue", "SegmentDepth"})
    # 36 pairs of nine fish, one discordant (628/695 swap): tau = (35 - 1) / 36.
    assert sg_sd.kendall_tau == pytest.approx(34 / 36)


def test_savgol_keeps_quadratics_and_reduces_noise():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 5, 60)
    truth = np.column_stack([0.2 * t, 0.1 * t**2, 1.5 - 0.05 * t])
    np.testing.assert_allclose(savgol_smooth(truth, 11, 2), truth, atol=1e-9)
    noisy = truth + rng.normal(0, 0.05, truth.shape)
    sm = savgol_smooth(noisy, 11, 2)
    e_raw, e_sm = np.abs(noisy - truth).mean(), np.abs(sm - truth).mean()
    print(f"mean |error| raw {e_raw:.4f} smoothed {e_sm:.4f}")
    assert e_sm < 0.6 * e_raw
    assert savgol_smooth(noisy[:3], 11, 2).shape == (3, 3)


@pytest.fixture(scope="module")
def rendered_cases(tmp_path_factory):
    from sim_tests.render import WaterOptics
    from sim_tests.render_recording import write_recording

    root = tmp_path_factory.mktemp("eval")
    calib = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.5)
    paths = {}
    for k, name in enumerate(("A", "B")):
        paths[name] = write_recording(
            root / name, calib, n_frames=6, seed=10 + k, water=WaterOptics.clear(), n_fish=14
        )
    ref = root / "reference.csv"
    ref.write_text("case,reference_m\nA,1.0\nB,1.4\n", encoding="utf-8")
    model = depth_model(root / "depth.onnx", 60, 96, 0.2, 0.0, 1.0)
    return root, paths, ref, model


def test_evaluate_command_writes_every_table_and_plot(rendered_cases, capsys):
    root, paths, ref, model = rendered_cases
    out = root / "out"
    rc = main(
        [
            "evaluate",
            "--case",
            f"A={paths['A']}",
            "--case",
            f"B={paths['B']}",
            "--pipelines",
            "segment_depth,bbox_depth,feature,mono",
            "--mono-model",
            str(model),
            "--reference",
            str(ref),
            "--out",
            str(out),
            "--savgol-window",
            "5",
        ]
    )
    cap = capsys.readouterr()
    text = cap.out
    print(text)
    assert rc == 0
    # Progress on stderr, one bar per case with its frame count.
    assert "case A: 100%" in cap.err and "6/6" in cap.err and "case B: 100%" in cap.err
    (out,) = out.iterdir()  # the run's own new folder under --out
    assert out.name.endswith("_evaluate")
    for f in (
        "table2_cases.csv",
        "table2_mae.csv",
        "figure8_closest_boxplot.png",
        "figure9_tracked.csv",
        "figure9_tracked.png",
        "table1_ranking.csv",
        "table1_agreement.csv",
        "figure6_trajectory.csv",
        "figure6_trajectory.png",
        "ground_truth_errors.csv",
        "summary.json",
        "report.md",
    ):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    # Table 2's MAE/CI recomputed by hand from the per-case table it wrote.
    rows = list(csv.DictReader((out / "table2_cases.csv").open(encoding="utf-8")))
    maes = {r["pipeline"]: r for r in csv.DictReader((out / "table2_mae.csv").open())}
    for p in ("segment_depth", "bbox_depth", "feature", "mono"):
        est = {r["case"]: float(r["mean_m"]) for r in rows if r["pipeline"] == p}
        a = np.abs(np.array([est["A"] - 1.0, est["B"] - 1.4]))
        half = 12.706205 * a.std(ddof=1) / np.sqrt(2)  # t(0.975, 1)
        assert float(maes[p]["mae_m"]) == pytest.approx(a.mean(), rel=1e-4, abs=1e-6)
        assert float(maes[p]["ci95_lo_m"]) == pytest.approx(a.mean() - half, rel=1e-4, abs=1e-5)
    s = json.loads((out / "summary.json").read_text())
    f9 = s["figure9"]["A"]
    assert f9["base"] == "mono"
    for p, c in f9["counts"].items():
        assert f9["percent"][p] == pytest.approx(100.0 * c / f9["base_count"])
    assert s["table1"]["rows"] and s["table1"]["agreement"]
    traj = s["figure6"]["pipelines"]["segment_depth"]
    assert len(traj["t_s"]) >= 4
    g = s["ground_truth"]
    for p in ("segment_depth", "bbox_depth", "feature"):
        print(p, g[p]["match_rate_of_visible_in_both"], g[p]["median_abs_rel_error"])
        assert g[p]["match_rate_of_visible_in_both"] > 0.6
        assert g[p]["median_abs_rel_error"] < 0.05


def test_evaluate_reports_bad_input_and_writes_nothing(rendered_cases, capsys, tmp_path):
    _, paths, _, _ = rendered_cases
    bad = tmp_path / "ref.csv"
    bad.write_text("case,reference_m\nA,far\n", encoding="utf-8")
    out = tmp_path / "out"
    a = ["evaluate", "--out", str(out), "--case", f"A={paths['A']}"]
    rc = main([*a, "--reference", str(bad)])
    err = capsys.readouterr().err
    print(err)
    assert rc == 1 and "reference_m: expected a number, found 'far'" in err
    rc = main([*a, "--pipelines", "mono"])
    assert rc == 1 and "--mono-model" in capsys.readouterr().err
    rc = main([*a, "--case", f"B={tmp_path / 'nope'}"])
    assert rc == 1 and "found nothing" in capsys.readouterr().err
    # A broken second case is refused before the first one is processed.
    empty = tmp_path / "empty"
    (empty / "left").mkdir(parents=True)
    (empty / "right").mkdir()
    rc = main([*a, "--case", f"B={empty}"])
    cap = capsys.readouterr()
    assert cap.err == (
        f"evaluate: {empty}: expected as many left as right images (>0), found 0 and 0\n"
    )
    assert rc == 1 and "case A" not in cap.out
    assert main([*a, "--fps", "0"]) == 1
    assert "--fps: expected a frame rate > 0 Hz, found 0.0" in capsys.readouterr().err
    rc = main([*a, "--ranking-case", "C"])
    assert rc == 1
    assert "--ranking-case: expected one of the cases ['A'], found 'C'" in capsys.readouterr().err
    rc = main([*a, "--ranking-frame", "99"])  # known only once the frames are counted
    assert rc == 1 and "--ranking-frame: expected 0..5, found 99" in capsys.readouterr().err
    assert not out.exists()


def test_two_evaluations_with_one_out_get_two_intact_folders(rendered_cases, capsys, tmp_path):
    _, paths, ref, _ = rendered_cases
    out = tmp_path / "out"
    a = ["evaluate", "--out", str(out), "--case", f"A={paths['A']}", "--pipelines", "bbox_depth"]
    assert main([*a, "--reference", str(ref), "--max-frames", "3"]) == 0
    assert main([*a, "--max-frames", "2"]) == 0
    first, second = sorted(out.iterdir())
    capsys.readouterr()
    s1 = json.loads((first / "summary.json").read_text())
    s2 = json.loads((second / "summary.json").read_text())
    assert (s1["frames"], s2["frames"]) == ({"A": 3}, {"A": 2})
    # The second run had no reference: no Table 2 MAE, and none left over from the first.
    assert (first / "table2_mae.csv").is_file() and not (second / "table2_mae.csv").exists()


def test_evaluate_takes_the_image_size_of_a_calibration_without_one(
    rendered_cases, capsys, tmp_path
):
    from perception_fixtures import write_opencv

    _, paths, _, _ = rendered_cases
    calib = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.5)
    ip, ep = write_opencv(calib, tmp_path, with_size=False)  # T in mm, no image size
    out = tmp_path / "out"
    a = ["evaluate", "--out", str(out), "--case", f"A={paths['A']}", "--pipelines", "bbox_depth"]
    a += ["--calib", str(ip), str(ep), "--max-frames", "2"]
    assert main(a) == 1
    err = capsys.readouterr().err
    print(err)
    assert "image size: expected image_width/image_height or imageSize in the file, or an " in err
    assert "(--image-size WxH)" in err and not out.exists()
    assert main([*a, "--image-size", "960x600"]) == 0
    (run,) = out.iterdir()
    assert json.loads((run / "summary.json").read_text())["frames"] == {"A": 2}
    capsys.readouterr()
    assert main([*a, "--image-size", "1920x1200"]) == 1
    assert "expected 1920x1200 images" in capsys.readouterr().err


def _obs(fish_ids, positions_m):
    from fishaware.frames import Frame
    from fishaware.types import FishObservations

    n = len(fish_ids)
    return FishObservations(
        0.0,
        Frame.CAM_LEFT_OPTICAL,
        np.asarray(positions_m, float).reshape(n, 3),
        np.tile(np.eye(3) * 1e-4, (n, 1, 1)),
        np.arange(n),
        np.full(n, 0.44),
        np.full(n, 0.04),
        np.asarray(fish_ids),
    )


def test_match_rate_is_of_the_fins_visible_in_both_images():
    from perception.evaluate_report import CaseRun, PipelineRun, _gt_errors

    # Fins 1, 2, 3 in the left image; 1 and 2 also in the right. The pipeline observed fin 1
    # exactly and fin 3 (left only, e.g. a route that never looks at the right image) 0.5 m off.
    case = CaseRun(
        "c",
        frame_stamps_s=[0.0],
        runs={"p": PipelineRun([_obs([1, 3], [[0, 0, 1.0], [0, 0, 3.5]])])},
        gt_fin_m=[{1: np.array([0, 0, 1.0]), 2: np.array([0, 0, 2.0]), 3: np.array([0, 0, 3.0])}],
        gt_visible=[{1, 2, 3}],
        gt_visible_both=[{1, 2}],
    )
    g = _gt_errors([case], ["p"])["p"]
    print(g)
    assert g["visible_in_both_fins"] == 2  # not the 3 left detections
    assert g["matched_fins"] == 1
    assert g["match_rate_of_visible_in_both"] == 0.5
    assert g["observations"] == 2 and g["off_fraction"] == 0.5  # 0.5 m > 0.3 m
    assert g["median_abs_rel_error"] == pytest.approx(0.5 * (0.0 + 0.5 / 3.0))


def test_match_rate_denominator_on_a_close_scene(tmp_path, capsys):
    from sim_tests.render import WaterOptics
    from sim_tests.render_recording import write_recording

    calib = StereoCalibration.from_rig(StereoRigConfig()).scaled(0.5)
    # Fins at 0.5-1.2 m: large disparities, so some fins in the left image are out of the right.
    rec = write_recording(
        tmp_path / "near", calib, 4, 20, WaterOptics.clear(), n_fish=14, range_m=(0.5, 1.2)
    )
    left = both = partly_occluded = 0
    for line in (rec / "ground_truth.jsonl").read_text().splitlines():
        r = json.loads(line)
        vl = dict(zip(r["left"]["fish_id"], r["left"]["visible_fraction"], strict=True))
        vr = dict(zip(r["right"]["fish_id"], r["right"]["visible_fraction"], strict=True))
        left += len(vl)
        both += len(vl.keys() & vr.keys())
        partly_occluded += sum(0.5 <= min(vl[k], vr[k]) < 0.7 for k in vl.keys() & vr.keys())
    print(f"left {left}, both {both}, of them 30-50 % occluded {partly_occluded}")
    assert both < left and partly_occluded > 0  # the scene tells the two denominators apart
    out = tmp_path / "out"
    argv = ["evaluate", "--out", str(out), "--case", f"N={rec}", "--pipelines", "segment_depth"]
    assert main([*argv, "--gt-box-jitter", "0"]) == 0
    (run,) = out.iterdir()
    g = json.loads((run / "summary.json").read_text())["ground_truth"]["segment_depth"]
    print(g)
    assert g["visible_in_both_fins"] == both
    assert g["match_rate_of_visible_in_both"] == pytest.approx(g["matched_fins"] / both)
    assert g["matched_fins"] <= both
    rows = list(csv.DictReader((run / "ground_truth_errors.csv").open(encoding="utf-8")))
    assert int(rows[0]["visible_in_both_fins"]) == both
    assert float(rows[0]["match_rate_of_visible_in_both"]) == pytest.approx(
        g["match_rate_of_visible_in_both"], rel=1e-5
    )


def test_evaluate_with_sam_masks_and_a_routes_config(rendered_cases, capsys, tmp_path):
    from tests.perception.onnx_graphs import sam_decoder, sam_encoder

    _, paths, _, _ = rendered_cases
    enc = sam_encoder(tmp_path / "enc.onnx", 256)
    dec = sam_decoder(tmp_path / "dec.onnx", 256, 300, 480)
    cfg = tmp_path / "routes.yaml"
    cfg.write_text(
        "perception_routes:\n  feature:\n    matcher: sift\n  sam:\n    max_decoded_boxes: 30\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    argv = ["evaluate", "--case", f"A={paths['A']}", "--pipelines", "segment_depth,feature"]
    argv += ["--config", str(cfg), "--max-frames", "2", "--out", str(out)]
    argv += ["--sam-encoder", str(enc), "--sam-decoder", str(dec)]
    rc = main(argv)
    cap = capsys.readouterr()
    print(cap.out, cap.err)
    # The recordings are 960x600: a decoder fixed at 480x300 does not fit, and the error names
    # the file and both shapes.
    assert (
        rc == 1 and "dec.onnx: masks: expected [1, M, 600, 960], found [1, 1, 300, 480]" in cap.err
    )
    dec = sam_decoder(tmp_path / "dec.onnx", 256, 600, 960)
    assert not out.exists()  # the failed run made no folder
    rc = main(argv)
    assert rc == 0, capsys.readouterr().err
    (run,) = out.iterdir()
    s = json.loads((run / "summary.json").read_text())
    g = s["ground_truth"]["segment_depth"]
    print("with SAM masks:", g["match_rate_of_visible_in_both"], g["median_abs_rel_error"])
    assert g["match_rate_of_visible_in_both"] > 0.6 and g["median_abs_rel_error"] < 0.05
    capsys.readouterr()
    cfg.write_text("perception_routes:\n  feature:\n    matchr: sift\n", encoding="utf-8")
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert "routes.yaml: perception_routes.feature.matchr: " in cap.err
    assert "case A" not in cap.err + cap.out  # refused before any frame was processed
    assert len(list(out.iterdir())) == 1


def test_default_yaml_routes_section_is_the_dataclass_default():
    from pathlib import Path

    from fishaware.config import load
    from perception.routes import RoutesConfig

    root = Path(__file__).resolve().parents[2]
    got = load(RoutesConfig, root / "fishaware/config/default.yaml", "perception_routes")
    assert got == RoutesConfig()
