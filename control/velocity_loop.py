"""The autopilot's velocity loop as the controller compensates for it, and the drift it leaves.

ArduSub does not reach a velocity setpoint at once: horizontally it settles at a fraction
``gain`` of the setpoint with time constant ``tau`` (SITL: ~65 % after 1 s, ~80 % after 12 s).
The MPC plans the vehicle's velocity; the controller sends the setpoint that makes a first-order
loop follow that plan (``compensate``), and, for commands that are velocities over ground (the
yield creep), cancels the estimated water current (``DriftObserver``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fishaware.config import spec
from fishaware.frames import FloatArray, Frame
from fishaware.types import VehicleState, VelocityCommand


@dataclass(frozen=True, slots=True)
class VelocityLoopConfig:
    """The autopilot's velocity loop as the controller compensates for it (first order per axis).

    The setpoint sent is ``u = (v_measured + tau * a_planned) / gain``. Measure ``tau`` and
    ``gain`` on the vehicle with ``fishaware preflight URL --motion-test``.
    """

    enabled: bool = spec(True, doc="compensate the setpoint for the velocity loop's lag")
    tau_horizontal_s: float = spec(0.7, 0.0, 10.0, "horizontal velocity time constant, s")
    tau_vertical_s: float = spec(0.3, 0.0, 10.0, "vertical velocity time constant, s")
    tau_yaw_s: float = spec(0.25, 0.0, 10.0, "yaw rate time constant, s")
    gain_horizontal: float = spec(0.85, 0.2, 1.0, "achieved / commanded horizontal speed")
    gain_vertical: float = spec(1.0, 0.2, 1.0, "achieved / commanded vertical speed")
    max_setpoint_horizontal_m_s: float = spec(0.8, 0.01, 5.0, "largest setpoint sent, m/s")
    max_setpoint_vertical_m_s: float = spec(0.5, 0.01, 5.0, "largest vertical setpoint, m/s")
    drift_time_constant_s: float = spec(
        3.0,
        0.0,
        600.0,
        "time constant of the drift (water current) estimate, s: what the measured velocity "
        "over ground shows beyond ``gain * setpoint`` and the loop's lag; 0: no estimate",
    )
    max_drift_m_s: float = spec(0.3, 0.0, 2.0, "largest drift the estimate may reach, m/s")


def loop_tau_s(c: VelocityLoopConfig) -> FloatArray:
    """(3,) per-axis time constants of the velocity loop (north, east, down), s."""
    return np.array([c.tau_horizontal_s, c.tau_horizontal_s, c.tau_vertical_s])


def loop_gain(c: VelocityLoopConfig) -> FloatArray:
    """(3,) per-axis achieved / commanded velocity of the loop."""
    return np.array([c.gain_horizontal, c.gain_horizontal, c.gain_vertical])


def loop_setpoint(target_m_s: FloatArray, c: VelocityLoopConfig) -> FloatArray:
    """The world-frame setpoint whose steady response is ``target_m_s``, within the limits."""
    u = np.asarray(target_m_s, dtype=np.float64) / loop_gain(c)
    h = float(np.hypot(u[0], u[1]))
    if h > c.max_setpoint_horizontal_m_s:
        u[:2] *= c.max_setpoint_horizontal_m_s / h
    u[2] = float(np.clip(u[2], -c.max_setpoint_vertical_m_s, c.max_setpoint_vertical_m_s))
    return u


def compensate(
    cmd: VelocityCommand,
    accel: FloatArray,
    state: VehicleState,
    c: VelocityLoopConfig,
) -> VelocityCommand:
    """The setpoint that makes the lagging velocity loop follow a plan.

    Args:
        cmd: the plan's first velocity (world NED).
        accel: (4,) the plan's first control: north, east, down acceleration (m/s^2) and yaw
            acceleration (rad/s^2).
        state: the state the plan started from (its measured velocity and yaw rate).
        c: the loop model.
    """
    if not c.enabled or cmd.frame != Frame.WORLD_NED:
        return cmd
    a = np.asarray(accel, dtype=np.float64)
    u = loop_setpoint(state.velocity_m_s + loop_tau_s(c) * a[:3], c)
    r = state.yaw_rate_rad_s + c.tau_yaw_s * float(a[3])
    return VelocityCommand(cmd.stamp_s, Frame.WORLD_NED, u, r, cmd.reason)


class DriftObserver:
    """Estimates the drift over ground (water current) the autopilot's velocity loop leaves.

    The loop model of ``VelocityLoopConfig``: ``v + tau * dv/dt = gain * u + d`` per axis, with
    ``v`` the measured velocity over ground, ``u`` the setpoint sent and ``d`` the drift. Each
    tick with a valid position (DVL) and a world-frame setpoint sent on the previous tick (or
    none while disarmed: ``u = 0``, so the estimate is primed before the controller engages),
    ``d`` is low-passed toward ``v + tau * dv/dt - gain * u`` with ``drift_time_constant_s``
    and capped at ``max_drift_m_s``. Without a position, or armed with no setpoint of ours, the
    estimate is held.
    """

    def __init__(self, cfg: VelocityLoopConfig) -> None:
        self.cfg = cfg
        self.drift_m_s = np.zeros(3)
        self._last: tuple[float, FloatArray] | None = None
        self._tau = loop_tau_s(cfg)
        self._gain = loop_gain(cfg)

    def update(
        self, now_s: float, state: VehicleState | None, sent: VelocityCommand | None
    ) -> None:
        """Fold in this tick's measured velocity; ``sent`` is the setpoint in force since."""
        if state is None or not state.position_valid or not np.all(np.isfinite(state.velocity_m_s)):
            self._last = None
            return
        v = np.asarray(state.velocity_m_s, dtype=np.float64)
        last, self._last = self._last, (now_s, v)
        T = self.cfg.drift_time_constant_s
        if sent is None and not state.armed:
            u = np.zeros(3)  # disarmed, thrusters off: all the motion is drift
        elif sent is not None and sent.frame == Frame.WORLD_NED:
            u = np.asarray(sent.velocity_m_s, dtype=np.float64)
        else:
            return  # armed with no setpoint of ours (the autopilot's own hold): unknown input
        if last is None or T <= 0:
            return
        dt = now_s - last[0]
        if dt <= 0:
            return
        residual = v + self._tau * (v - last[1]) / dt - self._gain * u
        d = self.drift_m_s + min(1.0, dt / T) * (residual - self.drift_m_s)
        norm = float(np.linalg.norm(d))
        if norm > self.cfg.max_drift_m_s:
            d *= self.cfg.max_drift_m_s / norm
        self.drift_m_s = d

    def setpoint(self, cmd: VelocityCommand) -> VelocityCommand:
        """The setpoint that holds ``cmd``'s world-frame velocity over ground, drift cancelled."""
        if not self.cfg.enabled or cmd.frame != Frame.WORLD_NED:
            return cmd
        u = loop_setpoint(cmd.velocity_m_s - self.drift_m_s, self.cfg)
        return VelocityCommand(cmd.stamp_s, Frame.WORLD_NED, u, cmd.yaw_rate_rad_s, cmd.reason)
