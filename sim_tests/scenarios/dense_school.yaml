# Dense school: the net inspection transect through 2,000 fish.
name: dense_school
description: Net inspection transect (2 m from the net, 8 m deep) through a dense school of 2,000 fish.
duration_s: 100.0
seed: 4
pen: {radius_m: 25.0, depth_m: 20.0}
school: {n_fish: 2000}
vehicle:
  start_position_m: [23.0, 0.0, 8.0]
  start_yaw_deg: -90.0
mission:
  kind: net_transect
  speed_m_s: 0.3
  distance_from_net_m: 2.0
  depth_m: 8.0
  start_deg: 0.0
  end_deg: -40.0
metrics: {observe_every_s: 2.0}
