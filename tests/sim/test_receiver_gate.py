"""The SIL world waits for the link's receiver thread (``_WorldThread._receiver_behind``).

At clock rate 8 the link's 0.8 s link-lost timeout is 0.1 s of wall time; a receiver thread
starved of the GIL would fake a link loss. The world does not step more than RECEIVER_LAG_S of
sim time past the last message the link took in, and waits at most RECEIVER_WAIT_S of wall time
per step, so a dead receiver cannot freeze the sim.
"""

import math
import time

from sim_tests.closed_loop import RECEIVER_LAG_S, RECEIVER_WAIT_S, _WorldThread


class _Clock:
    def __init__(self, t: float) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


class _Link:
    last_heard_s = math.inf


def _gate(last_heard_s: float | None) -> _WorldThread:
    w = object.__new__(_WorldThread)  # only the gate's own state: no world, no sockets
    w.clock = _Clock(10.0)
    w.link = None
    if last_heard_s is not None:
        w.link = _Link()
        w.link.last_heard_s = last_heard_s
    w._wait_wall = 0.0
    w.receiver_waits = 0
    return w


def test_no_link_or_nothing_heard_yet_never_waits():
    assert not _gate(None)._receiver_behind()
    assert not _gate(-math.inf)._receiver_behind()
    assert not _gate(math.nan)._receiver_behind()


def test_a_receiver_within_the_lag_is_not_waited_for():
    assert not _gate(10.0 - 0.9 * RECEIVER_LAG_S)._receiver_behind()


def test_a_lagging_receiver_is_waited_for_until_it_catches_up_or_the_wait_runs_out():
    w = _gate(10.0 - 2 * RECEIVER_LAG_S)
    waits = 0
    while w._receiver_behind():
        waits += 1
        if waits == 100:
            w.link.last_heard_s = 10.0  # the receiver catches up
    assert waits == 100 and w.receiver_waits == 100 and w._wait_wall == 0.0
    # a dead receiver: the world waits RECEIVER_WAIT_S of wall time in all, then steps on
    w.link.last_heard_s = 10.0 - 2 * RECEIVER_LAG_S
    t0 = time.perf_counter()
    while w._receiver_behind():
        pass
    waited = time.perf_counter() - t0
    assert w.receiver_waits == 100 + round(RECEIVER_WAIT_S / 0.001)
    assert RECEIVER_WAIT_S <= waited < 4 * RECEIVER_WAIT_S + 1.0
    assert not w._receiver_behind()  # stays released until the receiver is heard again
