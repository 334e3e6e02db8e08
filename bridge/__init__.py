"""Bridge: MAVLink link to ArduSub, ROS 2 nodes and the runtime loop that wires everything."""
