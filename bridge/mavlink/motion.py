"""Measure how the vehicle answers a small velocity step: lag and achieved/commanded speed.

Used by ``fishaware preflight --motion-test`` and by the closed-loop tests against the simulated
autopilot. Only telemetry the vehicle reports is used: horizontal velocity needs a position
estimate (LOCAL_POSITION_NED); heave (depth rate) and yaw rate are always measured.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from bridge.mavlink.link import VehicleLink
from fishaware.frames import Frame
from fishaware.types import VehicleState, VelocityCommand

Axis = Literal["surge", "sway", "heave", "yaw"]


@dataclass(frozen=True, slots=True)
class MotionResult:
    """One step response.

    Attributes:
        axis: which axis was driven.
        commanded: commanded speed, m/s (rad/s for yaw).
        achieved: mean measured speed over the last second of the command, same unit.
        ratio: achieved / commanded.
        onset_lag_s: command start -> measured speed past 10 % of the command, s (NaN never).
        lag_50_s: command start -> past 50 % of the command, s (NaN never).
        displacement: measured travel along the axis during the command, m (rad for yaw).
        direction_ok: travel has the commanded sign and exceeds a quarter of the ideal.
        samples: number of telemetry samples used.
    """

    axis: Axis
    commanded: float
    achieved: float
    ratio: float
    onset_lag_s: float
    lag_50_s: float
    displacement: float
    direction_ok: bool
    samples: int


def _measure(state: VehicleState, axis: Axis) -> tuple[float, float]:
    """(speed along the axis, position along the axis) from a state."""
    yaw = state.yaw_rad
    c, s = np.cos(yaw), np.sin(yaw)
    v, p = state.velocity_m_s, state.position_m
    if axis == "surge":
        return float(c * v[0] + s * v[1]), float(c * p[0] + s * p[1])
    if axis == "sway":
        return float(-s * v[0] + c * v[1]), float(-s * p[0] + c * p[1])
    if axis == "heave":
        return float(v[2]), float(p[2])
    return state.yaw_rate_rad_s, yaw


def _command(axis: Axis, speed: float, now_s: float) -> VelocityCommand:
    vel = np.zeros(3)
    rate = 0.0
    if axis == "yaw":
        rate = speed
    else:
        vel[{"surge": 0, "sway": 1, "heave": 2}[axis]] = speed
    return VelocityCommand(now_s, Frame.BODY_FRD, vel, rate, "motion_test")


def step_response(
    link: VehicleLink,
    axis: Axis,
    speed: float,
    duration_s: float,
    rate_hz: float = 10.0,
    clock: Callable[[], float] | None = None,
) -> MotionResult:
    """Command ``speed`` on ``axis`` for ``duration_s`` at ``rate_hz``, then stop; measure.

    The caller must have engaged (armed, on a command path) and must stop/disarm afterwards
    whatever happens; this function itself always sends ``stop()`` before returning.
    """
    now = clock or time.monotonic
    ts: list[float] = []
    vs: list[float] = []
    pos: list[float] = []
    t0 = now()
    try:
        while (t := now()) - t0 < duration_s:
            link.send_velocity(_command(axis, speed, t))
            st = link.latest_state(0.5)
            if st is not None:
                v, p = _measure(st, axis)
                ts.append(st.stamp_s - t0)
                vs.append(v)
                pos.append(p)
            time.sleep(1.0 / rate_hz)
    finally:
        link.stop()
    t_arr, v_arr = np.array(ts), np.array(vs) * np.sign(speed)
    mag = abs(speed)

    def first(frac: float) -> float:
        idx = np.flatnonzero(v_arr >= frac * mag)
        return float(t_arr[idx[0]]) if len(idx) else float("nan")

    tail = v_arr[t_arr >= duration_s - 1.0] if len(t_arr) else v_arr
    achieved = float(np.mean(tail)) * np.sign(speed) if len(tail) else float("nan")
    disp = float(pos[-1] - pos[0]) if len(pos) >= 2 else 0.0
    if axis == "yaw":
        disp = float(np.angle(np.exp(1j * disp)))
    ok = bool(np.sign(disp) == np.sign(speed) and abs(disp) > 0.25 * mag * duration_s * 0.5)
    return MotionResult(
        axis, speed, achieved, achieved / speed, first(0.1), first(0.5), disp, ok, len(ts)
    )


def velocity_loop_fit(r: MotionResult) -> tuple[float, float] | None:
    """(tau_s, gain) of a first-order velocity loop that explains a step response.

    The model of ``runtime.velocity_loop``: ``v(t) = gain * u * (1 - exp(-t / tau))``, so
    gain = achieved / commanded and the 50 % lag gives ``tau = -t50 / ln(1 - 0.5 / gain)``.
    None when the step never reached half the command (gain <= 0.5, or no 50 % lag): the
    time constant is then not measurable from it.
    """
    gain = r.ratio
    if not (math.isfinite(gain) and math.isfinite(r.lag_50_s)) or gain <= 0.5:
        return None
    return -r.lag_50_s / math.log(1.0 - 0.5 / gain), gain
