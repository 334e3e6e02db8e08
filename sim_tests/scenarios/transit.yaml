# Transit: cross the pen from the west side to the east side through the centre at 6 m depth,
# crossing the fish torus twice.
name: transit
description: Cross the pen west to east through the centre at 6 m depth (crosses the school twice).
duration_s: 150.0
seed: 3
settle_s: 20.0
pen: {radius_m: 25.0, depth_m: 20.0}
school: {n_fish: 300}
vehicle:
  start_position_m: [0.0, -21.0, 6.0]
  start_yaw_deg: 90.0
mission:
  kind: waypoints
  speed_m_s: 0.35
  waypoints_m: [[0.0, -21.0, 6.0], [0.0, 21.0, 6.0]]
