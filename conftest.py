"""Test-wide environment: loopback-only DDS, one ROS domain per run, MAVLink 2, ardupilotmega."""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# One ROS domain per test run (and per xdist worker), so parallel runs never see each other.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or "0"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + (os.getpid() + int(_worker)) % 100))
os.environ["MAVLINK20"] = "1"
os.environ["MAVLINK_DIALECT"] = "ardupilotmega"
