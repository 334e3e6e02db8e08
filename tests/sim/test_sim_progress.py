"""``fishaware sim``: the progress bar ends at 100 %, and the report names the perception used."""

import warnings
from types import SimpleNamespace

from fishaware.cli import main

METRICS = {
    "controller": "closed_loop",
    "duration_s": 6.0,
    "sim_real_time_factor": 1.0,
    "min_clearance_body_lengths": 4.0,
    "time_below_standoff_fraction": 0.0,
    "startle_events": 0,
    "task_progress": 0.1,
}


def test_sim_bar_stops_at_the_budget_when_ticks_run_past_it(tmp_path, capsys, monkeypatch):
    import sim_tests.closed_loop as closed_loop
    import sim_tests.report as report

    def fake_loop(*args, **kwargs):
        on_tick = kwargs["on_tick"] if "on_tick" in kwargs else args[8]
        # 0.1 s ticks to 6.0 s, then three more past the 6 s budget (the loop's wind-down).
        for k in range(1, 64):
            on_tick(SimpleNamespace(now_s=0.1 * k))
        return SimpleNamespace(metrics=METRICS)

    monkeypatch.setattr(closed_loop, "run_closed_loop", fake_loop)
    monkeypatch.setattr(report, "write_run", lambda *a, **k: None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main(["sim", "--duration", "6", "--out", str(tmp_path), "--no-plots"])
    err = capsys.readouterr().err
    print(err)
    assert rc == 0
    assert [w for w in caught if "clamping frac" in str(w.message)] == []
    assert "6.0/6.0 sim s" in err and "6.3/6.0" not in err


def test_report_names_the_perception_route_of_the_run():
    from sim_tests.report import _CONTROLLERS, _perception_route

    rendered = {"closed_loop": {"perception": "render/feature"}}
    text = _CONTROLLERS["closed_loop"].format(perception=_perception_route(rendered))
    assert text == (
        "the runtime (rendered stereo images -> ground-truth boxes -> ByteTrack -> feature depth "
        "route -> fish tracker -> MPC) commanding the simulated ArduSub over MAVLink"
    )
    boxes = _perception_route({"closed_loop": {"perception": "observation_model"}})
    assert (
        boxes
        == _perception_route({})
        == ("observation model boxes -> ByteTrack -> stereo association and triangulation")
    )
