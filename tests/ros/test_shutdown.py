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


def test_wait_for_stop_prints_the_status_line_while_it_waits(capsys):
    from bridge.ros.launch import wait_for_stop

    lines = iter(["first", None, "third"])  # None: nothing to say yet (no tick)
    assert wait_for_stop(2.0, lambda: True, 0.02, lambda: next(lines, "later"), 0.1) == "duration"
    out = capsys.readouterr().out.splitlines()
    assert out[:2] == ["fishaware ros: first", "fishaware ros: third"]
    # one line per period at most (19 in 2 s), each asked for once
    assert 3 <= len(out) <= 19 and all(ln == "fishaware ros: later" for ln in out[2:])


def _churn_timers(executor_cls, cycles=5, spin_s=0.5):
    """Start, spin and shut down a graph ``cycles`` times while another thread cancels and
    resets its 1 ms timers; the errors the executor's tasks raised, over all cycles."""
    import threading

    import rclpy
    from rclpy.node import Node

    from bridge.ros.executor import drain

    errors = []
    for _ in range(cycles):
        rclpy.init()
        nodes = [Node(f"churn_{i}") for i in range(2)]
        timers = [n.create_timer(0.001, lambda: None) for n in nodes for _ in range(3)]
        executor = executor_cls(num_threads=4)
        for n in nodes:
            executor.add_node(n)
        stop = threading.Event()

        def churn(stop=stop, timers=timers):
            while not stop.is_set():
                for t in timers:
                    t.cancel()
                    t.reset()

        th = threading.Thread(target=churn)
        th.start()
        try:
            t_end = time.monotonic() + spin_s
            while time.monotonic() < t_end:
                try:  # spin_once re-raises what a finished task raised
                    executor.spin_once(timeout_sec=0.01)
                except Exception as exc:
                    errors.append(exc)
            for t in timers:  # shutting down: every timer cancelled while the pool may run
                t.cancel()
        finally:
            stop.set()
            th.join()
        errors += drain(executor)
        executor.shutdown(timeout_sec=5.0)
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown()
    return list({id(e): e for e in errors}.values())  # spin_once and drain see the same task


def test_timers_cancelled_while_the_executor_spins_raise_nothing():
    """Issue 14 item 7: ``RCLError: failed to call timer: timer is canceled`` at shutdown.

    rclpy 7.1.5's executor calls a timer it found ready later, in a pool thread; a cancel in
    between (here from another thread, as a future's done-callback or a shutdown does) raised
    in the executor's task and the launcher exited 1. The stock executor shows it on this
    schedule (the control: if a later rclpy fixes it, ``GraphExecutor`` can go); the graph's
    executor skips such a timer.
    """
    from rclpy.executors import MultiThreadedExecutor

    from bridge.ros.executor import GraphExecutor

    stock = _churn_timers(MultiThreadedExecutor)
    ours = _churn_timers(GraphExecutor)
    print(f"timer-cancel races over 5 start/stop cycles: stock executor {len(stock)} errors "
          f"({sorted({str(e)[:40] for e in stock})}), GraphExecutor {len(ours)}")  # fmt: skip
    # the race itself is timing: the stock executor shows it on a busy machine (7-8 errors at
    # load 4-5), not always on an idle one; what it raises, when it does, is this error
    assert all("timer is canceled" in str(e) for e in stock)
    assert ours == []


def test_a_timer_cancelled_after_the_wait_is_skipped_not_raised():
    """The race of the test above, made deterministic: the timer is cancelled between the
    wait set finding it ready and the executor calling it (``_take_timer``)."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.node import Node

    from bridge.ros.executor import GraphExecutor, RCLError

    rclpy.init()
    try:
        node = Node("cancel_after_wait")
        fired = []
        timer = node.create_timer(0.001, lambda: fired.append(1))
        time.sleep(0.01)  # ready
        timer.cancel()  # ... and cancelled before the call
        with pytest.raises(RCLError, match="timer is canceled"):
            MultiThreadedExecutor()._take_timer(timer)
        assert GraphExecutor()._take_timer(timer) is None
        timer.reset()
        time.sleep(0.01)
        assert GraphExecutor()._take_timer(timer) is not None  # a live timer is still called
        assert fired == []  # (taking it does not run the callback; the executor does)
        node.destroy_node()
    finally:
        rclpy.shutdown()
