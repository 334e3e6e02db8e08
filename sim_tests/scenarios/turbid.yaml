# Turbid water: the net inspection transect with 2.5 m visibility (the camera sees less).
name: turbid
description: Net inspection transect in turbid water (visibility 2.5 m).
duration_s: 100.0
seed: 6
settle_s: 20.0
pen: {radius_m: 25.0, depth_m: 20.0}
school: {n_fish: 300}
vehicle:
  start_position_m: [23.0, 0.0, 8.0]
  start_yaw_deg: -90.0
observation: {visibility_m: 2.5}
mission:
  kind: net_transect
  speed_m_s: 0.3
  distance_from_net_m: 2.0
  depth_m: 8.0
  start_deg: 0.0
  end_deg: -40.0
