"""One Ctrl-C stops ``fishaware ros launch --sim`` cleanly, even while OSQP is solving.

OSQP installs its own SIGINT handler for the duration of each solve ("Solver interrupted"), so
a launcher that relies on a Python signal handler loses a Ctrl-C that lands in a solve. Here
the planner is made busy (a 120-stage horizon at 10 Hz solves most of the time) so that one
SIGINT very likely arrives during a solve.
"""

import time

import pytest

from tests.ros.graph_helpers import small_config, start_launch, stop_launch

pytestmark = pytest.mark.ros


def test_one_sigint_stops_the_sim_graph_with_exit_code_0(tmp_path):
    cfg = small_config(
        tmp_path / "cfg.yaml",
        planner={"horizon_steps": 120, "osqp_eps_abs": 1e-7, "osqp_eps_rel": 1e-7,
                 "osqp_polish": True, "time_budget_s": 5.0},
    )  # fmt: skip
    proc = start_launch("--sim", "--config", str(cfg), "--duration", "60")
    lines = []
    t_end = time.monotonic() + 40
    while time.monotonic() < t_end:
        line = proc.stdout.readline()
        lines.append(line)
        if "Ctrl-C stops" in line or not line:
            break
    assert any("Ctrl-C stops" in x for x in lines), "".join(lines)
    time.sleep(4.0)  # odometry flows and the planner solves at 10 Hz
    code, took_s, out = stop_launch(proc, timeout_s=15.0)
    out = "".join(lines) + out
    print(out[-1500:])
    print(f"one SIGINT: exit code {code} after {took_s:.2f} s")
    assert code == 0, out[-3000:]
    assert took_s < 8.0
    assert "fishaware ros: stopped" in out
    assert "Solver interrupted" not in out  # the signal never reached OSQP
    assert "Traceback" not in out and "never retrieved" not in out


def test_wait_for_stop_takes_a_blocked_signal_and_notices_a_dead_executor():
    import signal
    import threading

    from bridge.ros.launch import _STOP_SIGNALS, wait_for_stop

    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        # Thread-directed, so it stays pending here whatever other threads this process has.
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        t0 = time.monotonic()
        assert wait_for_stop(5.0, lambda: True) == "SIGINT"
        took_signal = time.monotonic() - t0
        t0 = time.monotonic()
        assert wait_for_stop(0.3, lambda: True) == "duration"
        took_duration = time.monotonic() - t0
        assert wait_for_stop(5.0, lambda: False, poll_s=0.05) == "executor died"
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
    print(f"pending SIGINT taken after {took_signal:.3f} s; --duration 0.3 s ended after "
          f"{took_duration:.3f} s")  # fmt: skip
    assert took_signal < 0.1 and 0.29 < took_duration < 1.0
