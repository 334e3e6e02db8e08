# Net inspection: a transect along the net wall, 2 m inside the net at 8 m depth, through the
# school, against the fish: they circle clockwise seen from above, the vehicle flies anticlockwise.
name: net_inspection
description: Transect along the net wall (2 m from the net, 8 m deep, 40 deg of arc) against the circling school.
duration_s: 100.0
dt_s: 0.1
seed: 1
settle_s: 20.0
controller: open_loop
pen: {centre_m: [0.0, 0.0], radius_m: 25.0, depth_m: 20.0}
current: {mean_m_s: [0.05, 0.02, 0.0], variation_m_s: 0.03, variation_period_s: 300.0}
school: {n_fish: 300}
vehicle:
  start_position_m: [23.0, 0.0, 8.0]
  start_yaw_deg: -90.0
  body: {colour: black}
mission:
  kind: net_transect
  speed_m_s: 0.3
  pen_radius_m: 25.0
  distance_from_net_m: 2.0
  depth_m: 8.0
  start_deg: 0.0
  end_deg: -40.0
