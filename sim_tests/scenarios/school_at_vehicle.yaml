# School at the vehicle: the vehicle holds station in the torus facing against the circling
# direction, so the school swims straight at it (a dense local group spawned upstream).
name: school_at_vehicle
description: Vehicle holds station 6 m inside the net facing the oncoming school (fish swim at it).
duration_s: 60.0
seed: 5
settle_s: 20.0
pen: {radius_m: 25.0, depth_m: 20.0}
school: {n_fish: 600, depth_min_m: 6.0, depth_max_m: 10.0, radial_min_fraction: 0.6, radial_max_fraction: 0.9}
spawn_centre_m: [17.0, -7.0, 8.0]
spawn_radius_m: 4.0
vehicle:
  start_position_m: [19.0, 0.0, 8.0]
  start_yaw_deg: -90.0
mission:
  kind: station_keeping
  station_m: [19.0, 0.0, 8.0]
  station_yaw_deg: -90.0
  duration_s: 60.0
