"""``SimAutopilot``: ArduSub's MAVLink behaviour around the simulator's vehicle.

One object, one step verb: ``step(now_s, dt_s)`` reads every pending MAVLink message, applies
the failsafes, turns the active mode's inputs into a body velocity and yaw-rate demand, steps
the ``SimVehicle`` and sends the telemetry that is due. Time is an argument (sim time); the
connection is any pymavlink ``mavfile`` (or None for a world simulation that only steps it).
What it reproduces, and what it does not, is listed in ``docs/mavlink.md``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink import mavutil

from fishaware.frames import FloatArray
from sim_tests.autopilot import control, failsafe
from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.failsafe import FailsafeState, Fault
from sim_tests.autopilot.modes import PILOT_MODES, REQUIRES_POSITION, SUPPORTED, SubMode
from sim_tests.autopilot.params import ParamStore
from sim_tests.autopilot.received import CommandLog, ReceivedCommand
from sim_tests.autopilot.setpoint import GuidedTarget, parse_setpoint
from sim_tests.autopilot.telemetry import TelemetryScheduler
from sim_tests.vehicle import SimVehicle

mav = mavutil.mavlink

ARM_FORCE_MAGIC = 21196


class SimAutopilot:
    """The simulated ArduSub: MAVLink in, vehicle motion and telemetry out.

    Args:
        vehicle: the simulator's vehicle, stepped by ``step``.
        position_estimate: the vehicle has a horizontal position (DVL/USBL): enables GUIDED,
            POSHOLD and LOCAL_POSITION_NED.
        config: initial parameters and simulation choices.
        connection: pymavlink connection to serve, or None.
        boot_s: the sim time the autopilot booted at, s (time_boot_ms counts from it).
    """

    def __init__(
        self,
        vehicle: SimVehicle,
        position_estimate: bool,
        config: SimAutopilotConfig | None = None,
        connection: Any = None,
        boot_s: float = 0.0,
    ) -> None:
        self.cfg = config or SimAutopilotConfig()
        self.vehicle = vehicle
        self.position_estimate = position_estimate
        self.connection = connection
        self.params = ParamStore(self.cfg)
        self.boot_s = boot_s
        self.now_s = boot_s
        self.mode = SubMode.MANUAL
        self.armed = False
        self.sticks = control.NEUTRAL_STICKS
        self.sticks_stamp_s = -math.inf
        self.sticks_ever = False
        # ArduSub's last_pilot_input_ms starts at 0 (boot): nobody has sent sticks yet, so the
        # pilot-input failsafe is raised FS_PILOT_TIMEOUT after boot, armed or not.
        self.last_pilot_input_s = boot_s
        self.gcs_last_seen_s: float | None = None
        self.failsafe = FailsafeState()
        self.commands = CommandLog()
        self.guided: GuidedTarget | None = None
        self.guided_stamp_s = -math.inf
        self.yaw_mode: tuple[str, float] = ("hold", vehicle.yaw_rad)
        self.depth_target_m = float(vehicle.position_m[2])
        self.hold_xy_m: FloatArray = vehicle.position_m.copy()
        self.telemetry = TelemetryScheduler(self.cfg.telemetry_default_hz)
        self.counters = {"bad_data": 0, "ignored_sysid": 0, "handled": 0, "ignored": 0}
        self.events: list[tuple[float, str]] = []
        self._last_cmd = (np.zeros(3), 0.0)
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "MANUAL_CONTROL": self._on_manual_control,
            "COMMAND_LONG": self._on_command_long,
            "SET_MODE": self._on_set_mode_msg,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint,
            "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_REQUEST_LIST": self._on_param_list,
            "PARAM_SET": self._on_param_set,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
        }

    # ----------------------------------------------------------------------------- stepping
    def step(self, now_s: float, dt_s: float, current_m_s: FloatArray | None = None) -> None:
        """Advance the autopilot and its vehicle by ``dt_s`` to ``now_s``.

        Args:
            now_s: sim time at the end of the step, s.
            dt_s: step length, s.
            current_m_s: (3,) water current in world NED passed to the vehicle, m/s.
        """
        self.now_s = now_s
        self._service_io()
        failsafe.check_all(self)
        body, rate = self.demand()
        self._last_cmd = (body, rate)
        self.vehicle.step(dt_s, body, rate, current_m_s)
        if self.connection is not None:
            self.telemetry.send_due(self, now_s)

    def _service_io(self, max_messages: int = 500) -> None:
        if self.connection is None:
            return
        for _ in range(max_messages):
            try:
                msg = self.connection.recv_msg()
            except Exception:
                self.counters["bad_data"] += 1
                continue
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                self.counters["bad_data"] += 1
                continue
            self.handle(msg)

    def handle(self, msg: Any) -> None:
        """Apply one decoded MAVLink message (as ArduSub's GCS_MAVLINK would)."""
        src = msg.get_srcSystem()
        if src == self.params.get(self.params.names["sysid"]):
            return  # our own echo (or an impostor using our id)
        self.commands.record(msg, self.now_s)
        if self.params.enforce_gcs_sysid and src != self.params.gcs_sysid:
            self.counters["ignored_sysid"] += 1
            return
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            self.counters["ignored"] += 1
            return
        self.counters["handled"] += 1
        handler(msg)

    # -------------------------------------------------------------------------- control law
    def _limits(self) -> control.Limits:
        c = self.vehicle.cfg
        return control.Limits(
            c.max_surge_m_s,
            c.max_sway_m_s,
            c.max_heave_m_s,
            math.radians(c.max_yaw_rate_deg_s),
            self.params.get("PILOT_SPEED_UP") / 100.0,
            self.params.get("PILOT_SPEED_DN") / 100.0,
            self.params.get("THR_DZ"),
        )

    def current_sticks(self) -> tuple[int, int, int, int]:
        """Sticks in force: the last MANUAL_CONTROL, or neutral once RC_OVERRIDE_TIME passed."""
        if self.now_s - self.sticks_stamp_s > self.params.get("RC_OVERRIDE_TIME"):
            return control.NEUTRAL_STICKS
        return self.sticks

    def demand(self) -> tuple[FloatArray, float]:
        """Body FRD velocity (m/s) and yaw rate (rad/s) the active mode asks of the vehicle."""
        if not self.armed:
            return np.zeros(3), 0.0
        v = self.vehicle
        lim = self._limits()
        gain = self.cfg.position_gain_1_s
        sticks = self.current_sticks()
        if self.mode in PILOT_MODES:
            body, rate = control.stick_body_velocity(sticks, lim)
            if self.mode in (SubMode.MANUAL, SubMode.STABILIZE):
                body[2] = control.manual_heave(sticks[2], lim)
                return body, rate
            climb = control.climb_rate_from_throttle(sticks[2], lim)
            if climb != 0.0:
                self.depth_target_m = float(v.position_m[2])
                body[2] = climb
            else:
                body[2] = control.hold_axis(
                    self.depth_target_m, v.position_m[2], gain, max(lim.climb_m_s, 0.05)
                )
            if self.mode == SubMode.POSHOLD:
                if sticks[0] == 0 and sticks[1] == 0:
                    w = control.hold_position_xy(self.hold_xy_m, v.position_m, gain, lim.sway_m_s)
                    body[:2] = control.world_to_body(w, v.yaw_rad)[:2]
                else:
                    self.hold_xy_m = v.position_m.copy()
            return body, rate
        if self.mode == SubMode.GUIDED:
            return self._guided_demand(lim)
        if self.mode == SubMode.SURFACE:
            up = -lim.climb_m_s if v.position_m[2] > 0.05 else 0.0
            return np.array([0.0, 0.0, up]), 0.0
        return np.zeros(3), 0.0

    def _guided_demand(self, lim: control.Limits) -> tuple[FloatArray, float]:
        v = self.vehicle
        world = np.zeros(3)
        g = self.guided
        if g is not None:
            if g.position_m is not None:
                speed = self.params.get("WPNAV_SPEED") / 100.0
                gain = self.cfg.position_gain_1_s
                world = control.hold_position_xy(g.position_m, v.position_m, gain, speed)
                world[2] = control.hold_axis(g.position_m[2], v.position_m[2], gain, speed)
                world = world + g.velocity_m_s
            elif self.now_s - self.guided_stamp_s <= self.cfg.guided_velocity_timeout_s:
                world = g.velocity_m_s.copy()
        kind, value = self.yaw_mode
        if kind == "rate":
            rate = value
        else:
            rate = control.heading_rate(value, v.yaw_rad, self.cfg.yaw_gain_1_s, lim.yaw_rate_rad_s)
        return control.world_to_body(world, v.yaw_rad), rate

    # ---------------------------------------------------------------------------- failsafes
    @property
    def failsafe_gcs(self) -> bool:
        """The GCS-heartbeat failsafe is raised."""
        return self.failsafe.gcs

    @property
    def failsafe_pilot(self) -> bool:
        """The pilot-input failsafe is raised (no MANUAL_CONTROL for FS_PILOT_TIMEOUT)."""
        return self.failsafe.pilot_input

    def set_fault(self, fault: Fault | str, active: bool = True) -> None:
        """Switch a hardware fault on (or off) now; the failsafe checks react from the next step.

        Raises:
            ValueError: for a name that is not a ``Fault`` value.
        """
        f = _fault(fault)
        if active:
            self.failsafe.faults.setdefault(f, self.now_s)
        else:
            self.failsafe.faults.pop(f, None)

    def battery_v(self) -> float:
        """The battery voltage reported in SYS_STATUS (low while the battery fault is on), V."""
        low = Fault.BATTERY in self.failsafe.faults
        return self.cfg.battery_low_v if low else self.cfg.battery_v

    def reboot(self, now_s: float) -> None:
        """Restart the autopilot at ``now_s``: disarmed, MANUAL, failsafes and streams reset.

        Injected faults stay (the hardware is still broken); the vehicle keeps its pose.
        """
        faults = dict.fromkeys(self.failsafe.faults, now_s)
        self.boot_s = self.now_s = now_s
        self.mode = SubMode.MANUAL
        self.armed = False
        self.guided = None
        self.sticks, self.sticks_stamp_s = control.NEUTRAL_STICKS, -math.inf
        self.sticks_ever = False
        self.last_pilot_input_s = now_s
        self.gcs_last_seen_s = None
        self.failsafe = FailsafeState(faults=faults)
        self.telemetry = TelemetryScheduler(self.cfg.telemetry_default_hz)
        self.events.append((now_s, "reboot"))

    def received(
        self,
        kind: str | tuple[str, ...] | None = None,
        since_s: float = -math.inf,
        until_s: float = math.inf,
        src_system: int | None = None,
        src_component: int | None = None,
    ) -> list[ReceivedCommand]:
        """Command-bearing messages that reached this autopilot (``CommandLog.received``)."""
        return self.commands.received(kind, since_s, until_s, src_system, src_component)

    # ---------------------------------------------------------------------- state changes
    def event(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        """Log ``text`` at the current time and send it as a STATUSTEXT of ``severity``."""
        self.events.append((self.now_s, text))
        self.telemetry.queue_text(text, severity)

    def _arm(self) -> None:
        if not self.armed:
            self.armed = True
            self.depth_target_m = float(self.vehicle.position_m[2])
            self.hold_xy_m = self.vehicle.position_m.copy()
            self.yaw_mode = ("hold", self.vehicle.yaw_rad)
            self.event("Arming motors")

    def disarm(self, why: str) -> None:
        """Disarm (nothing when disarmed already), saying ``why`` in the STATUSTEXT."""
        if self.armed:
            self.armed = False
            self.guided = None
            self.event(f"Disarming motors ({why})")

    def set_mode(self, mode: SubMode) -> bool:
        """Switch mode as ArduSub's set_mode; False for unsupported or position-less modes."""
        if mode not in SUPPORTED:
            return False
        if mode in REQUIRES_POSITION and not self.position_estimate:
            return False
        self.mode = mode
        self.depth_target_m = float(self.vehicle.position_m[2])
        self.hold_xy_m = self.vehicle.position_m.copy()
        self.guided = None
        self.yaw_mode = ("hold", self.vehicle.yaw_rad)
        self.event(f"Mode {mode.name}")
        return True

    # --------------------------------------------------------------------------- messages
    def _send(self, msg: Any) -> None:
        if self.connection is not None:
            # Nobody listening yet (UDP) or the peer went away (TCP): drop, as a radio would.
            with contextlib.suppress(OSError):
                self.connection.mav.send(msg)

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self._send(
            mav.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _for_us(self, target_system: int) -> bool:
        return target_system in (0, int(self.params.get(self.params.names["sysid"])))

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcSystem() == self.params.gcs_sysid:
            self.gcs_last_seen_s = self.now_s

    def _on_manual_control(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.params.gcs_sysid or not self._for_us(msg.target):
            self.counters["ignored_sysid"] += 1
            return
        self.sticks = (int(msg.x), int(msg.y), int(msg.z), int(msg.r))
        self.sticks_stamp_s = self.now_s
        self.sticks_ever = True
        self.last_pilot_input_s = self.now_s
        # ArduSub: "a RC override message is considered to be a 'heartbeat' from the ground
        # station for failsafe purposes" (sysid_mygcs_seen)
        self.gcs_last_seen_s = self.now_s

    def _on_set_mode_msg(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        ok = bool(msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and self._try_mode(
            msg.custom_mode
        )
        self._ack(msg, mav.MAVLINK_MSG_ID_SET_MODE, mav.MAV_RESULT_ACCEPTED if ok else 4)

    def _try_mode(self, number: float) -> bool:
        try:
            mode = SubMode(int(number))
        except (ValueError, OverflowError):
            return False
        return self.set_mode(mode)

    def _on_command_long(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        cmd = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        if not all(math.isfinite(x) for x in p):
            self._ack(msg, cmd, mav.MAV_RESULT_DENIED)
            return
        result = mav.MAV_RESULT_UNSUPPORTED
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                self._arm()
                result = mav.MAV_RESULT_ACCEPTED
            elif p[0] == 0.0:
                self.disarm("GCS command")
                result = mav.MAV_RESULT_ACCEPTED
        elif cmd == mav.MAV_CMD_DO_SET_MODE:
            custom = int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            ok = bool(custom) and self._try_mode(p[1])
            result = mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = self.telemetry.set_interval(int(p[0]), p[1])
            result = mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED
        elif cmd in (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = 148 if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else int(p[0])
            built = self.telemetry.build(self, msg_id, self.now_s)
            result = mav.MAV_RESULT_ACCEPTED if built is not None else mav.MAV_RESULT_FAILED
            self._ack(msg, cmd, result)
            if built is not None:
                self._send(built)
            return
        self._ack(msg, cmd, result)

    def _on_setpoint(self, msg: Any) -> None:
        if self.mode != SubMode.GUIDED or not self._for_us(msg.target_system):
            return  # ArduSub ignores setpoints outside GUIDED, silently
        v = self.vehicle
        target = parse_setpoint(
            msg.coordinate_frame,
            msg.type_mask,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            msg.yaw,
            msg.yaw_rate,
            v.position_m,
            v.yaw_rad,
        )
        if target is None:
            self.counters["ignored"] += 1
            return
        self.guided = target
        self.guided_stamp_s = self.now_s
        if target.yaw_rad is not None:
            self.yaw_mode = ("heading", target.yaw_rad)
        elif target.yaw_rate_rad_s is not None:
            self.yaw_mode = ("rate", target.yaw_rate_rad_s)
        else:
            self.yaw_mode = ("hold", v.yaw_rad)

    def _param_value(self, name: str) -> Any:
        return mav.MAVLink_param_value_message(
            name.encode(),
            self.params.get(name),
            self.params.kind(name),
            len(self.params),
            self.params.index(name),
        )

    def _on_param_read(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        name = msg.param_id if msg.param_index < 0 else self.params.name_at(msg.param_index)
        if isinstance(name, bytes):
            name = name.decode(errors="replace")
        if name is not None:
            name = name.rstrip("\x00")
        if name is not None and name in self.params:
            self._send(self._param_value(name))

    def _on_param_list(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        for i in range(len(self.params)):
            name = self.params.name_at(i)
            if name is not None:
                self._send(self._param_value(name))

    def _on_param_set(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode(errors="replace")
        name = name.rstrip("\x00")
        if self.params.set(name, float(msg.param_value)):
            self._send(self._param_value(name))

    def _on_request_data_stream(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            rate = float(msg.req_message_rate) if msg.start_stop else 0.0
            self.telemetry.set_stream(int(msg.req_stream_id), rate)


def _fault(fault: Fault | str) -> Fault:
    if isinstance(fault, Fault):
        return fault
    try:
        return Fault(fault)
    except ValueError:
        names = ", ".join(f.value for f in Fault)
        raise ValueError(f"set_fault: fault expected one of {names}, found {fault!r}") from None
