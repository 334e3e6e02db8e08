"""``python -m sim_tests.render_recording``: progress, and no mixing with an earlier recording."""

import json

from sim_tests.render_recording import main


def test_render_recording_shows_progress_and_refuses_a_used_folder(tmp_path, capsys):
    out = tmp_path / "rec"
    assert main([str(out), "--frames", "2", "--fish", "4", "--scale", "0.25"]) == 0
    cap = capsys.readouterr()
    print(cap.out, cap.err)
    assert "2/2" in cap.err and "frame" in cap.err  # tqdm's bar on stderr
    assert cap.out == f"wrote 2 frames to {out}\n"
    assert sorted(p.name for p in (out / "left").iterdir()) == ["000000.png", "000001.png"]
    records = [json.loads(x) for x in (out / "ground_truth.jsonl").read_text().splitlines()]
    assert [r["index"] for r in records] == [0, 1]
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main([str(out), "--frames", "1", "--scale", "0.25"]) == 1
    err = capsys.readouterr().err
    assert err == (
        f"render_recording: {out}: expected a new or empty folder (the new frames would mix "
        "with the old), found a folder with files in it\n"
    )
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), "--frames", "1", "--scale", "0.25"]) == 0
