"""``fishaware plan-demo`` end to end, and its config error."""

from __future__ import annotations

import ast

from fishaware.cli import main


def test_plan_demo_runs_and_reports(capsys):
    rc = main(["plan-demo", "--fish", "4", "--duration-s", "6", "--seed", "3"])
    out = capsys.readouterr().out
    print(out)
    assert rc == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("statuses: "))
    counts = ast.literal_eval(line.removeprefix("statuses: "))
    assert sum(counts.values()) == 24  # 6 s at 0.25 s per tick
    assert counts.get("ok", 0) >= 20  # a loaded machine may push a few ticks over budget
    assert "closest fish:" in out and "solve time: median" in out


def test_plan_demo_bad_config_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner:\n  standoff_body_lengths: fast\n")
    rc = main(["plan-demo", "--config", str(bad)])
    out = capsys.readouterr().out
    print(out)
    assert rc == 2
    assert "bad.yaml: planner.standoff_body_lengths: expected a number, found 'fast'" in out
