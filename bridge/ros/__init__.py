"""ROS 2 side of the bridge: message conversion (pure) and, in later modules, rclpy nodes."""
