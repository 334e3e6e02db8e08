# A 2.5 m descent from the simulated autopilot's start (5 m depth): the shipped recording's camera
# did not move while it was rendered, so its fish keep their place in the image whatever the
# vehicle does; a descent keeps them at their 3-5 m (docs/run.md, "Tested").
mission:
  kind: waypoints
  speed_m_s: 0.3
  waypoints_m: [[0.0, 0.0, 7.5]]   # world NED (the autopilot's local frame), m
