"""MAVLink link to ArduSub."""
