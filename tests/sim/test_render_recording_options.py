"""``python -m sim_tests.render_recording``: the recording of docs/run.md (3-5 m, 5 fps, JPEG)."""

import json

import numpy as np

from sim_tests.render_recording import main


def test_range_rate_speed_and_jpeg_options(tmp_path, capsys):
    out = tmp_path / "rec"
    args = ["--frames", "3", "--fish", "6", "--scale", "0.25", "--fps", "5", "--speed-m-s", "0.1"]
    assert main([str(out), *args, "--range-m", "3", "5", "--jpeg-quality", "80"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (out / "left").iterdir()) == [f"00000{i}.jpg" for i in range(3)]
    assert (out / "stamps.csv").read_text() == (
        "index,stamp_s\n0,0.000000\n1,0.200000\n2,0.400000\n"
    )
    recs = [json.loads(x) for x in (out / "ground_truth.jsonl").read_text().splitlines()]
    z0 = np.array(recs[0]["fin_position_m"]["xyz"])[:, 2]
    print(f"fin depths at frame 0: {np.round(np.sort(z0), 2)}")
    assert len(z0) == 6 and z0.min() >= 3.0 and z0.max() <= 5.0
    moved = np.array(recs[2]["fin_position_m"]["xyz"]) - np.array(recs[0]["fin_position_m"]["xyz"])
    assert np.median(np.linalg.norm(moved, axis=1)) <= 0.1 * 0.4 + 0.02  # 0.1 m/s for 0.4 s


def test_bad_options_are_refused_before_anything_is_written(tmp_path, capsys):
    for flags, sentence in (
        (["--range-m", "5", "3"], "--range-m: expected 0 < MIN < MAX, found [5.0, 3.0]"),
        (["--jpeg-quality", "0"], "--jpeg-quality: expected 1-100, found 0"),
        (["--fps", "0"], "--fps: expected more than 0, found 0.0"),
    ):
        out = tmp_path / "x"
        assert main([str(out), "--frames", "1", *flags]) == 1
        assert capsys.readouterr().err == f"render_recording: {sentence}\n"
        assert not out.exists()
