"""An ArduSub-faithful MAVLink autopilot endpoint driving the simulator's vehicle.

``SimAutopilot`` behaves on the wire like ArduSub (``shared/ARDUSUB.md``): heartbeat identity,
modes, arming, GUIDED setpoints, MANUAL_CONTROL, failsafes, parameters and telemetry streams.
It is stepped with sim time (``step(now_s, dt_s)``) so a world simulation can embed it;
``start_sim_autopilot`` runs one in a background thread in real time on a free loopback port.
"""

import os

# pymavlink reads these when mavutil is first imported: ArduSub speaks ardupilotmega, MAVLink 2.
os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from sim_tests.autopilot.config import SimAutopilotConfig
from sim_tests.autopilot.endpoint import SimAutopilot
from sim_tests.autopilot.server import AutopilotServer, start_sim_autopilot

__all__ = ["AutopilotServer", "SimAutopilot", "SimAutopilotConfig", "start_sim_autopilot"]
