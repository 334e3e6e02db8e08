# Station keeping: hold a point inside the circling school, facing along the net.
name: station_keeping
description: Hold position 7 m inside the net at 8 m depth, in the circling school, for 90 s.
duration_s: 90.0
seed: 2
settle_s: 20.0
pen: {radius_m: 25.0, depth_m: 20.0}
school: {n_fish: 300}
vehicle:
  start_position_m: [18.0, 0.0, 8.0]
  start_yaw_deg: 90.0
mission:
  kind: station_keeping
  station_m: [18.0, 0.0, 8.0]
  station_yaw_deg: 90.0
  duration_s: 90.0
  station_tolerance_m: 0.5
