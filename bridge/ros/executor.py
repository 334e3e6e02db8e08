"""The graph's executor: rclpy's ``MultiThreadedExecutor``, safe against a timer cancelled mid-wait.

rclpy Jazzy 7.1.5 checks that a timer is ready when it builds the timer's handler, but calls it
(``rcl_timer_call``) later, in a pool thread. A timer cancelled in between (by any thread: a
future's done-callback, which runs outside every callback group, or a node shutting down) makes
that call raise ``RCLError: failed to call timer: timer is canceled`` inside the executor's
task, and the launcher, which collects its tasks' exceptions at shutdown, exits 1 (issue 14
item 7; ros2/rclpy#1485, fixed upstream after 7.1.5 by skipping the timer). ``GraphExecutor``
does what the fix does, and only for that case: a timer that is cancelled when its call fails is
skipped (its callback does not run, as if the cancel had come first); any other ``RCLError``
still propagates. ``drain`` then waits for the pool and returns what the tasks raised.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from rclpy.exceptions import InvalidHandle
from rclpy.executors import MultiThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

RCLError = _rclpy.RCLError


def _cancelled(timer: Any) -> bool:
    """Whether ``timer`` is cancelled (or already destroyed)."""
    try:
        return bool(timer.is_canceled())
    except InvalidHandle:
        return True


class GraphExecutor(MultiThreadedExecutor):
    """``MultiThreadedExecutor`` that skips a timer cancelled between the wait and its call."""

    def _take_timer(self, tmr: Any) -> Callable[[], Any] | None:
        try:
            return super()._take_timer(tmr)  # type: ignore[no-untyped-call, no-any-return]
        except RCLError:
            if _cancelled(tmr):
                return None  # cancelled after the wait set saw it ready: nothing to run
            raise


def drain(executor: Any, timeout_s: float = 5.0) -> list[BaseException]:
    """Wait until a stopped executor's callbacks have finished; returns the errors they raised.

    rclpy Jazzy's ``Executor.shutdown`` does not wait for outstanding callbacks (it tests
    ``_is_shutdown`` right after setting it) and destroys its guard condition while the spin
    loop may still be using it; a ``MultiThreadedExecutor`` may also hold handlers queued in
    its thread pool. Shutting down or destroying nodes under them makes each fail with "cannot
    use Destroyable because destruction was requested". So the launcher ends its own spin loop,
    then waits here for the pool (``wait=True``), fetching each handler's exception, and only
    then shuts the executor down and destroys the nodes.
    """
    pool = getattr(executor, "_executor", None)
    if pool is not None:
        done = threading.Event()

        def _wait() -> None:
            pool.shutdown(wait=True)
            done.set()

        waiter = threading.Thread(target=_wait)
        waiter.start()
        done.wait(timeout_s)
    errors: list[BaseException] = []
    for task in list(getattr(executor, "_futures", [])):
        if task.done():
            exc = task.exception()
            if exc is not None:
                errors.append(exc)
    return errors
